"""jointlab design / check on a project with no experiments (thesis parameters)."""

import json
import xml.etree.ElementTree as ET

import pytest

from jointlab.cli import main

BASE = """name = "t"
[drive]
gear_ratio = 100
[design.speed]
phase_margin_deg = 45
overshoot_max = 0.20
settling_time_max_s = 0.100
bandwidth_max_rad_s = {speed_bw}
zero_rad_s = 100
max_speed_rad_s = 700
sample_time_s = 0.001
gains = {{ k = 0.00312, i = 0.312 }}
[design.torque]
bandwidth_rad_s = 30
settling_time_max_s = {torque_ts}
overshoot_max = {torque_os}
sample_time_s = 0.004
gains = {{ k = 10, i = {i_tau} }}
[design.position]
k_p_range = [0.001, 200]
d_p_range = [0.001, {d_p_max}]
sample_time_s = 0.006
"""
# The specs Table 5.8's gains meet on this model (docs/design.md): speed crossover 207 rad/s,
# torque overshoot 0.48/0.53 (type-2 loop), settling 0.59 s.
# The sampled 6 ms PD with its one-sample delay is stable up to d_p ~ 3 N·m·s/rad, not up to
# Table 5.8's 10 (issue 11; tests/test_loops.py).
HONEST = dict(speed_bw=220, torque_ts=0.7, torque_os=0.6, i_tau=300, d_p_max=3)


def _write(tmp_path, **kw):
    p = tmp_path / "project.toml"
    p.write_text(BASE.format(**{**HONEST, **kw}), encoding="utf-8")
    return p


def test_design_writes_design_json(tmp_path):
    p = _write(tmp_path)
    assert main(["design", str(p), "--out", str(tmp_path / "out")]) == 0
    d = json.loads((tmp_path / "out" / "design.json").read_text())
    assert (tmp_path / "out" / "design.json").stat().st_size < 2e6
    for loop in ("speed", "torque"):
        ol = d[loop]["open_loop"]
        assert ol["discrete"]["dt"] > 0 and ol["continuous"]["A"]
        assert d[loop]["firmware"]["gains"]
    assert d["parameter_sources"]["J_m"] == "thesis"


def test_check_passes_and_fails_on_routh_bound(tmp_path, capsys):
    p = _write(tmp_path)
    assert main(["check", str(p), "--json", str(tmp_path / "c.json"),
                 "--junit", str(tmp_path / "c.xml")]) == 0
    # i_tau 10x the Routh bound (2569 at k_tau = 10)
    p = _write(tmp_path, i_tau=25690)
    assert main(["check", str(p), "--json", str(tmp_path / "c.json"),
                 "--junit", str(tmp_path / "c.xml")]) == 1
    err = capsys.readouterr().err
    assert "torque.routh_hurwitz" in err
    data = json.loads((tmp_path / "c.json").read_text())
    assert not data["passed"] and data["n_failed"] >= 1
    suite = ET.parse(tmp_path / "c.xml").getroot()
    assert suite.get("name") == "jointlab check"
    assert len(suite.findall("testcase/failure")) == data["n_failed"]


def test_thesis_literal_specs_fail_for_table_5_8(tmp_path, capsys):
    """With the thesis's literal specs (crossover < 200 rad/s, no overshoot, t_s <= 0.5 s) the
    Table 5.8 gains fail on this model, and the check says which."""
    p = _write(tmp_path, speed_bw=200, torque_ts=0.5, torque_os=0.0)
    assert main(["check", str(p)]) == 1
    err = capsys.readouterr().err
    assert "speed.crossover_frequency" in err and "torque.overshoot" in err


def _design_and_check(tmp_path, **kw):
    from jointlab import design_steps
    from jointlab.pipeline import load

    project = load(_write(tmp_path, **kw))
    d = json.loads(json.dumps(design_steps.design(project, identified=None).to_dict()))
    return project, d


@pytest.mark.slow  # two or three design runs, 3-4 s CPU (issue 23)
@pytest.mark.parametrize("kw", [{}, {"speed_bw": 200, "torque_ts": 0.5, "torque_os": 0.0}])
def test_check_reusing_design_json_is_identical(tmp_path, kw):
    """jointlab run hands design.json to check: reused and recomputed checks give the same
    status, table, checks.json and JUnit XML (a passing and a failing project)."""
    from jointlab import design_steps

    project, d = _design_and_check(tmp_path, **kw)
    out = {}
    for tag, des in (("fresh", None), ("reused", d)):
        msgs = []
        st = design_steps.check(project, identified=None, design=des, progress=msgs.append,
                                json_path=tmp_path / f"{tag}.json",
                                junit=tmp_path / f"{tag}.xml")
        out[tag] = (st, (tmp_path / f"{tag}.json").read_bytes(),
                    (tmp_path / f"{tag}.xml").read_bytes(), msgs)
    assert out["fresh"][:3] == out["reused"][:3]
    assert "check: reusing the evaluations of design.json" in out["reused"][3]
    assert "check: speed loop" in out["fresh"][3]
    assert out["fresh"][0].passed == (not kw)


@pytest.mark.slow  # tens of seconds of CPU (issue 23: the fast inner loop)
def test_check_reuses_only_matching_design_json(tmp_path):
    """The stored evaluation is what check reports when check_inputs match (a marked value
    comes through), and is ignored when the model, a spec or a gain differs."""
    from jointlab import design_steps

    project, d = _design_and_check(tmp_path)
    marked = json.loads(json.dumps(d))
    marked["speed"]["firmware"]["specs"][2]["note"] = "from design.json"
    st = design_steps.check(project, identified=None, design=marked,
                            json_path=tmp_path / "c.json")
    rows = json.loads((tmp_path / "c.json").read_text())["checks"]
    assert st.passed and rows[2]["note"] == "from design.json"
    for path, value in ((("drive", "J_l"), 4.4e-6), (("specs", "torque", "overshoot_max"), 0.5),
                        (("gains", "torque", "i"), 301.0)):
        other = json.loads(json.dumps(marked))
        node = other["check_inputs"]
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value
        msgs = []
        design_steps.check(project, identified=None, design=other, progress=msgs.append,
                           json_path=tmp_path / "c.json")
        rows = json.loads((tmp_path / "c.json").read_text())["checks"]
        assert rows[2]["note"] != "from design.json", path
        assert "check: design.json was made on other inputs; evaluating" in msgs


def test_table_5_8_d_p_range_fails_the_sampled_position_loop(tmp_path, capsys):
    """d_p up to 10 is stable in continuous time but not sampled at 6 ms with its delay."""
    p = _write(tmp_path, d_p_max=10)
    assert main(["check", str(p)]) == 1
    err = capsys.readouterr().err
    assert "position.stable_over_range (discrete)" in err
    assert "position.stable_over_range (continuous)" not in err


@pytest.mark.slow  # tens of seconds of CPU (issue 23: the fast inner loop)
def test_every_loop_in_design_json_is_reproduced_by_python_control(tmp_path):
    """Issue 11: from the state space written to design.json alone, python-control's closed-
    loop eigenvalues give the verdict's stability and its stability_margins (on
    python-control's own frequency response of that state space, 20 000 log points up to
    Nyquist) contain the verdict's phase margin (0.05 deg) at its crossover (1e-4 relative,
    the interpolation of a 0.09 % grid), and its highest crossover. num/den are written only
    where they are well conditioned."""
    import control as ct
    import numpy as np

    from design.drive.realisation import state_space_from_dict

    p = _write(tmp_path)
    assert main(["design", str(p), "--out", str(tmp_path / "out")]) == 0
    d = json.loads((tmp_path / "out" / "design.json").read_text())
    n = 0
    for loop in ("speed", "torque"):
        for entry in (d[loop], d[loop]["firmware"]):
            ss_plant = state_space_from_dict(entry["plant"]["state_space"])
            assert ss_plant.ninputs == 1 and entry["plant"]["state_space"]["inputs"]
            for tag in ("continuous", "discrete"):
                art, v = entry["open_loop"][tag], entry["verdict"][tag]
                L = state_space_from_dict(art)
                assert (L.dt or 0.0) == art["dt"]
                e = np.linalg.eigvals(ct.feedback(L, 1).A)
                assert bool(np.all(np.abs(e) < 1) if L.dt else np.all(e.real < 0)) \
                    == v["stable"]
                top = np.pi / L.dt if L.dt else 1e5
                F = ct.frd(L, np.geomspace(1e-2, top * (1 - 1e-9), 20000))
                _, pms, _, _, wgs, _ = ct.stability_margins(F, returnall=True)
                pms, wgs = np.atleast_1d(pms), np.atleast_1d(wgs)
                j = int(np.argmin(np.abs(wgs - v["phase_margin_omega_rad_s"])))
                assert wgs[j] == pytest.approx(v["phase_margin_omega_rad_s"], rel=1e-4)
                assert pms[j] == pytest.approx(v["phase_margin_deg"], abs=0.05)
                assert max(wgs) == pytest.approx(v["crossover_frequency_rad_s"], rel=1e-4)
                if art["tf_well_conditioned"]:
                    tf = ct.tf(art["num"], art["den"], art["dt"])
                    w = np.geomspace(1.0, top * 0.9, 50)
                    np.testing.assert_allclose(
                        ct.frequency_response(tf, w).magnitude.ravel(),
                        ct.frequency_response(L, w).magnitude.ravel(), rtol=1e-6)
                else:
                    assert art["num"] is None and art["den"] is None
                n += 1
    assert n == 8
    # the report's Routh region: small k included, each bound confirmed by the eigenvalues
    # of the closed loop of the PI on the plant written next to it
    routh = d["torque"]["report"]["routh"]
    G = state_space_from_dict(routh["plant"])
    reg = routh["region"]
    assert min(reg["k"]) <= 0.1 and reg["status"][0] == "bounded"
    for k, i_up in list(zip(reg["k"], reg["i_upper"], strict=True))[::6]:
        for f, want in ((1 - 1e-6, True), (1 + 1e-6, False)):
            C = ct.ss([[0.0]], [[1.0]], [[f * i_up]], [[k]])
            e = np.linalg.eigvals(ct.feedback(ct.series(C, G), 1).A)
            assert bool(np.all(e.real < 0)) == want, (k, i_up, f)


@pytest.mark.slow  # two or three design runs, 3-4 s CPU (issue 23)
def test_check_recomputes_when_design_json_is_of_another_version_or_refused(tmp_path):
    """design.json is read into its object (design.drive.artifacts.DesignArtifact): a file of
    another format version, or with a value a record refuses (an unknown actuation), is not reused;
    the check evaluates afresh and gives the same rows as without it."""
    from jointlab import design_steps

    project, d = _design_and_check(tmp_path)
    fresh = design_steps.check(project, identified=None, json_path=tmp_path / "fresh.json")
    refused = json.loads(json.dumps(d))
    refused["check_inputs"]["plant_options"]["actuation"] = "magic"
    for tag, other in (("version", dict(d, version=2)), ("refused", refused)):
        msgs = []
        st = design_steps.check(project, identified=None, design=other, progress=msgs.append,
                                json_path=tmp_path / f"{tag}.json")
        assert "check: design.json was made on other inputs; evaluating" in msgs
        assert st == fresh
        assert (tmp_path / f"{tag}.json").read_bytes() == (tmp_path / "fresh.json").read_bytes()
