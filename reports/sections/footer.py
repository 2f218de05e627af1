"""Reproducibility footer: versions, project file, command, dates.

Draws a :class:`sysid.run_artifacts.ProvenanceArtifact` (or None). May import:
:mod:`reports.sections`, :mod:`sysid` (run artifacts, versions).
"""

from __future__ import annotations

from collections.abc import Mapping

from reports.sections import fmt
from sysid.run_artifacts import ProvenanceArtifact
from sysid.versions import REPORT_DISTRIBUTIONS, versions

#: the artifacts the footer lists as present or absent
LISTED = ("provenance", "identified", "design", "checks", "muscle")


def footer(prov: ProvenanceArtifact | None, *, present: Mapping[str, object], command: str,
           rendered_at: str) -> dict:
    """The footer's fields; ``present`` maps artifact names to what was read (None: absent)."""
    return {
        "versions": [(k, fmt(v)) for k, v in prov.versions.items()] if prov else [],
        "renderer": renderer_versions(),
        "project": fmt(prov.project) if prov else "—",
        "command": command,
        "run_date": fmt(prov.date) if prov else "—",
        "rendered_at": rendered_at,
        "artifacts": [(name, "present" if present.get(name) is not None else "absent")
                      for name in LISTED],
    }


def renderer_versions() -> list[tuple[str, str]]:
    return list(versions(REPORT_DISTRIBUTIONS, python=False).items())
