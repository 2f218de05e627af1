"""Which stages of ``jointlab run`` the project's data supports (docs/stages.md).

The stages are identify, design, check, muscle and report. :func:`plan` decides from the
project file alone (the experiments it lists, the drive model, the ``[drive.params]`` and the
``[muscle]`` table) which of them run; a stage that cannot run is skipped with one line saying
why and what to add. ``jointlab run`` writes the plan as ``stages.json`` (the report's "Stages"
section) and removes the artifacts of skipped stages left by an earlier run, so that the report
never shows a stale design next to a new identification.

The plan's types (:class:`sysid.run_artifacts.StagePlan`, ``Stage``) sit in :mod:`sysid` so that
the report reads stages.json back into them. May import: :mod:`jointlab.artifacts`,
:mod:`sysid`.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Literal, TypeVar

from jointlab.artifacts import write_json
from sysid.run_artifacts import Stage, StageName, StagePlan, StageTime

__all__ = ["STAGES", "Stage", "StagePlan", "StageClock", "StageTime", "plan", "rigid_design_reason",
           "timed", "write"]

T = TypeVar("T")

STAGES: tuple[StageName, ...] = ("identify", "design", "check", "muscle", "report")

#: experiment kinds whose fit yields the inertia of a rigid axis (idim: M; graybox: J_m, J_g, J_l)
INERTIA_KINDS = ("idim", "graybox")
#: ``[drive.params]`` keys that give a rigid axis its inertia
INERTIA_PARAMS = ("inertia", "J_m")

_WHAT = {"friction_steps": "friction", "gearbox_clamp": "gearbox stiffness",
         "stiffness": "spring stiffness", "elastomer": "elastomer coupling (ECM)",
         "graybox": "two-mass gray-box model", "idim": "rigid-axis inertia and friction (IDIM)",
         "frequency_response": "measured frequency response"}


def _stage(name: StageName, run: bool, reason: str) -> Stage:
    return Stage(name, "run" if run else "skipped", reason)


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
        ident = _stage("identify", True, f"{len(kinds)} experiment(s): {_identified_text(kinds)}")
    else:
        ident = _stage("identify", False, "the project lists no experiments; add an "
                      "[experiments.<name>] table with kind and file")
    design_kind: Literal["cascade", "rigid"] | None
    if project.drive.model == "rigid":
        why_not = rigid_design_reason(project)
        design_kind = None if why_not else "rigid"
        design = _stage("design", why_not is None, why_not or (
            "rigid axis: speed PI and position P from the identified inertia and friction"))
    else:
        design_kind = "cascade"
        missing = [] if "graybox" in kinds else ["inertias and viscous friction"]
        if not ({"elastomer", "stiffness", "gearbox_clamp"} & set(kinds)):
            missing.append("coupling stiffness")
        design = _stage("design", True, f"{project.drive.model} cascade (speed, torque, "
                       "position loops)" + (f"; the thesis catalogue values stand in for the "
                                            f"{' and '.join(missing)} that no experiment "
                                            "identifies" if missing else ""))
    if design.run:
        check = _stage("check", True, "the "
                      + ("firmware gains of the project" if any(
                          project.gains(loop) for loop in ("speed", "torque", "position"))
                         else "designed gains") + " against every spec")
    else:
        check = _stage("check", False, "nothing was designed, so there are no loops to check "
                      "(see design)")
    if project.muscle is not None:
        muscle = _stage("muscle", True, f"virtual muscles from {Path(project.muscle).name}")
    else:
        muscle = _stage("muscle", False, "the project has no [muscle] table; add [muscle] "
                       "file = \"muscle.toml\" for the virtual muscles and the bio-inspired "
                       "control")
    report = _stage("report", True, "report.html from the artifacts of the stages that ran")
    return StagePlan(stages=(ident, design, check, muscle, report), design_kind=design_kind)


def write(plan_: StagePlan, out: Path) -> Path:
    """``out/stages.json``. What skipped stages left from an earlier run is removed when the
    run's transaction commits (:data:`jointlab.transaction.RUN_ARTIFACTS`)."""
    return write_json(Path(out) / "stages.json", plan_.to_dict())


def _cpu() -> float:
    """CPU seconds of this process and of its children that have ended (the report's figure
    workers: :meth:`jointlab.workers.Workers.reap` ends the run's own workers before)."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


class StageClock:
    """Times the steps of one process of a run: wall seconds since ``t0`` (``time.time()`` at
    the run's start, the same origin in every process) and the CPU seconds of this process and
    of the children it reaped meanwhile."""

    def __init__(self, t0: float, process: str) -> None:
        self.t0, self.process = t0, process
        self.times: list[StageTime] = []

    def __call__(self, name: str, fn: Callable[[], T]) -> T:
        start, c0 = time.time(), _cpu()
        try:
            return fn()
        finally:
            self.times.append(StageTime(name=name, process=self.process,
                                        start_s=start - self.t0, end_s=time.time() - self.t0,
                                        cpu_s=_cpu() - c0))


def timed(plan_: StagePlan, times: list[StageTime]) -> StagePlan:
    """The plan with every step's time and the critical path: the main process's steps before
    the worker that finished last started, that worker's steps, and the main process's steps
    after it ended (what the run's wall time waited on)."""
    ordered = tuple(sorted(times, key=lambda t: (t.start_s, t.end_s)))
    workers = [t for t in ordered if t.process != "main"]
    if not workers:
        return dataclasses.replace(plan_, times=ordered,
                                   critical_path=tuple(t.name for t in ordered))
    last = max(workers, key=lambda t: t.end_s).process
    own = [t for t in workers if t.process == last]
    begin, end = min(t.start_s for t in own), max(t.end_s for t in own)
    path = ([t.name for t in ordered if t.process == "main" and t.start_s < begin]
            + [t.name for t in own]
            + [t.name for t in ordered if t.process == "main" and t.start_s >= end])
    return dataclasses.replace(plan_, times=ordered, critical_path=tuple(path))
