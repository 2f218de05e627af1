"""``jointlab tune`` (issue 21) on datasets/examples/encoder_resonance, a drive whose encoder
coupling has a resonance (170 Hz) its two-mass model lacks, logged in closed loop with the
multisine (sysid.frequency.closedloop): the tuned speed PI meets modulus_margin_max,
phase_margin_deg and gain_margin_min_db on the TRUE loop (the twin with the coupling, dense
evaluation and closed-loop poles: design.drive.stability.analyse_loop), its integral gain is
within 5 % of a brute-force (k, i) grid on the true loop under the same constraints, the
written tuned.toml pastes into the project and passes check, and the errors are one line."""

from __future__ import annotations

import json
import math
import shutil

import control as ct
import numpy as np
import pytest

from conftest import REPO
from design.drive.filters import filter_system, firmware_controller
from design.drive.plant import PIGains, speed_plant
from design.drive.sampled import delay, zoh_with_speed_estimate
from design.drive.stability import analyse_loop, sensitivity_peak
from jointlab import pipeline, tune_steps
from jointlab.cli import main
from jointlab.export_steps import read_identified
from jointlab.synthetic import encoder_coupling, truth

EXAMPLE = REPO / "datasets" / "examples" / "encoder_resonance"
T = 1e-3
#: the issue's tolerances on the true loop: max|S|, phase margin (deg), gain margin (dB)
TOL_MS, TOL_PM, TOL_GM = 0.05, 1.0, 0.5


def _true_plant():
    """What the firmware's speed PI drives in the twin: the coupling, ZOH, the backward
    difference and one sample of computation delay (as the sweep was simulated)."""
    G = ct.series(speed_plant(truth(), load="free"), encoder_coupling())
    return ct.series(delay(1, T), zoh_with_speed_estimate(G, T))


def _true_margins(gains, filters=()):
    L = ct.series(firmware_controller(gains, filters, dt=T), _true_plant())
    v = analyse_loop(L)
    ms = sensitivity_peak(L)[0] if v.stable else math.inf
    return v.stable, v.phase_margin_deg, min(v.gain_margin_upper_db,
                                             v.gain_margin_lower_db), ms


def _brute_force(ks, i_grid, *, ms, pm, gm, filters=()):
    """The largest i over the (k, i) grid whose TRUE loop meets max|S| <= ms, PM >= pm and
    GM >= gm: screened on a dense grid (20000 points to Nyquist), the candidate confirmed by
    analyse_loop (poles first)."""
    P = _true_plant()
    w = np.geomspace(0.5, math.pi / T * (1 - 1e-6), 20000)
    z = np.exp(1j * w * T)
    Pw = ct.frequency_response(P, w).complex.ravel()
    if filters:
        Pw = Pw * ct.frequency_response(filter_system(filters, dt=T), w).complex.ravel()
    a, b = Pw, Pw * T * z / (z - 1)
    best = 0.0
    for k in ks:
        L = k * a[None, :] + i_grid[:, None] * b[None, :]
        ok = np.min(np.abs(1 + L), axis=1) >= 1 / ms
        lm = np.log(np.abs(L))
        cross = (lm[:, :-1] > 0) != (lm[:, 1:] > 0)
        ok &= ~np.any(cross & (180 - np.degrees(np.abs(np.angle(L[:, :-1]))) < pm), axis=1)
        neg = (np.sign(L.imag[:, :-1]) != np.sign(L.imag[:, 1:])) & (L.real[:, :-1] < 0)
        mag = np.abs(L[:, :-1])
        ok &= ~np.any(neg & (mag > 10 ** (-gm / 20)) & (mag < 10 ** (gm / 20)), axis=1)
        for j in np.flatnonzero(ok)[::-1]:
            if i_grid[j] <= best:
                break
            st, p, g, m = _true_margins(PIGains(k, i_grid[j]), filters)
            if st and p >= pm and g >= gm and m <= ms:
                best = float(i_grid[j])
                break
    return best


@pytest.fixture(scope="module")
def identified(tmp_path_factory):
    out = tmp_path_factory.mktemp("ident")
    assert main(["identify", str(EXAMPLE / "project.toml"), "--out", str(out)]) == 0
    return out / "identified.json"


def _project_copy(tmp_path, **replace: str):
    """The example in a folder of its own, with ``old = new`` line replacements."""
    folder = tmp_path / "enc"
    if folder.exists():
        shutil.rmtree(folder)
    shutil.copytree(EXAMPLE, folder)
    text = (folder / "project.toml").read_text()
    for old, new in replace.items():
        assert old in text
        text = text.replace(old, new)
    (folder / "project.toml").write_text(text)
    return folder / "project.toml"


#: the frequency-domain specs only (the time-domain ones relaxed): the three margins bind
MARGINS_ONLY = {"overshoot_max = 0.20": "overshoot_max = 1.0",
                "settling_time_max_s = 0.100": "settling_time_max_s = 1.0",
                "bandwidth_max_rad_s = 220": "bandwidth_max_rad_s = 5000"}


@pytest.fixture(scope="module")
def margins_only(tmp_path_factory, identified):
    project = pipeline.load(_project_copy(tmp_path_factory.mktemp("m"), **MARGINS_ONLY))
    return project, read_identified(identified, project)


@pytest.fixture(scope="module")
def plain(margins_only):
    project, ident = margins_only
    return tune_steps.tune(project, loop="speed", identified=ident)


@pytest.mark.slow
def test_tuned_pi_meets_the_margins_on_the_true_loop_near_the_brute_force_best(plain):
    g = plain.result.gains
    stable, pm, gm, ms = _true_margins(g)
    assert stable
    assert ms <= 2.0 + TOL_MS and pm >= 45.0 - TOL_PM and gm >= 6.0 - TOL_GM, (ms, pm, gm)
    # the project's Table 5.8 gains fail max|S| on the true loop: the tuner fixed it
    assert _true_margins(PIGains(0.00312, 0.312))[3] > 2.0 + TOL_MS
    best = _brute_force(g.k * np.linspace(0.3, 2.0, 60), g.i * np.geomspace(0.5, 2.0, 300),
                        ms=2.0, pm=45.0, gm=6.0)
    assert best > 0
    assert g.i >= 0.95 * best, (g.i, best)


@pytest.mark.slow
@pytest.mark.slow
def test_filters_place_a_notch_at_the_measured_resonance(margins_only, plain):
    """--filters: one notch at the sweep's resonance (the coupling's 170 Hz), the integral gain
    rises and the three margins still hold on the true loop, with the notch in it."""
    project, ident = margins_only
    o = tune_steps.tune(project, loop="speed", identified=ident, filters=True)
    assert [f.type for f in o.filters] == ["notch"]
    assert o.filters[0].f_hz == pytest.approx(170.0, abs=2.0)
    assert o.result.gains.i > plain.result.gains.i
    stable, pm, gm, ms = _true_margins(o.result.gains, o.filters)
    assert stable
    assert ms <= 2.0 + TOL_MS and pm >= 45.0 - TOL_PM and gm >= 6.0 - TOL_GM, (ms, pm, gm)
    toml = tune_steps.tuned_toml(o)
    assert "type = \"notch\"" in toml and "b = [" in toml and "a = [1.0, " in toml


@pytest.mark.slow  # tune + check of the default project, ~12 s CPU (issue 23)
def test_cli_writes_tuned_toml_that_passes_check(tmp_path, identified, capsys):
    """The example's own specs: tune exits 0 and prints the comparison table; tuned.toml pasted
    into the project (its [design.speed] gains replaced) passes check, where the project's
    gains fail modulus_margin (measured); tune.json holds what docs/interface.md says."""
    path = _project_copy(tmp_path)
    out = tmp_path / "tuned"
    assert main(["tune", str(path), "--loop", "speed", "--identified", str(identified),
                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "project" in printed and "tuned" in printed and "modulus_margin (measured)" in printed
    tuned = (out / "tuned.toml").read_text()
    assert "[design.speed]" in tuned and "gains = { k = " in tuned
    data = json.loads((out / "tune.json").read_text())
    for key in ("objective", "objective_before", "objective_after", "gains", "project_gains",
                "constraints_before", "constraints_after", "active", "solver", "filters"):
        assert key in data, key
    assert data["solver"]["status"] == "Solve_Succeeded" and data["solver"]["iterations"] > 0
    assert data["objective_before"] == 0.312
    before = {(r["name"], r["experiment"]): r for r in data["constraints_before"]}
    after = {(r["name"], r["experiment"]): r for r in data["constraints_after"]}
    assert not before[("modulus_margin (measured)", "sweep")]["passed"]
    assert all(r["passed"] for r in after.values())
    # paste: the gains line replaces the project's
    text = path.read_text()
    gains_line = next(line for line in tuned.splitlines() if line.startswith("gains ="))
    text = text.replace("gains = { k = 0.00312, i = 0.312 }   # Table 5.8", gains_line)
    path.write_text(text)
    assert main(["check", str(path), "--identified", str(identified)]) == 0
    capsys.readouterr()
    assert main(["check", str(EXAMPLE / "project.toml"), "--identified", str(identified)]) == 1


@pytest.mark.slow
def test_specs_no_gains_meet_are_one_line_exit_2(tmp_path, capsys):
    """A 90° phase margin is out of reach of a PI on an integrating plant with delay (its phase
    is below -90° at every frequency): the NLP's margin lenses leave only gains too small for
    the settling time, which check then names as binding; exit 2, nothing written."""
    path = _project_copy(tmp_path, **{"phase_margin_deg = 45": "phase_margin_deg = 90"})
    out = tmp_path / "tuned"
    assert main(["tune", str(path), "--loop", "speed", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("error: tune: no speed PI passes check") and "binding: " in err
    assert "settling_time" in err or "phase_margin" in err
    assert not out.exists()     # nothing written, no best infeasible gains


def test_unknown_objectives_typos_and_the_position_loop_are_one_line(tmp_path, capsys):
    path = _project_copy(tmp_path, **{"[design.torque]": "[design.speed.tune]\nobjective = "
                                      "\"fast\"\n\n[design.torque]"})
    assert main(["tune", str(path), "--loop", "speed", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "tune.objective = 'fast' is not one of integral_gain, stiffness, bandwidth, iae" \
        in err
    text = path.read_text()
    # a PD's objective on a PI loop (and a PI's on the PD) is one line naming the loop's own
    path.write_text(text.replace("objective = \"fast\"", "objective = \"stiffness\""))
    assert main(["tune", str(path), "--loop", "speed", "--out", str(tmp_path / "o")]) == 2
    assert "'stiffness' is not one of the speed loop's 'integral_gain', 'bandwidth', 'iae'" \
        in capsys.readouterr().err
    path.write_text(text.replace("objective = \"fast\"", "objective = \"integral_gain\"")
                    .replace("[design.speed.tune]", "[design.position.tune]"))
    assert main(["tune", str(path), "--loop", "position", "--out", str(tmp_path / "o")]) == 2
    assert "not one of the position loop's 'stiffness', 'bandwidth', 'iae'" \
        in capsys.readouterr().err
    path.write_text(text.replace("objective = \"fast\"", "objectiv = \"iae\""))
    assert main(["tune", str(path), "--loop", "speed", "--out", str(tmp_path / "o")]) == 2
    assert "did you mean 'objective'" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_a_filter_entry_takes_its_own_b_a_and_refuses_others():
    """tuned.toml's filter entries (with b, a) paste into a project; coefficients that are not
    the parameters' own are one line naming the entry."""
    import tomllib

    from design.drive.filters import filters_from_table, notch
    from sysid.errors import ProjectError

    f = notch(170.26, depth_db=17.9, width_hz=19.7, sample_time_s=T)
    line = tune_steps._toml(list(f.b))
    entry = tomllib.loads(f"e = {{ type = \"notch\", f_hz = 170.26, depth_db = 17.9, "
                          f"width_hz = 19.7, b = {line}, a = {tune_steps._toml(list(f.a))} }}")
    (got,) = filters_from_table([entry["e"]], sample_time_s=T, where="[design.speed]")
    assert got.b == f.b and got.a == f.a and got.a[0] == 1.0
    bad = dict(entry["e"], b=[x * 1.001 for x in f.b])
    with pytest.raises(ProjectError, match=r"filters\[0\]\.b = .* is not the notch's own"):
        filters_from_table([bad], sample_time_s=T, where="[design.speed]")


def test_filters_without_an_identification_is_one_line(tmp_path, capsys, monkeypatch):
    """No --identified, no OUT/identified.json, no out/<name>/identified.json: --filters has no
    measured resonance to place a notch at and says so (and how to get one), exit 2, nothing
    written (it named identified.json's FRFs, as if one had been read)."""
    monkeypatch.chdir(tmp_path)
    path = _project_copy(tmp_path)
    assert main(["tune", str(path), "--loop", "speed", "--filters", "--out", "o"]) == 2
    captured = capsys.readouterr()
    assert "no identified.json in o or out/" in captured.err   # the progress line says so
    err = captured.err.strip().splitlines()[-1]
    assert err.startswith("error: tune --filters: no identified.json") and \
        "jointlab identify" in err
    assert not (tmp_path / "o").exists()


@pytest.mark.slow  # one tune of the example, ~12 s CPU
def test_tune_reads_the_identification_of_its_out_folder_first(tmp_path, identified, capsys,
                                                               monkeypatch):
    """`jointlab run P --out X` then `jointlab tune P --out X`: tune reads X/identified.json,
    not a stale out/<name>/identified.json of another run (it read the latter before)."""
    monkeypatch.chdir(tmp_path)
    path = _project_copy(tmp_path)
    stale = tmp_path / "out" / pipeline.load(path).name / "identified.json"
    stale.parent.mkdir(parents=True)
    stale.write_text("{\"not\": \"an identification\"}")
    out = tmp_path / "run"
    out.mkdir()
    shutil.copy(identified, out / "identified.json")
    assert main(["tune", str(path), "--loop", "speed", "--filters", "--out", str(out)]) == 0
    assert f"the drive identified in {out / 'identified.json'}" in capsys.readouterr().err
    assert "notch" in (out / "tuned.toml").read_text()
