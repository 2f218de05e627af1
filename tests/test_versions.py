"""Versions are gathered in one place (sysid/versions.py): provenance.json, the report
footer, design.json's check_inputs, the fleet key and the analysis cache all use it."""

from __future__ import annotations

import ast
import platform
from importlib.metadata import version

from conftest import REPO
from sysid.versions import NOT_INSTALLED, RUN_DISTRIBUTIONS, version_of, versions


def test_versions_are_the_installed_ones_in_order():
    v = versions()
    assert list(v) == ["python", *RUN_DISTRIBUTIONS]
    assert v["python"] == platform.python_version()
    assert v["numpy"] == version("numpy") and v["jointlab"] == version("jointlab")
    assert list(versions(("scipy",), python=False)) == ["scipy"]
    assert version_of("no-such-distribution-jointlab") == NOT_INSTALLED


def test_no_other_module_reads_distribution_versions():
    """importlib.metadata is imported by sysid/versions.py only (one implementation)."""
    users = []
    for pkg in ("sysid", "design", "reports", "jointlab"):
        for f in (REPO / pkg).rglob("*.py"):
            if f == REPO / "sysid" / "versions.py":
                continue
            for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
                names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                         [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
                if any(n.startswith("importlib.metadata") for n in names):
                    users.append(str(f.relative_to(REPO)))
    assert not users, users


def test_provenance_and_footer_use_it():
    from jointlab import pipeline
    from reports.sections.footer import renderer_versions

    assert pipeline.versions is versions
    assert renderer_versions() == [(d, version(d)) for d in ("jointlab", "matplotlib", "jinja2")]
