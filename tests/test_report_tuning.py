"""issue 21: the report's "Tuning" section from tune.json (``jointlab tune --out`` into the
run's folder): present with tune.json, absent (and not listed as missing) without; the active
constraints shown are tune.json's; the stored curves are the loops check builds (their |S|
peak is check's modulus margin, the scenario band contains the nominal loop, a measured line
C·Ĝ of the model's own plant is the model loop); user text escaped; tune.json round trips
through :class:`design.drive.tune_artifact.TuneArtifact`."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import numpy as np
import pytest

from design.drive.filters import notch
from design.drive.loops import evaluate_speed, speed_plant_discrete
from design.drive.plant import PIGains
from design.drive.responses import freqresp
from design.drive.specs import SpeedSpec
from design.drive.tune import MeasuredLines
from design.drive.tune_artifact import TuneArtifact, TuneRow, TuneSolver, tune_curves
from jointlab.report_steps import read_artifacts
from reports.html import render_report
from sysid.models import DriveModel

SPEC = SpeedSpec(bandwidth_max_rad_s=220)      # the default project's speed specs
BEFORE = PIGains(0.0032, 0.32)                 # design_speed on the thesis drive (docs/tuning.md)
AFTER = PIGains(0.00202, 0.346)                # the tuned gains there
NAME = "<b>sweep</b> & co"                     # user text: an experiment name
EXAMPLE = Path(__file__).resolve().parents[1] / "datasets" / "examples" / "encoder_resonance"


def _rows(model, gains, spec, measured):
    r = evaluate_speed(model, gains, spec=spec, with_report=False)
    rows = [TuneRow(name=c.name, experiment=None, required=c.required, achieved=c.achieved,
                    passed=c.passed, unit=c.unit) for c in r.specs]
    return (*rows, TuneRow(name="modulus_margin (measured)", experiment=measured,
                           required=2.0, achieved=1.5, passed=True, unit="1"))


@pytest.fixture(scope="module")
def case():
    model = DriveModel.thesis()
    T = SPEC.sample_time_s
    spec_after = dataclasses.replace(SPEC, filters=(notch(170.0, depth_db=12.0, width_hz=40.0,
                                                          sample_time_s=T),))
    curves0 = tune_curves(model, spec_before=SPEC, spec_after=spec_after, before=BEFORE,
                          after=AFTER, modulus_margin_max=1.7)
    # a "measured" FRF that is the model's own discrete plant on every 10th stored frequency
    w = np.asarray(curves0.tuned.omega)[::10]
    G = freqresp(speed_plant_discrete(model, spec=SPEC), w)
    line = MeasuredLines(name=NAME, omega=w, G=G, radius=0.05 * np.abs(G))
    heavier = dataclasses.replace(model, J_m=1.5 * model.J_m)
    curves = tune_curves(model, spec_before=SPEC, spec_after=spec_after, before=BEFORE,
                         after=AFTER, measured=[line], scenarios=[model, heavier],
                         modulus_margin_max=1.7)
    art = TuneArtifact(
        kind="tune", loop="speed", objective="integral_gain", objective_before=BEFORE.i,
        objective_after=AFTER.i, project_gains=BEFORE, start=BEFORE, gains=AFTER,
        filters=spec_after.filters, modulus_margin_max=1.7,
        constraints_before=_rows(model, BEFORE, SPEC, NAME),
        constraints_after=_rows(model, AFTER, spec_after, NAME),
        active=(f"overshoot (discrete) of {NAME!r} = 0.1999 (bound 0.2)",),
        solver=TuneSolver(name="ipopt", status="Solve_Succeeded", iterations=42, rounds=3,
                          cpu_s=1.5),
        curves=curves)
    return model, spec_after, art


def _banner(html: str) -> str:
    m = re.search(r"Not in this report \(artifact absent\): ([^<]*)</p>", html)
    return m.group(1) if m else ""


def test_the_stored_loops_are_checks_loops(case):
    """The curves' max|S| of both discrete loops is check's ``modulus_margin (discrete)``
    (evaluate_speed, dense crossing search) to 0.5 % (the stored grid is 500 points); the
    discrete steps settle at 1 (integral action) with check's overshoot."""
    model, spec_after, art = case
    for loop, spec in ((art.curves.project, SPEC), (art.curves.tuned, spec_after)):
        r = evaluate_speed(model, loop.gains, spec=spec, with_report=False)
        by = {c.name: c.achieved for c in r.specs}
        ms = float(np.max(1 / np.abs(1 + np.asarray(loop.discrete))))
        assert ms == pytest.approx(by["modulus_margin (discrete)"], rel=5e-3)
        assert ms <= by["modulus_margin (discrete)"] * (1 + 1e-9)
        y = np.asarray(loop.step_discrete.y)
        assert y[-1] == pytest.approx(1.0, abs=2e-3)
        assert y.max() - 1 == pytest.approx(by["overshoot (discrete)"], abs=2e-3)
        assert loop.stable_continuous and loop.stable_discrete


def test_the_band_holds_the_nominal_loop_and_the_measured_line_is_the_model(case):
    """The scenario band (plant response × controller) and the stored loop (check's
    series connection) are two constructions of one loop: with the model among the
    scenarios the band contains the nominal |S| to round-off; a heavier motor moves it; a
    line measured on the model's own plant gives the model loop C·P, its disc |C|·radius."""
    _model, _spec, art = case
    c = art.curves
    S = 1 / np.abs(1 + np.asarray(c.tuned.discrete))
    band = next(b for b in c.scenarios if b.label == "tuned")
    assert band.count == 2 and len(band.nyquist) == 2
    assert np.all(np.asarray(band.s_min) <= S * (1 + 1e-9))
    assert np.all(np.asarray(band.s_max) >= S * (1 - 1e-9))
    assert np.max(np.asarray(band.s_max) - np.asarray(band.s_min)) > 1e-3
    np.testing.assert_allclose(band.nyquist[0], c.tuned.discrete, rtol=1e-9)
    m = c.measured[0]
    np.testing.assert_allclose(m.after, np.asarray(c.tuned.discrete)[::10], rtol=1e-9)
    np.testing.assert_allclose(m.before, np.asarray(c.project.discrete)[::10], rtol=1e-9)
    np.testing.assert_allclose(m.radius_after, 0.05 * np.abs(m.after), rtol=1e-9)


def test_tune_json_round_trips(case):
    art = case[2]
    assert TuneArtifact.from_dict(json.loads(json.dumps(art.to_dict()))) == art


def test_section_present_with_tune_json(case, tmp_path):
    """tune.json alone in OUT: the section with its tables and four figures, the active
    constraint as tune.json says it, user text escaped, not listed as absent."""
    art = case[2]
    (tmp_path / "tune.json").write_text(json.dumps(art.to_dict()), encoding="utf-8")
    artifacts = read_artifacts(tmp_path)         # what `jointlab report --out` reads
    assert set(artifacts) == {"tune"}
    html = render_report(artifacts, command="jointlab report p.toml", rendered_at="x",
                         workers=1)
    sec = re.search(r'<section id="tuning".*?</section>', html, re.S).group(0)
    assert "could not be drawn" not in html and "not available" not in sec
    assert sec.count("<svg") == 4
    lst = re.search(r"Active constraints at the optimum</p>\s*<ul>(.*?)</ul>", sec, re.S)
    shown = re.findall(r"<li>(.*?)</li>", lst.group(1))
    assert shown == ["overshoot (discrete) of &#39;&lt;b&gt;sweep&lt;/b&gt; &amp; co&#39; = "
                     "0.1999 (bound 0.2)"]
    assert "<b>sweep</b>" not in html and "&lt;b&gt;sweep&lt;/b&gt; &amp; co" in sec
    assert "notch 170 Hz" in sec and "0.346" in sec and "+8.1%" in sec
    worst = max(next(b for b in art.curves.scenarios if b.label == "tuned").s_max)
    assert f"over 2 --robust scenarios (drives of the robust box; their largest |S| " \
           f"{worst:.4g}, bound 1.7)" in sec
    assert "Tuning" not in _banner(html)


def test_section_absent_without_tune_json():
    html = render_report({}, command="jointlab report p.toml", rendered_at="x", workers=1)
    sec = re.search(r'<section id="tuning".*?</section>', html, re.S).group(0)
    assert "Not tuned: `jointlab tune PROJECT --loop speed --out OUT`" in sec
    assert "<svg" not in sec
    assert "Tuning" not in _banner(html)       # a command of its own: not listed as missing


@pytest.mark.slow
def test_tune_into_the_run_folder_then_report(tmp_path, capsys):
    """The user's way (docs/tuning.md): identify into OUT, `jointlab tune --out OUT` (reads
    OUT/identified.json, keeps it), `jointlab report --out OUT`: the section lists exactly
    tune.json's active constraints; the measured line's |S| peak is the measured check's
    modulus margin (which interpolates between lines: at most 5 % above)."""
    from jointlab.cli import main

    out = tmp_path / "run"
    project = str(EXAMPLE / "project.toml")
    assert main(["identify", project, "--out", str(out)]) == 0
    assert main(["tune", project, "--loop", "speed", "--identified",
                 str(out / "identified.json"), "--out", str(out)]) == 0
    assert {"identified.json", "tune.json", "tuned.toml"} <= {p.name for p in out.iterdir()}
    data = json.loads((out / "tune.json").read_text())
    art = TuneArtifact.from_dict(data)
    assert art.to_dict() == data
    row = next(r for r in art.constraints_after if r.name == "modulus_margin (measured)")
    m = art.curves.measured[0]
    peak = float(np.max(1 / np.abs(1 + np.asarray(m.after))))
    assert peak <= row.achieved * (1 + 1e-9) and row.achieved <= 1.05 * peak
    assert main(["report", project, "--out", str(out)]) == 0
    capsys.readouterr()
    html = (out / "report.html").read_text()
    sec = re.search(r'<section id="tuning".*?</section>', html, re.S).group(0)
    lst = re.search(r"Active constraints at the optimum</p>\s*<ul>(.*?)</ul>", sec, re.S)
    import html as html_lib

    shown = [html_lib.unescape(s) for s in re.findall(r"<li>(.*?)</li>", lst.group(1))]
    assert shown == data["active"] and shown
    assert sec.count("<svg") == 4 and "could not be drawn" not in html
