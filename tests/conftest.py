"""Shared test setup: the Agg backend and the path to the bundled real data sets."""

from __future__ import annotations

import os
from pathlib import Path

# One BLAS thread, as the CLI uses (jointlab/cli.py): on 2 cores BLAS threads on small matrices
# only contend. Before numpy is imported; a setting from the environment wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
# the analysis cache (jointlab/cache.py) of a test session lives in its own temporary directory,
# never in the user's ~/.cache
if "JOINTLAB_CACHE_DIR" not in os.environ:
    import tempfile

    os.environ["JOINTLAB_CACHE_DIR"] = tempfile.mkdtemp(prefix="jointlab-test-cache-")

import matplotlib
import pytest

matplotlib.use("Agg")

REPO = Path(__file__).resolve().parents[1]
REAL = REPO / "datasets" / "real"


def real_dataset(name: str) -> Path:
    """A bundled real data set (datasets/real/<name>); missing is a packaging defect, not a skip."""
    path = REAL / name
    if not path.is_dir():
        pytest.fail(f"bundled data set {path} is missing; the repository ships it")
    return path


@pytest.fixture
def default_project_copy(tmp_path, monkeypatch) -> Path:
    """The bundled default project copied into ``tmp_path/thesis`` (its project.toml), with the
    working folder at ``tmp_path``: commands that read ``out/<name>/`` of the working folder by
    default (tune's identified.json) see no run the checkout happens to hold."""
    import shutil

    monkeypatch.chdir(tmp_path)
    folder = tmp_path / "thesis"
    shutil.copytree(REPO / "datasets" / "thesis_drive", folder)
    return folder / "project.toml"


@pytest.fixture
def rng():
    import numpy as np

    return np.random.default_rng(20261213)
