"""Fresh-machine proof: a clone of this checkout's HEAD, a new venv, the README's install and
first command (`jointlab run` on the default project), and the wheel's package data.

A file that is not committed, a dependency missing from pyproject.toml or a data file that is
not package data shows up here and nowhere else (the development venv has them all). Slow: it
installs the dependencies into a new venv (from pip's cache when it is warm) and runs the whole
default project (docs/ci.md, "Fresh-machine proof").
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from conftest import REPO

pytestmark = pytest.mark.slow

PACKAGES = ("sysid", "design", "reports", "jointlab")


def _git(*args: str, cwd: Path) -> str:
    return subprocess.run(["git", *args], cwd=cwd, check=True, capture_output=True,
                          text=True).stdout


@pytest.fixture(scope="module")
def clone(tmp_path_factory) -> Path:
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("not a git checkout")
    dest = tmp_path_factory.mktemp("fresh") / "jointlab"
    head = _git("rev-parse", "HEAD", cwd=REPO).strip()
    subprocess.run(["git", "clone", "--quiet", "--no-hardlinks", str(REPO), str(dest)],
                   check=True, capture_output=True)
    _git("checkout", "--quiet", head, cwd=dest)
    return dest


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("VIRTUAL_ENV", "PYTHONPATH",
                                                             "PYTHONHOME")}
    env.update(OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", PIP_DISABLE_PIP_VERSION_CHECK="1")
    return env


def test_readme_first_command_on_a_fresh_clone(clone):
    """README "Quick start": `python3 -m venv .venv && . .venv/bin/activate &&
    pip install -e '.[dev]' && jointlab run`, in the clone, then the report is there."""
    readme = (clone / "README.md").read_text(encoding="utf-8")
    command = ("python3 -m venv .venv && . .venv/bin/activate && pip install -e '.[dev]' && "
               "jointlab run")
    assert command in readme, "the README's first command changed: update this test"
    shell = command.replace("pip install", "pip install --quiet")
    res = subprocess.run(["bash", "-c", shell], cwd=clone, env=_env(), capture_output=True,
                         text=True, timeout=900)
    assert res.returncode == 0, res.stderr[-3000:]
    out = clone / "out" / "thesis-drive"
    for name in ("identified.json", "design.json", "checks.json", "muscle.json", "stages.json",
                 "report.html"):
        assert (out / name).is_file(), name
    assert not [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]


def test_wheel_holds_every_packaged_data_file(clone, tmp_path):
    """Every committed non-Python file inside a package folder is in the wheel (package data),
    so a non-editable install finds its templates and defaults too."""
    # with build isolation: the build backend pyproject.toml names, as a fresh machine gets it
    res = subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps",
                          "-w", str(tmp_path), str(clone)],
                         env=_env(), capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    wheel = next(tmp_path.glob("jointlab-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    tracked = _git("ls-files", *PACKAGES, cwd=clone).split()
    data = [f for f in tracked if not f.endswith(".py")]
    assert data, "no package data found: the test looks in the wrong place"
    missing = [f for f in data if f not in names]
    assert not missing, f"not in the wheel (add to [tool.setuptools.package-data]): {missing}"
