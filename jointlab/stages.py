"""Which stages of ``jointlab run`` the project's data supports (docs/stages.md).

The stages are identify, design, check, muscle and report. :func:`plan` decides from the
project file alone (the experiments it lists, the drive model, the ``[drive.params]`` and the
``[muscle]`` table) which of them run; a stage that cannot run is skipped with one line saying
why and what to add. ``jointlab run`` writes the plan as ``stages.json`` (the report's "Stages"
section) and removes the artifacts of skipped stages left by an earlier run, so that the report
never shows a stale design next to a new identification.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from jointlab.artifacts import write_json

StageName = Literal["identify", "design", "check", "muscle", "report"]
STAGES: tuple[StageName, ...] = ("identify", "design", "check", "muscle", "report")

#: experiment kinds whose fit yields the inertia of a rigid axis (idim: M; graybox: J_m, J_g, J_l)
INERTIA_KINDS = ("idim", "graybox")
#: ``[drive.params]`` keys that give a rigid axis its inertia
INERTIA_PARAMS = ("inertia", "J_m")

_WHAT = {"friction_steps": "friction", "gearbox_clamp": "gearbox stiffness",
         "stiffness": "spring stiffness", "elastomer": "elastomer coupling (ECM)",
         "graybox": "two-mass gray-box model", "idim": "rigid-axis inertia and friction (IDIM)"}


@dataclass(frozen=True)
class Stage:
    """One stage: whether it runs, and why (for a skipped stage: what to add)."""

    name: StageName
    run: bool
    reason: str

    def line(self) -> str:
        return f"{self.name} {'runs' if self.run else 'skipped'}: {self.reason}"

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "status": "run" if self.run else "skipped",
                "reason": self.reason}


@dataclass(frozen=True)
class StagePlan:
    """The five stages in order; ``design_kind`` is ``"cascade"`` (two- or three-mass drive),
    ``"rigid"`` (speed PI and position P of a rigid axis) or None (no design)."""

    stages: tuple[Stage, ...]
    design_kind: Literal["cascade", "rigid"] | None

    def __getitem__(self, name: str) -> Stage:
        for s in self.stages:
            if s.name == name:
                return s
        raise KeyError(name)

    def runs(self, name: str) -> bool:
        return self[name].run

    @property
    def skipped(self) -> tuple[Stage, ...]:
        return tuple(s for s in self.stages if not s.run)

    def to_dict(self) -> dict[str, Any]:
        return {"stages": [s.to_dict() for s in self.stages], "design_kind": self.design_kind,
                "skipped": [s.name for s in self.skipped]}


def _kinds(project) -> list[str]:
    return [e.kind for e in project.experiments.values()]


def _identified_text(kinds: list[str]) -> str:
    seen = list(dict.fromkeys(_WHAT.get(k, k) for k in kinds))
    return ", ".join(seen) if seen else "nothing"


def rigid_design_reason(project) -> str | None:
    """Why no rigid-axis loop can be designed for ``project`` (None: it can)."""
    kinds = _kinds(project)
    if any(k in INERTIA_KINDS for k in kinds) or any(
            p in project.drive.params for p in INERTIA_PARAMS):
        return None
    have = ("friction only" if kinds and set(kinds) == {"friction_steps"} else
            "spring stiffness only" if kinds and set(kinds) <= {"stiffness", "gearbox_clamp"}
            else f"{_identified_text(kinds)}" if kinds else "no experiments")
    return (f"a rigid drive with {have} (no inertia, so no speed or position loop can be "
            "designed); add an [experiments.<name>] with kind = \"idim\" (a logged motion), "
            "inertia = … in [drive.params] for the rigid loops, or [experiments.graybox] "
            "with model = \"two_mass\" for the cascade design")


def plan(project) -> StagePlan:
    """The stages ``jointlab run`` executes for ``project``, each with its reason."""
    kinds = _kinds(project)
    if kinds:
        ident = Stage("identify", True, f"{len(kinds)} experiment(s): {_identified_text(kinds)}")
    else:
        ident = Stage("identify", False, "the project lists no experiments; add an "
                      "[experiments.<name>] table with kind and file")
    design_kind: Literal["cascade", "rigid"] | None
    if project.drive.model == "rigid":
        why_not = rigid_design_reason(project)
        design_kind = None if why_not else "rigid"
        design = Stage("design", why_not is None, why_not or (
            "rigid axis: speed PI and position P from the identified inertia and friction"))
    else:
        design_kind = "cascade"
        missing = [] if "graybox" in kinds else ["inertias and viscous friction"]
        if not ({"elastomer", "stiffness", "gearbox_clamp"} & set(kinds)):
            missing.append("coupling stiffness")
        design = Stage("design", True, f"{project.drive.model} cascade (speed, torque, "
                       "position loops)" + (f"; the thesis catalogue values stand in for the "
                                            f"{' and '.join(missing)} that no experiment "
                                            "identifies" if missing else ""))
    if design.run:
        check = Stage("check", True, "the "
                      + ("firmware gains of the project" if any(
                          project.gains(loop) for loop in ("speed", "torque", "position"))
                         else "designed gains") + " against every spec")
    else:
        check = Stage("check", False, "nothing was designed, so there are no loops to check "
                      "(see design)")
    if project.muscle is not None:
        muscle = Stage("muscle", True, f"virtual muscles from {Path(project.muscle).name}")
    else:
        muscle = Stage("muscle", False, "the project has no [muscle] table; add [muscle] "
                       "file = \"muscle.toml\" for the virtual muscles and the bio-inspired "
                       "control")
    report = Stage("report", True, "report.html from the artifacts of the stages that ran")
    return StagePlan(stages=(ident, design, check, muscle, report), design_kind=design_kind)


def write(plan_: StagePlan, out: Path) -> Path:
    """``out/stages.json``. What skipped stages left from an earlier run is removed when the
    run's transaction commits (:data:`jointlab.transaction.RUN_ARTIFACTS`)."""
    return write_json(Path(out) / "stages.json", plan_.to_dict())
