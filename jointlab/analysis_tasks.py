"""The project-independent analyses of ``jointlab run`` as worker tasks: the muscle analyses
(Chapters 2–3, keyed on the muscle file's bytes) and the bio-inspired ones (Chapters 3–5), each
timed as a stage of the run and, for the bio worker, followed by its chapter's report figures.

Light on purpose: importing this module (and running :func:`muscle_task`) imports numpy, scipy
and casadi but neither python-control, pandas nor pint, so that :mod:`jointlab.head_start` can
start the muscle analyses before the drive's modules are imported.

May import: :mod:`jointlab.cache`, :mod:`jointlab.stages`, :mod:`jointlab.workers`,
:mod:`jointlab.report_steps` (in the bio worker, for its figures), :mod:`design` (the muscle
and bio analyses), :mod:`sysid`.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from jointlab.workers import Task

if TYPE_CHECKING:  # the analyses are imported in the worker processes only
    from design.bio.analysis import BioAnalysis
    from design.muscle.analysis import MuscleAnalysis
    from design.muscle.config import MuscleConfig


#: the task (and step) name of the muscle analyses
MUSCLE = "muscle"


def stderr_progress(message: str) -> None:
    """A worker's progress line on stderr (the parent's ``Progress`` does not cross the fork)."""
    print(f"  {message}", file=sys.stderr, flush=True)


def muscle_task(config: MuscleConfig, key: bytes) -> MuscleAnalysis:
    """The muscle analyses (a MuscleAnalysis), content-keyed on the muscle file's bytes
    (:mod:`jointlab.cache`)."""
    from design.muscle.analysis import MuscleAnalysis, run_muscle_analyses
    from jointlab.cache import cached

    return cached("muscle", key, lambda: run_muscle_analyses(config, progress=stderr_progress),
                  MuscleAnalysis)


def bio_task() -> BioAnalysis:
    """The bio-inspired analyses (a BioAnalysis): they depend on the code only
    (:mod:`jointlab.cache`)."""
    from design.bio.analysis import BioAnalysis, run_bio_analyses
    from jointlab.cache import cached

    return cached("bio", b"", lambda: run_bio_analyses(progress=stderr_progress), BioAnalysis)


def timed_task(task: Callable[..., Any], args: tuple, part: str, t0: float):
    """``task(*args)`` timed as the run's step ``part`` (``t0``: the run's start,
    ``time.time()``): the analysis and its step times."""
    from jointlab.stages import StageClock

    clock = StageClock(t0, part)
    return clock(part, lambda: task(*args)), clock.times


def timed_muscle_task(config: MuscleConfig, key: bytes, t0: float) -> Task:
    """The muscle analyses of ``config`` (``key``: the muscle file's bytes, the cache's key) as
    the run's timed step (:func:`timed_task`; ``t0``: the run's start)."""
    return Task(MUSCLE, timed_task, (muscle_task, (config, key), MUSCLE, t0))


def drawing_ahead(task: Callable[..., Any], args: tuple, part: str, t0: float):
    """:func:`timed_task`, then ``part``'s report figures
    (:func:`jointlab.report_steps.draw_analysis_ahead`, step ``part_figures``): the worker that
    computed the analysis draws its chapter's figures while the others still run. Returns the
    analysis, the two steps' times and the DrawnFigures."""
    from jointlab import report_steps
    from jointlab.stages import StageClock

    analysis, times = timed_task(task, args, part, t0)
    clock = StageClock(t0, part)
    drawn = clock(f"{part}_figures", lambda: report_steps.draw_analysis_ahead(part, analysis))
    return analysis, times + clock.times, drawn
