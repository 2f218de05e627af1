"""``jointlab tune --robust --loop speed`` on the default project (datasets/thesis_drive, issue
21's done-when): the tuned gains, pasted into the project, pass ``check --worst-case`` on every
speed row (the worst value over the ±3σ box of the identified parameters, docs/robust.md).
The tuner's own gate is that search: the worst-case drive of a failing row (the discrete
overshoot, on this project) becomes a scenario and the tuning is repeated. End to end through
the CLI; slow (identify, the tuning with its gate rounds and two worst-case checks)."""

from __future__ import annotations

import json
import re
import shutil

import pytest

from conftest import REPO
from jointlab.cli import main

DEFAULT = REPO / "datasets" / "thesis_drive"


@pytest.mark.slow
def test_robust_tune_passes_check_worst_case_on_the_default_project(tmp_path, capsys):
    folder = tmp_path / "thesis"
    shutil.copytree(DEFAULT, folder)
    project = folder / "project.toml"
    original = project.read_text()
    ident = tmp_path / "ident"
    assert main(["identify", str(project), "--out", str(ident)]) == 0
    out = tmp_path / "tuned"
    assert main(["tune", str(project), "--loop", "speed", "--robust", "--identified",
                 str(ident / "identified.json"), "--out", str(out)]) == 0
    capsys.readouterr()
    assert project.read_text() == original      # the project's gains stay as they are
    data = json.loads((out / "tune.json").read_text())
    assert data["robust"]["gate"] == "worst_case" and data["robust"]["gate_rounds"] >= 1
    assert all(r["passed"] for r in data["constraints_after"])
    # paste tuned.toml's gains into the project and run check --worst-case
    gains_line = next(line for line in (out / "tuned.toml").read_text().splitlines()
                      if line.startswith("gains ="))
    pasted = re.sub(r"gains = \{ k = 0\.00312, i = 0\.312 \}", gains_line, original)
    assert pasted != original
    project.write_text(pasted)
    checks = tmp_path / "checks.json"
    main(["check", str(project), "--identified", str(ident / "identified.json"),
          "--worst-case", "--json", str(checks)])
    rows = [r for r in json.loads(checks.read_text())["checks"] if r["loop"] == "speed"]
    assert rows and all(r["pass"] for r in rows), [r["name"] for r in rows if not r["pass"]]
    assert any(r["name"] == "overshoot (discrete)" and r["method"].startswith("worst_case")
               for r in rows)
