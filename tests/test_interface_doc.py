"""docs/interface.md is the one copy of the contract and matches the code; the repository refers
to nothing outside itself (issue 10, "Self-contained")."""

from __future__ import annotations

import re
from pathlib import Path

import click
import pytest

from jointlab import project as project_mod
from jointlab.cli import cli
from sysid.data import KINDS, SIGNALS

REPO = Path(__file__).resolve().parents[1]
DOC = (REPO / "docs" / "interface.md").read_text(encoding="utf-8")
# built from parts so that this file does not match itself
OUTSIDE = ("../" + "shared", "/work" + "/")
TEXT_SUFFIXES = {".py", ".md", ".toml", ".txt", ".cfg", ".yml", ".yaml", ".json", ".html", ""}


def _commands(group: click.Group, prefix: str = ""):
    for name, cmd in group.commands.items():
        if isinstance(cmd, click.Group):
            yield from _commands(cmd, f"{prefix}{name} ")
        else:
            yield f"{prefix}{name}", cmd


@pytest.mark.parametrize("name,cmd", list(_commands(cli)), ids=lambda v: str(v)[:30])
def test_every_subcommand_and_flag_is_documented(name, cmd):
    line = next((ln for ln in DOC.splitlines() if ln.startswith(f"jointlab {name} ")), None)
    assert line is not None, f"jointlab {name} missing from docs/interface.md"
    for param in cmd.params:
        if isinstance(param, click.Option):
            assert any(opt in line for opt in param.opts), (name, param.opts)
        else:
            # PROJECT, [MUSCLE.toml]: the argument's name, as the usage line writes it
            assert param.name.split("_")[0].upper() in line, (name, param.name)


def test_exit_codes_and_every_signal_are_documented():
    for text in ("0 all good", "1 a spec check failed", "2 bad input", "error:"):
        assert text in DOC
    for name in SIGNALS:
        assert f"| `{name}` |" in DOC, name
    for kind in KINDS:
        assert f"| `{kind}` |" in DOC, kind


def test_every_project_key_is_documented():
    keys = set(project_mod.TOP_KEYS) | set(project_mod.DRIVE_KEYS) | set(project_mod.MOTOR_KEYS)
    keys |= set(project_mod.COMMON_EXPERIMENT_KEYS)
    keys |= {k for ks in project_mod.KIND_KEYS.values() for k in ks}
    keys |= {k for ks in project_mod.DESIGN_KEYS.values() for k in ks}
    missing = sorted(k for k in keys if not re.search(rf"(^|[^\w]){re.escape(k)}([^\w]|$)", DOC))
    assert not missing, missing


def test_readme_and_docs_link_to_the_contract():
    assert "docs/interface.md" in (REPO / "README.md").read_text(encoding="utf-8")
    assert "interface.md" in (REPO / "docs" / "architecture.md").read_text(encoding="utf-8")


def test_the_repository_refers_to_nothing_outside_itself():
    hits = []
    for folder in ("README.md", "docs", "tests", "sysid", "design", "reports", "jointlab",
                   "datasets", "bench", ".ci", "pyproject.toml"):
        root = REPO / folder
        files = [root] if root.is_file() else sorted(p for p in root.rglob("*") if p.is_file())
        for path in files:
            if path.suffix not in TEXT_SUFFIXES or path.stat().st_size > 2_000_000 \
                    or "__pycache__" in path.parts:
                continue
            text = path.read_text(encoding="utf-8", errors="replace")
            hits += [f"{path.relative_to(REPO)}: {s}" for s in OUTSIDE if s in text]
    assert not hits, hits
