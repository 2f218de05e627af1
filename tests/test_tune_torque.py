"""``tune_torque`` (issue 21, ``--loop torque``): the torque PI of Section 5.3.2 on the thesis
drive (DriveModel.thesis(), Table 5.7) with the Table 5.8 speed PI inside, by the speed loop's
machinery: the integral gain maximised under max|S| <= 2 and the margins, the -3 dB bandwidth
window (30 rad/s ± 20 %) as two rows at its ends, verified by check's evaluate_torque
(Routh, bandwidth, overshoot, settling); the one-line error naming the binding spec."""

import pytest

from conftest import loop_check_rows, tune_cli, tuned_gains_line
from design.drive.loops import design_torque, evaluate_torque, torque_loops
from design.drive.plant import PIGains
from design.drive.specs import SpeedSpec, TorqueSpec
from design.drive.stability import sensitivity_peak
from design.drive.tune import tune_torque
from sysid.errors import DataError
from sysid.models import DriveModel

SPEED = PIGains(0.00312, 0.312)                        # Table 5.8
SSPEC = SpeedSpec(bandwidth_max_rad_s=220)
TSPEC = TorqueSpec(settling_time_max_s=0.7, overshoot_max=0.6)   # the default project's


@pytest.fixture(scope="module")
def model():
    return DriveModel.thesis()


def test_torque_pi_beats_the_section_5_3_2_design_and_passes_check(model):
    r = tune_torque(model, SPEED, spec=TSPEC, speed_spec=SSPEC, ms_max=2.0)
    start = design_torque(model, SPEED, spec=TSPEC)
    assert r.start == start and r.loop == "torque"
    e = evaluate_torque(model, SPEED, r.gains, spec=TSPEC, speed_spec=SSPEC, with_report=False)
    assert all(c.passed for c in e.specs), [c.name for c in e.specs if not c.passed]
    assert r.objective_value == r.gains.i > start.i * 1.05
    # max|S| <= 2 in both loops by check's own dense evaluation (sensitivity_peak)
    Lc, Ld = torque_loops(model, SPEED, r.gains, spec=TSPEC, speed_dt=SSPEC.sample_time_s)
    assert max(sensitivity_peak(Lc)[0], sensitivity_peak(Ld)[0]) <= 2.0 * (1 + 1e-3)
    # the window's upper end is a row 1 % inside it: the discrete bandwidth sits there
    bw = {c.name: c.achieved for c in e.specs}["bandwidth (discrete)"]
    assert 30 * 0.8 <= bw <= 30 * 1.2


def test_a_bandwidth_window_no_pi_meets_is_one_line(model):
    """300 rad/s ± 1 % with the 4 ms loop and the speed loop inside: out of reach under
    max|S| <= 2; the error names the binding spec and the loop."""
    spec = TorqueSpec(bandwidth_rad_s=300, bandwidth_tolerance=0.01, settling_time_max_s=0.7,
                      overshoot_max=0.6)
    with pytest.raises(DataError, match=r"no torque PI passes check.*binding: ") as exc:
        tune_torque(model, SPEED, spec=spec, speed_spec=SSPEC, bisections=2,
                    start=PIGains(10, 300))
    assert "\n" not in str(exc.value)


def test_cli_tunes_the_default_projects_torque_loop_and_the_paste_passes_check(
        tmp_path, capsys, default_project_copy):
    """``jointlab tune --loop torque`` on the default project (no identification: the thesis
    model): tuned.toml's gains pasted into [design.torque] pass every torque row of check;
    tune.json names the loop, the objective and its unit."""
    project = default_project_copy
    out = tmp_path / "tuned"
    stdout, data = tune_cli(project, "torque", out, capsys)
    assert "i (objective)" in stdout
    assert data["loop"] == "torque" and data["objective"] == "integral_gain"
    assert data["objective_before"] == 300 and data["objective_after"] > 300
    assert data["objective_unit"] == "1/s (the PI's i)" and data["robust"] is None
    assert "[design.torque]" in (out / "tuned.toml").read_text()
    text = project.read_text()
    project.write_text(text.replace("gains = { k = 10, i = 300 }          # Table 5.8",
                                    tuned_gains_line(out)))
    # (without an identification the speed loop's Table 5.8 gains fail their crossover
    # limit on the catalogue model, before and after: check exits 1 on those rows alone)
    rows = loop_check_rows(project, "torque", tmp_path / "checks.json")
    assert rows and all(r["pass"] for r in rows)


@pytest.mark.slow
def test_torque_bandwidth_objective_raises_the_crossover_and_passes_check(model):
    """objective = "bandwidth" on the torque loop: the first crossover of the discrete loop is
    at least the MIGO result's (the better verified point is kept), and check passes."""
    from design.drive.tune import objective_of

    r0 = tune_torque(model, SPEED, spec=TSPEC, speed_spec=SSPEC)
    r = tune_torque(model, SPEED, spec=TSPEC, speed_spec=SSPEC, objective="bandwidth")
    e = evaluate_torque(model, SPEED, r.gains, spec=TSPEC, speed_spec=SSPEC, with_report=False)
    assert all(c.passed for c in e.specs), [c.name for c in e.specs if not c.passed]
    wc0 = objective_of("bandwidth", model, r0.gains, spec=TSPEC, speed=SPEED, speed_spec=SSPEC)
    assert r.objective_value >= wc0
