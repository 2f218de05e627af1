"""``muscle.json``'s type: :class:`MuscleArtifact`, the virtual-muscle analyses
(:class:`design.muscle.analysis.MuscleAnalysis`) and the bio-inspired ones
(:class:`design.bio.analysis.BioAnalysis`) side by side.

It lives in :mod:`design.bio` because the bio-inspired studies already build on
:mod:`design.muscle` (never the other way round). ``jointlab`` writes ``to_dict()``; the report
reads ``MuscleArtifact.from_dict(json)`` once and draws from the objects. The top-level keys
``table_4_1`` and ``fig_4_9`` are derived, read-only acceptance numbers (ignored on reading).

May import: :mod:`design.muscle.analysis`, :mod:`design.bio.analysis`, :mod:`sysid.serial`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from design.bio.analysis import BioAnalysis
from design.muscle.analysis import MuscleAnalysis
from sysid.serial import Artifact, plain


@dataclass(frozen=True)
class MuscleArtifact(Artifact):
    """``muscle.json``: the muscle analyses and the bio-inspired analyses."""

    ARTIFACT = "muscle"
    VERSION = 1

    muscle: MuscleAnalysis
    bio: BioAnalysis

    _derived_keys = frozenset({"table_4_1", "fig_4_9"})

    def to_dict(self) -> dict[str, Any]:
        return {**super().to_dict(), "table_4_1": plain(self.bio.stability.table_4_1()),
                "fig_4_9": plain(self.bio.fig_4_9.fig_4_9())}


__all__ = ["MuscleArtifact"]
