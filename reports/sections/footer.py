"""Reproducibility footer: versions, project file, command, dates."""

from __future__ import annotations

from reports.sections import fmt
from sysid.versions import REPORT_DISTRIBUTIONS, versions


def footer(artifacts: dict, *, command: str, rendered_at: str) -> dict:
    prov = artifacts.get("provenance") if isinstance(artifacts.get("provenance"), dict) else {}
    versions = prov.get("versions") if isinstance(prov.get("versions"), dict) else {}
    return {
        "versions": [(str(k), fmt(v)) for k, v in versions.items()],
        "renderer": renderer_versions(),
        "project": fmt(prov.get("project")) if prov else "—",
        "command": command,
        "run_date": fmt(prov.get("date")) if prov else "—",
        "rendered_at": rendered_at,
        "artifacts": [(name, "present" if artifacts.get(name) is not None else "absent")
                      for name in ("provenance", "identified", "design", "checks", "muscle")],
    }


def renderer_versions() -> list[tuple[str, str]]:
    return list(versions(REPORT_DISTRIBUTIONS, python=False).items())
