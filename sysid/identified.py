"""identified.json as one typed object: every experiment's fits, the selected model and why.

Holds :class:`Selection`, :class:`ExperimentResult` and :class:`IdentifiedArtifact` (the
artifact ``identified.json``, format version in :attr:`IdentifiedArtifact.VERSION`). It may
import :mod:`sysid.serial`, :mod:`sysid.results` and :mod:`sysid.errors` only; the stages and the
report read identified.json once through :meth:`IdentifiedArtifact.from_dict` and use the objects.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

from sysid.errors import ArtifactError
from sysid.results import FitResult
from sysid.serial import Artifact, Record, plain

__all__ = ["Selection", "ExperimentResult", "IdentifiedArtifact"]


@dataclass(frozen=True)
class Selection(Record):
    """Which of an experiment's fitted models the later stages use, and why.

    ``criterion``: the rule that chose it (``"bic"``, ``"project"`` when the project file forces
    the model, None when the experiment has one model)."""

    model: str
    reason: str
    criterion: str | None = None


_ENTRY_FIELDS = ("kind", "models", "selected", "plausible", "plausibility")


@dataclass(frozen=True)
class ExperimentResult(Record):
    """One experiment of identified.json: its fitted models and the selection.

    ``plausible``/``plausibility``: those of the selected fit (``jointlab check`` fails on an
    implausible selected fit). ``details``: what the experiment's kind adds (the friction
    plateaus, the elastomer's discrete check, validation runs, the gray-box start, ...), written
    beside the other keys of the entry.
    """

    kind: str
    models: dict[str, FitResult]
    selected: Selection
    plausible: bool = True
    plausibility: tuple[str, ...] = ()
    details: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.selected.model not in self.models:
            raise ArtifactError(f"experiment of kind {self.kind!r} selects model "
                                f"{self.selected.model!r}, which is not among its models "
                                f"({', '.join(self.models) or 'none'})")

    @property
    def selected_fit(self) -> FitResult:
        """The fit of the selected model."""
        return self.models[self.selected.model]

    def to_dict(self) -> dict[str, Any]:
        out = {k: v for k, v in super().to_dict().items() if k != "details"}
        out.update(plain(self.details))
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ExperimentResult:
        if not isinstance(data, Mapping):
            raise ArtifactError(f"an experiment entry must be an object, got "
                                f"{type(data).__name__}")
        body = {k: data[k] for k in _ENTRY_FIELDS if k in data}
        body["details"] = {k: v for k, v in data.items() if k not in _ENTRY_FIELDS}
        return super().from_dict(body)


@dataclass(frozen=True)
class IdentifiedArtifact(Artifact):
    """identified.json: the experiments of one project, by name, in the project's order."""

    ARTIFACT = "identified"
    VERSION = 1

    experiments: dict[str, ExperimentResult]

    def __getitem__(self, name: str) -> ExperimentResult:
        return self.experiments[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self.experiments)

    def items(self):
        return self.experiments.items()

    def of_kind(self, *kinds: str) -> dict[str, ExperimentResult]:
        """The experiments whose kind is one of ``kinds``, by name."""
        return {n: e for n, e in self.experiments.items() if e.kind in kinds}
