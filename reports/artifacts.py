"""The report's boundary: each JSON artifact read ONCE into its typed object.

:data:`TYPES` names the type of each artifact the report draws; :func:`typed` turns the parsed
JSON of each into that object with the type's ``from_dict`` (a wrong kind, version or shape is a
clear :class:`sysid.errors.ArtifactError` naming the file and the fix), and passes through what
is already an object. The sections then draw from the objects. ``robust.json`` (the uncertainty
gate's extra output, not one of the four pipeline artifacts) is read the same way into its
:class:`design.drive.robust.artifact.RobustArtifact`.

May import: :mod:`sysid`, :mod:`design` (the artifact types). Never :mod:`jointlab`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from design.bio.artifact import MuscleArtifact
from design.drive.artifacts import ChecksArtifact, DesignArtifact
from design.drive.robust.artifact import RobustArtifact
from design.drive.tune_artifact import TuneArtifact
from design.firmware_c.artifact import ExportArtifact
from sysid.errors import ArtifactError, WorkbenchError
from sysid.identified import IdentifiedArtifact
from sysid.run_artifacts import ProvenanceArtifact, StagePlan

__all__ = ["ARTIFACTS", "TYPES", "typed"]

#: artifact name (the file is ``<name>.json``) -> its type
TYPES: dict[str, type] = {
    "provenance": ProvenanceArtifact,
    "identified": IdentifiedArtifact,
    "design": DesignArtifact,
    "checks": ChecksArtifact,
    "muscle": MuscleArtifact,
    "stages": StagePlan,
    "robust": RobustArtifact,
    "export": ExportArtifact,
    "tune": TuneArtifact,
}
ARTIFACTS: tuple[str, ...] = tuple(TYPES)


def typed(artifacts: Mapping[str, Any]) -> dict[str, Any]:
    """``{name: object}``: each parsed artifact read into its type (objects pass through)."""
    unknown = sorted(set(artifacts) - set(TYPES))
    if unknown:
        raise ValueError(f"unknown artifact names {unknown}; known: {', '.join(ARTIFACTS)}")
    out: dict[str, Any] = {}
    for name, value in artifacts.items():
        cls = TYPES[name]
        if value is None or isinstance(value, cls):  # dispatch: JSON or already the object
            out[name] = value
        else:
            try:
                out[name] = cls.from_dict(value)
            except WorkbenchError as exc:   # another kind or version, or a refused value
                why = str(exc)
                if "jointlab run" not in why and "jointlab wrote" not in why:  # say the fix once
                    why += "; regenerate it with jointlab run"
                raise ArtifactError(f"{name}.json cannot be read: {why}") from None
    return out
