"""`jointlab identify` on the bundled real data sets (datasets/real/*/project.toml)."""

from __future__ import annotations

import json

import pytest

from conftest import REAL
from jointlab.cli import main


def identify(name: str, tmp_path) -> dict:
    out = tmp_path / name
    assert main(["identify", str(REAL / name / "project.toml"), "--out", str(out)]) == 0
    provenance = json.loads((out / "provenance.json").read_text())
    assert all(len(entry["sha256"]) == 64 for entry in provenance["logs"])
    return json.loads((out / "identified.json").read_text())


def test_emps_identify_reproduces_published_idim(tmp_path):
    """EMPS_Description.pdf §3.4: M 95.1089, Fv 203.5034, Fc 20.3935, offset −3.1648 (0.1 %)."""
    entry = identify("emps", tmp_path)["idim"]
    params = entry["models"]["coulomb_viscous"]["params"]
    published = {"inertia": 95.1089, "F_vd": 203.5034, "F_vs": 20.3935, "offset": -3.1648}
    for name, value in published.items():
        assert params[name]["value"] == pytest.approx(value, rel=1e-3), name
    assert entry["selected"]["model"] == "coulomb_viscous"
    # cross-test on DATA_EMPS_PULSES: relative error 5.9824 %
    assert entry["validation"][0]["relative_error_percent"] == pytest.approx(5.9824, rel=1e-3)
    sim = entry["simulation"]["relative_errors_percent"]
    assert sim["position"] < 0.02 and sim["velocity"] < 0.3 and sim["force"] < 7.0
