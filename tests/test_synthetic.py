"""`jointlab datasets generate` reproduces the bundled synthetic logs exactly."""

from __future__ import annotations

import hashlib
import json

import pytest

from conftest import REPO
from jointlab.cli import main
from jointlab.project import load_project
from jointlab.synthetic import RECORDS

BUNDLED = REPO / "datasets" / "thesis_drive"


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory):
    out = tmp_path_factory.mktemp("datasets")
    assert main(["datasets", "generate", "--out", str(out)]) == 0
    return out


@pytest.mark.parametrize("record", [r.name for r in RECORDS])
def test_regenerated_log_is_byte_identical(regenerated, record):
    assert (regenerated / record).read_bytes() == (BUNDLED / record).read_bytes()


def test_sidecars_hold_truth_and_hash():
    for record in RECORDS:
        side = json.loads((BUNDLED / (record.name.split(".csv")[0] + ".json")).read_text())
        data = (BUNDLED / record.name).read_bytes()
        assert side["sha256"] == hashlib.sha256(data).hexdigest()
        assert side["truth"]["ecm"]["k1"] == pytest.approx(217.89)  # Table 5.2
        assert side["truth"]["J_m"] == pytest.approx(18.64e-6)  # Table 5.7


def test_default_project_logs_load():
    proj = load_project(BUNDLED / "project.toml")
    for exp in proj.experiments.values():
        for path in exp.files + exp.validation:
            log = proj.load(exp, path)
            assert log.n_samples >= 5000
            assert log.sample_time == pytest.approx(1e-3)
            assert not log.warnings
