"""Shared test setup: the Agg backend, paths to the bundled and shared data sets."""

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
SHARED = REPO.parent / "shared" / "datasets"


def real_dataset(name: str) -> Path:
    """A real data set: the bundled copy in datasets/real, else ../shared/datasets."""
    for root in (REAL, SHARED):
        if (root / name).is_dir():
            return root / name
    pytest.skip(f"data set {name} not found in {REAL} or {SHARED}")


@pytest.fixture
def rng():
    import numpy as np

    return np.random.default_rng(20261213)
