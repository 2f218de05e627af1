"""`jointlab datasets generate` reproduces the bundled synthetic logs exactly."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pandas as pd
import pytest

from conftest import REPO
from jointlab.cli import main
from jointlab.project import load_project
from jointlab.synthetic import FLOAT_FORMAT, RECORDS

BUNDLED = REPO / "datasets" / "thesis_drive"


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory):
    out = tmp_path_factory.mktemp("datasets")
    assert main(["datasets", "generate", "--out", str(out)]) == 0
    return out


#: one unit in the 8th significant digit of FLOAT_FORMAT = "%.8g" (jointlab/synthetic.py)
WRITTEN_RELATIVE_STEP = 1e-7


@pytest.mark.slow  # regenerates a bundled data set, up to ~7 s CPU (issue 23)
@pytest.mark.parametrize("record", [r.name for r in RECORDS])
def test_regenerated_log_equals_bundled_to_the_written_precision(regenerated, record):
    """The bundled data is what the generator writes today. Values are compared to what is
    determined on any machine: the round-off of the simulation (~1e-15 relative, BLAS/CPU
    dependent) can move a value across a rounding boundary of the 8-digit format, by one unit
    in its 8th digit, i.e. |Δ| <= 1e-7 |x| <= 1e-7 max|column|. Anything larger is a change."""
    assert FLOAT_FORMAT == "%.8g"
    new, old = pd.read_csv(regenerated / record), pd.read_csv(BUNDLED / record)
    assert list(new.columns) == list(old.columns) and new.shape == old.shape
    for col in old.columns:
        a, b = new[col].to_numpy(float), old[col].to_numpy(float)
        scale = float(np.max(np.abs(b))) or 1.0
        np.testing.assert_allclose(a, b, rtol=0, atol=1.01 * WRITTEN_RELATIVE_STEP * scale,
                                   err_msg=f"{record}: column {col}")


@pytest.mark.slow  # regenerates a bundled data set, up to ~7 s CPU (issue 23)
@pytest.mark.parametrize("record", [r.name for r in RECORDS])
def test_regenerated_sidecar_equals_bundled(regenerated, record):
    """Sidecars exactly (truth, settings, seed, format), except the hash of the bytes, which
    follows the last digits; the bundled hash is checked against the bundled file below."""
    side = record.split(".csv")[0] + ".json"
    new, old = (json.loads((d / side).read_text()) for d in (regenerated, BUNDLED))
    new.pop("sha256")
    old.pop("sha256")
    assert new == old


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
            # the sweep holds 6 periods of 0.5 s (frequency_response); every other log >= 5 s
            assert log.n_samples >= (3000 if exp.kind == "frequency_response" else 5000)
            assert log.sample_time == pytest.approx(1e-3)
            assert not log.warnings
