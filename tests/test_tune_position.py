"""``jointlab tune --loop position`` (issue 21): the PD of eq. (5.12) tuned on check's position
verdicts (continuous poles, the multirate cascade's monodromy ρ < 1, the Table 5.8 ranges) on
the thesis drive (DriveModel.thesis(), Table 5.7) with the Table 5.8 speed and torque PIs
inside and the default project's specs. The tuned gains pass check and beat the start; where
the range's end is not stable, the tuned k_p is the stability boundary (check fails 1 % above
it); infeasible ranges give one line naming the binding row; the CLI end
to end (the pasted table passes check; tune.json round-trips; the report draws it)."""

import math
import re

import pytest

from conftest import loop_check_rows, tune_cli, tuned_gains_line
from design.drive.plant import PDGains, PIGains
from design.drive.position import evaluate_position, position_cascade, position_checks
from design.drive.specs import PositionSpec, SpeedSpec, TorqueSpec
from design.drive.tune_artifact import TuneArtifact
from design.drive.tune_position import position_objective, tune_position
from sysid.errors import DataError
from sysid.models import DriveModel

SPEED, TORQUE = PIGains(0.00312, 0.312), PIGains(10.0, 300.0)    # Table 5.8
SSPEC = SpeedSpec(bandwidth_max_rad_s=220)                        # the default project's
TSPEC = TorqueSpec(settling_time_max_s=0.7, overshoot_max=0.6)
PSPEC = PositionSpec(d_p_range=(0.001, 3.0))
FIRMWARE = PDGains(10.0, 0.1)        # sysid.firmware.Cascade's (Section 5.4.1)


@pytest.fixture(scope="module")
def model():
    return DriveModel.thesis()


def _kw():
    return dict(spec=PSPEC, speed_spec=SSPEC, torque_spec=TSPEC)


def test_stiffness_reaches_the_range_end_and_passes_check(model):
    """On the default project's ranges the whole range is stable (check's stable_over_range
    rows pass), so the stiffest PD is k_p = 200 (its range's end: the active row), and check's
    position rows pass at the tuned gains."""
    r = tune_position(model, SPEED, TORQUE, start=FIRMWARE, **_kw())
    assert r.loop == "position" and r.objective == "stiffness"
    assert r.gains.k_p == 200.0 and PSPEC.d_p_range[0] <= r.gains.d_p <= PSPEC.d_p_range[1]
    assert r.objective_value == 200.0 >= r.objective_start == FIRMWARE.k_p
    e = evaluate_position(model, SPEED, TORQUE, gains=r.gains, n=3, **_kw())
    assert all(c.passed for c in e.specs), [c.name for c in e.specs if not c.passed]
    assert r.active == ("k_p_in_range = 200 (bound 200)",)


def test_stiffness_is_the_stability_boundary_when_the_range_allows_more(model):
    """k_p up to 2000: the tuned k_p is inside the range and is where the verdict turns: at
    k_p the sampled cascade's spectral radius is below 1, at 1 % more (above the bisection's
    resolution of 14 halvings of ln(2000/0.001), 0.09 %) some row of check fails."""
    spec = PositionSpec(k_p_range=(0.001, 2000.0), d_p_range=(0.001, 3.0))
    r = tune_position(model, SPEED, TORQUE, spec=spec, speed_spec=SSPEC, torque_spec=TSPEC)
    g = r.gains
    assert 200.0 < g.k_p < 2000.0
    kw = dict(spec=spec, speed_spec=SSPEC, torque_spec=TSPEC)
    assert all(c.passed for c in position_checks(model, SPEED, TORQUE, g, **kw))
    above = PDGains(g.k_p * 1.01, g.d_p)
    assert not all(c.passed for c in position_checks(model, SPEED, TORQUE, above, **kw))
    rho = position_cascade(model, SPEED, TORQUE, g, spec, SSPEC, TSPEC).spectral_radius
    assert rho < 1.0
    assert r.active and r.active[0].startswith("stable")


def test_infeasible_ranges_are_one_line_naming_the_binding_row(model):
    """A large d_p is unstable when sampled at 6 ms with its delay (the 10 N·m·s/rad of
    Table 5.8's range is, on the thesis drive with the Table 5.8 inner loops): d_p in
    [10, 20] has no stable PD."""
    spec = PositionSpec(d_p_range=(10.0, 20.0))
    with pytest.raises(DataError, match=r"no PD gains .* pass check; binding: stable "
                                        r"\(discrete\)") as exc:
        tune_position(model, SPEED, TORQUE, spec=spec, speed_spec=SSPEC, torque_spec=TSPEC)
    assert "\n" not in str(exc.value)


def test_integral_gain_is_not_a_position_objective(model):
    with pytest.raises(DataError, match=r"integral_gain is the PI loops'"):
        tune_position(model, SPEED, TORQUE, objective="integral_gain", **_kw())


@pytest.mark.slow
@pytest.mark.parametrize("objective", ["bandwidth", "iae"])
def test_bandwidth_and_iae_beat_the_firmware_defaults_and_pass(model, objective):
    r = tune_position(model, SPEED, TORQUE, objective=objective, start=FIRMWARE, **_kw())
    assert all(c.passed for c in position_checks(model, SPEED, TORQUE, r.gains, **_kw()))
    v0 = position_objective(objective, model, SPEED, TORQUE, FIRMWARE, **_kw())
    v = position_objective(objective, model, SPEED, TORQUE, r.gains, **_kw())
    assert r.objective_value == v and math.isfinite(v)
    assert (v >= v0) if objective == "bandwidth" else (v <= v0)


@pytest.mark.slow
def test_cli_tunes_the_default_projects_position_loop(tmp_path, capsys, default_project_copy):
    """``jointlab tune --loop position`` on the default project (thesis model, no position
    gains: the firmware's defaults are the 'project' column): the pasted table passes every
    position row of check; tune.json names the loop and objective, round-trips through
    TuneArtifact and the report's Tuning section draws its PD table; --robust and --filters
    (no measured position FRF) are one line each."""
    from jointlab.cli import main
    from jointlab.report_steps import read_artifacts
    from reports.html import render_report

    project = default_project_copy
    out = tmp_path / "tuned"
    stdout, data = tune_cli(project, "position", out, capsys)
    assert "k_p (objective)" in stdout
    assert data["loop"] == "position" and data["objective"] == "stiffness"
    assert data["objective_before"] == 10.0 and data["objective_after"] == 200.0
    assert data["modulus_margin_max"] is None and data["curves"] is None
    assert TuneArtifact.from_dict(data).gains == PDGains(**data["gains"])
    text = project.read_text()
    anchor = "sample_time_s = 0.006\n"
    assert anchor in text
    project.write_text(text.replace(anchor, anchor + tuned_gains_line(out) + "\n", 1))
    rows = loop_check_rows(project, "position", tmp_path / "checks.json")
    assert {"stable (discrete)", "k_p_in_range"} <= {r["name"] for r in rows}
    assert all(r["pass"] for r in rows)
    html = render_report(read_artifacts(out), command="jointlab report p.toml",
                         rendered_at="x", workers=1)
    sec = re.search(r'<section id="tuning".*?</section>', html, re.S).group(0)
    assert "Gains of the position PD" in sec and "+1900.0%" in sec and "max|S|" not in sec
    capsys.readouterr()
    assert main(["tune", str(project), "--loop", "position", "--robust", "--out",
                 str(tmp_path / "r")]) == 2
    err = [e for e in capsys.readouterr().err.strip().splitlines() if e.startswith("error:")]
    assert len(err) == 1 and "check --worst-case gates no position row" in err[0]
    # --filters: no measured FRF of the position loop here, so no resonance: one line
    assert main(["tune", str(project), "--loop", "position", "--filters", "--out",
                 str(tmp_path / "r")]) == 2
    # (no identified.json here at all: the line says so and how to get one)
    err = [e for e in capsys.readouterr().err.strip().splitlines() if e.startswith("error:")]
    assert len(err) == 1 and "no identified.json, so no measured FRF" in err[0]
    assert not (tmp_path / "r").exists()
