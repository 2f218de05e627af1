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


def tune_cli(project: Path, loop: str, out: Path, capsys) -> tuple[str, dict]:
    """``jointlab tune PROJECT --loop LOOP --out OUT``, which must exit 0: its stdout and the
    tune.json it wrote."""
    import json

    from jointlab.cli import main

    assert main(["tune", str(project), "--loop", loop, "--out", str(out)]) == 0
    return capsys.readouterr().out, json.loads((out / "tune.json").read_text())


def tuned_gains_line(out: Path) -> str:
    """The ``gains = {...}`` line of OUT/tuned.toml: what the user pastes into the project."""
    tuned = (out / "tuned.toml").read_text()
    return next(x for x in tuned.splitlines() if x.startswith("gains ="))


def loop_check_rows(project: Path, loop: str, path: Path) -> list[dict]:
    """``jointlab check PROJECT --json PATH``'s rows of ``loop`` (its exit status is left to
    the caller: a row of another loop may fail)."""
    import json

    from jointlab.cli import main

    main(["check", str(project), "--json", str(path)])
    return [r for r in json.loads(path.read_text())["checks"] if r["loop"] == loop]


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
