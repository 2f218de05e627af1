"""`jointlab check --confidence` / `--worst-case` (docs/robust.md): nominal, bound, p_pass and
method for every spec in the table, checks.json and checks.xml; robust.json for the report;
bad flags are one error line."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import pytest

from jointlab import pipeline
from jointlab.cli import main
from reports.html import render_report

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
    rob = json.loads((tmp_path / "robust.json").read_text())
    j_g = next(p for p in rob["uncertainty"]["parameters"] if p["name"] == "J_g")
    assert j_g["distribution"] == "uniform"
    html = render_report({"robust": rob, "checks": data}, command="t", rendered_at="x")
    assert "Robust verdicts" in html and "could not be drawn" not in html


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
    assert rc == 0


def test_flags_without_a_gate_are_rejected(capsys):
    assert main(["check", PROJECT, "--samples", "100"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and "--confidence" in err[0]


def test_confidence_out_of_range(capsys):
    assert main(["check", PROJECT, "--confidence", "1.5"]) == 2
    assert capsys.readouterr().err.startswith("error:")
