"""`jointlab check --confidence` / `--worst-case` (docs/robust.md): nominal, bound, p_pass and
method for every spec in the table, checks.json and checks.xml; robust.json for the report;
bad flags are one error line."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import pytest

from design.drive.robust.artifact import RobustArtifact
from jointlab import pipeline
from jointlab.artifacts import write_json
from jointlab.cli import main
from reports.artifacts import typed
from reports.html import render_report
from sysid.errors import ArtifactError

PROJECT = str(pipeline.DEFAULT_PROJECT)
KEYS = ("nominal", "bound", "p_pass", "method")


@pytest.fixture(scope="module")
def identified_path(tmp_path_factory):
    return pipeline.identify(pipeline.load(None), out=tmp_path_factory.mktemp("ident"))


def _run(args, tmp_path, capsys):
    js, xml = tmp_path / "checks.json", tmp_path / "checks.xml"
    rc = main(["check", PROJECT, *args, "--json", str(js), "--junit", str(xml)])
    out = capsys.readouterr()
    return rc, out, json.loads(js.read_text()), ET.parse(xml).getroot()


def _assert_everywhere(out, data, xml):
    rows = data["checks"]
    assert rows and all(all(k in r for k in KEYS) for r in rows)
    lines = out.out.splitlines()
    assert lines[0].startswith("drive model checked:")  # the model line comes first
    header = lines[1]
    assert "bound" in header and "P(pass)" in header and "method" in header
    for case in xml.iter("testcase"):
        names = {p.get("name") for p in case.iter("property")}
        assert set(KEYS) <= names
    return rows


@pytest.mark.slow  # identify + robust check of the default project, ~17 s CPU (issue 23)
def test_confidence_gate(identified_path, tmp_path, capsys):
    rc, out, data, xml = _run(["--identified", str(identified_path), "--confidence", "0.95",
                               "--samples", "60", "--seed", "3"], tmp_path, capsys)
    rows = _assert_everywhere(out, data, xml)
    pm = next(r for r in rows if r["loop"] == "speed" and r["name"] == "phase_margin (continuous)")
    # the 5 % quantile of the PM is below the nominal PM and above the 45° spec
    assert pm["required"] < pm["bound"] < pm["nominal"] and pm["p_pass"] == 1.0
    assert pm["method"].startswith("monte_carlo")
    stable = next(r for r in rows if r["name"] == "stable (continuous)")
    assert stable["bound"] == 1.0          # P(stable)
    pos = next(r for r in rows if r["loop"] == "position")
    assert pos["method"] == "nominal" and pos["p_pass"] is None
    assert rc == 0 and data["passed"]       # the default project's specs hold at 95 %
    text = (tmp_path / "robust.json").read_text()
    rob = json.loads(text)
    assert rob["artifact"] == "robust" and rob["version"] == 1
    j_g = next(p for p in rob["uncertainty"]["parameters"] if p["name"] == "J_g")
    assert j_g["distribution"] == "uniform"
    obj = RobustArtifact.from_dict(rob)
    assert obj.mode == "confidence" and obj.box is None and obj.worst_case is None
    # robust.json holds the model's rows; the measured loop's rows (method "measured": their
    # interval is the FRF's) are in checks.json only
    model_rows = [r for r in data["checks"] if r["method"] != "measured"]
    assert {r["name"] for r in data["checks"] if r["method"] == "measured"} == {
        "stable (measured)", "phase_margin (measured)", "gain_margin (measured)",
        "modulus_margin (measured)"}
    assert [r.to_dict() for r in obj.checks] == model_rows
    assert write_json(tmp_path / "again.json", obj).read_text() == text  # the identical JSON
    html = render_report({"robust": rob, "checks": data}, command="t", rendered_at="x")
    assert "Robust verdicts" in html and "could not be drawn" not in html
    for version in (0, 2):
        with pytest.raises(ArtifactError, match="robust.json has format version"):
            RobustArtifact.from_dict({**rob, "version": version})
        with pytest.raises(ArtifactError, match="robust.json cannot be read"):
            typed({"robust": {**rob, "version": version}})
    with pytest.raises(ArtifactError, match="not a jointlab robust.json"):
        RobustArtifact.from_dict({k: v for k, v in rob.items() if k != "artifact"})


@pytest.mark.slow  # identify + robust check of the default project, ~17 s CPU (issue 23)
def test_worst_case_gate(identified_path, tmp_path, capsys):
    rc, out, data, xml = _run(["--identified", str(identified_path), "--worst-case",
                               "--samples", "20"], tmp_path, capsys)
    rows = _assert_everywhere(out, data, xml)
    routh = next(r for r in rows if r["name"] == "routh_hurwitz")
    assert routh["method"] in ("kharitonov", "edge_search") and routh["bound"] is True
    pm = next(r for r in rows if r["loop"] == "speed" and r["name"] == "phase_margin (continuous)")
    assert pm["method"].startswith("worst_case") and pm["bound"] < pm["nominal"]
    rob = json.loads((tmp_path / "robust.json").read_text())
    assert set(rob["box"]["parameters"]) >= {"J_g", "J_l", "J_m"}
    obj = RobustArtifact.from_dict(rob)
    assert obj.mode == "worst_case" and obj.robust_stability_torque.method == routh["method"]
    assert set(obj.box.parameters) >= {"J_g", "J_l", "J_m"} and obj.worst_case
    html = render_report({"robust": rob, "checks": data}, command="t", rendered_at="x")
    assert "Worst case over the box" in html and "could not be drawn" not in html
    assert rc == 0


def test_flags_without_a_gate_are_rejected(capsys):
    assert main(["check", PROJECT, "--samples", "100"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and "--confidence" in err[0]


def test_confidence_out_of_range(capsys):
    assert main(["check", PROJECT, "--confidence", "1.5"]) == 2
    assert capsys.readouterr().err.startswith("error:")
