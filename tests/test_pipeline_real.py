"""`jointlab identify` on the bundled real data sets (datasets/real/*/project.toml)."""

from __future__ import annotations

import json

import pytest

from conftest import REAL
from jointlab.cli import main


def identify(name: str, tmp_path):
    """identified.json of ``jointlab identify``, read the way the stages read it."""
    from sysid.identified import IdentifiedArtifact

    out = tmp_path / name
    assert main(["identify", str(REAL / name / "project.toml"), "--out", str(out)]) == 0
    provenance = json.loads((out / "provenance.json").read_text())
    assert all(len(entry["sha256"]) == 64 for entry in provenance["logs"])
    return IdentifiedArtifact.from_dict(json.loads((out / "identified.json").read_text()))


def test_emps_identify_reproduces_published_idim(tmp_path):
    """EMPS_Description.pdf §3.4: M 95.1089, Fv 203.5034, Fc 20.3935, offset −3.1648 (0.1 %)."""
    entry = identify("emps", tmp_path)["idim"]
    fit = entry.models["coulomb_viscous"]
    published = {"inertia": 95.1089, "F_vd": 203.5034, "F_vs": 20.3935, "offset": -3.1648}
    for name, value in published.items():
        assert fit[name].value == pytest.approx(value, rel=1e-3), name
    assert entry.selected.model == "coulomb_viscous"
    # cross-test on DATA_EMPS_PULSES: relative error 5.9824 %
    assert entry.validation[0].relative_error_percent == pytest.approx(5.9824, rel=1e-3)
    sim = entry.simulation.relative_errors_percent
    assert sim["position"] < 0.02 and sim["velocity"] < 0.3 and sim["force"] < 7.0


def test_sea_spring_identify_matches_reproduced_stiffness(tmp_path):
    """Tregear (2023): per-test k = linregress slope; stiffness_results_reproduced.csv."""
    import csv

    entries = identify("sea_spring", tmp_path)
    rows = list(csv.DictReader((REAL / "sea_spring" / "stiffness_results_reproduced.csv").open()))
    assert len(entries) == len(rows) == 27
    for row in rows:
        name = (f"spring{row['spring_id']}_{row['torque_amplitude_Nm']}Nm_"
                f"test{row['test_number']}")
        k = entries[name].models["linear"]["k_fs"].value
        assert k == pytest.approx(float(row["k_linregress_Nm_per_rad"]), rel=1e-6), name


def test_rvim_friction_identify_from_plateau_tables(tmp_path):
    """Screw-drive friction maps: the asymmetric model, README's per-direction numbers."""
    entries = identify("rvim_friction", tmp_path)
    drive1 = entries["drive1"].models["coulomb_viscous_asym"]
    assert drive1["F_vs_pos"].value == pytest.approx(2.554e-3, rel=0.05)
    assert drive1["F_vs_neg"].value == pytest.approx(3.230e-3, rel=0.05)
    assert entries["drive2"].selected.model == "coulomb_viscous_asym"
