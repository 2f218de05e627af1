"""``jointlab run`` as a transaction over three worker processes (issue 12, issue 16).

1. Before anything is computed: every input file is a regular file within the size limits,
   ``--out`` can be written and overwrites no input, the muscle file parses
   (:func:`preflight`). The project file itself was validated when it was loaded.
2. The muscle analyses (Chapters 2–3) and the bio-inspired analyses (Chapters 3–5) do not
   depend on the drive's identification: they start at once, as two tasks, so that with the
   drive branch there are three tasks that balance on two cores. The muscle worker may be
   running already (:mod:`jointlab.head_start`: started by the command before the drive's
   modules were imported); it is adopted only when it computes what this project asks for.
3. Meanwhile every log is loaded and validated (no fit has run yet); only then does the drive
   branch (identify → design → check) start, with the logs handed over.
4. Each part of the report's figures is drawn as soon as its part of the artifacts exists:
   the drive's and the bio chapters' in their workers (:func:`drive_task`,
   :func:`jointlab.analysis_tasks.drawing_ahead`), the muscle chapter's by this process when
   the muscle worker is back; the report stage only assembles.
5. ``muscle.json`` and ``report.html`` are written when all three are back, into the
   transaction's temporary folder, which is then moved in place (:mod:`jointlab.transaction`).

Any error, SIGINT or SIGTERM on the way stops every worker (:mod:`jointlab.workers`) and removes
the temporary folder: ``--out`` is as it was before the run.

May import: :mod:`jointlab.pipeline` and everything below it, :mod:`jointlab.transaction`,
:mod:`jointlab.workers`, :mod:`jointlab.stages`, :mod:`jointlab.cache`, :mod:`design` (the
muscle and bio analyses), :mod:`sysid`; never :mod:`jointlab.cli`.
"""

from __future__ import annotations

import contextlib
import time
from pathlib import Path
from typing import TYPE_CHECKING

from jointlab.analysis_tasks import (  # noqa: F401 - re-exported: the tasks of this module
    MUSCLE,
    bio_task,
    drawing_ahead,
    muscle_task,
    stderr_progress,
    timed_muscle_task,
    timed_task,
)
from jointlab.head_start import HeadStart
from jointlab.project import Project
from jointlab.status import CheckStatus, Progress, quiet
from jointlab.transaction import RUN_ARTIFACTS, OutputTransaction
from jointlab.workers import Task, Workers
from sysid.errors import ProjectError
from sysid.files import SMALL_FILE_LIMIT, check_regular_file

if TYPE_CHECKING:  # the analyses are imported in the worker processes only
    from design.bio.analysis import BioAnalysis
    from design.bio.artifact import MuscleArtifact
    from design.muscle.analysis import MuscleAnalysis


#: the artifacts that ``identify`` replaces: its own and those computed from identified.json
DERIVED_FROM_IDENTIFY = tuple(a for a in RUN_ARTIFACTS if a != "muscle.json")


def run_inputs(project: Project) -> list[Path]:
    """Every file the project names (the project file, logs, validation logs, muscle file)."""
    paths = [project.path]
    for exp in project.experiments.values():
        paths += [*exp.files, *exp.validation]
    if project.muscle is not None:
        paths.append(project.muscle)
    return paths


def preflight(project: Project):
    """Check every input file of the project before a byte of work; returns the parsed muscle
    configuration (None without ``[muscle]``)."""
    preflight_logs_only(project)
    if project.muscle is None:
        return None
    from design.muscle.config import load_muscle_config

    check_regular_file(project.muscle, what="[muscle].file", limit=SMALL_FILE_LIMIT,
                       error=ProjectError)
    return load_muscle_config(project.muscle)


def preload(*, muscle: bool) -> None:
    """Import, once and before the workers fork, what the three tasks and the report use: each
    forked worker (and each report worker) inherits the modules instead of importing them again
    (≈ 3 s of CPU each for python-control, scipy.signal, casadi and matplotlib;
    docs/benchmarks.md)."""
    import design.drive.loops  # noqa: F401 - the drive branch's design and check
    import jointlab.design_steps  # noqa: F401
    import jointlab.identify_steps  # noqa: F401
    import jointlab.report_steps  # noqa: F401 - the report, after the workers
    if muscle:
        import design.bio.analysis  # noqa: F401
        import design.muscle.analysis  # noqa: F401


# --------------------------------------------------------------------------------------------
# the three tasks (module level: they run in forked processes)


def drive_task(project: Project, loaded: dict, out: Path, runs: dict[str, bool], final: Path,
               *, t0: float, draw_ahead: bool = False):
    """identify → design → check into ``out`` (the transaction's folder), each stage only when
    the project's data supports it (``runs``, from :func:`jointlab.stages.plan`); the
    CheckStatus, each stage's time (``t0``: the run's start, ``time.time()``) and, with
    ``draw_ahead``, the drive's report figures (:func:`jointlab.report_steps.draw_ahead`: drawn
    here while the muscle analyses still run, they leave the report's critical path), else
    None. design.json and checks.json name the identified.json by its place in ``final``
    (``--out``), where it is once the run commits."""
    from jointlab.stages import StageClock

    clock = StageClock(t0, "drive")
    status = _drive_stages(project, loaded, out, runs, final, clock)
    drawn = None
    if draw_ahead:
        from jointlab import report_steps

        drawn = clock("report_figures", lambda: report_steps.draw_ahead(out))
    return status, clock.times, drawn


def _drive_stages(project, loaded, out, runs, final, clock) -> CheckStatus:
    """The drive branch's stages of :func:`drive_task`, timed on ``clock``."""
    from jointlab import pipeline

    named = final / "identified.json"
    if runs["identify"]:
        clock("identify", lambda: pipeline.identify(project, out=out, loaded=loaded,
                                                    progress=stderr_progress))
    if runs["design"]:
        clock("design", lambda: pipeline.design(project, out=out, progress=stderr_progress,
                                                named=named))
    if not runs["check"]:
        skipped = ", ".join(name for name, on in runs.items() if not on)
        return CheckStatus(True, f"no specs checked (skipped: {skipped}; see "
                                 "stages.json and the report's Stages section)")
    from jointlab.robust_steps import project_options

    ident = out / "identified.json"
    # [design.robust]: the check gates on the identification's uncertainty (robust.json)
    robust = project_options(project) if ident.is_file() else None
    status = clock("check", lambda: pipeline.check(
        project, identified=ident if ident.is_file() else None, json_path=out / "checks.json",
        junit=out / "checks.xml", design=out / "design.json", progress=stderr_progress,
        named=named, robust=robust))
    return status


def merge_muscle(muscle: MuscleAnalysis, bio: BioAnalysis) -> MuscleArtifact:
    """muscle.json: the muscle analyses and the bio-inspired ones side by side (its
    ``to_dict()`` is what ``write_json`` writes)."""
    from design.bio.artifact import MuscleArtifact

    return MuscleArtifact(muscle=muscle, bio=bio)


def muscle_tasks(config, key: bytes, *, t0: float | None = None) -> list[Task]:
    """The muscle and bio tasks; ``key`` (the muscle file's bytes, parsed into ``config``) keys
    the cache. With ``t0`` (the run's start), each is timed as a step of the run and the bio
    worker also draws its chapter's figures (:func:`jointlab.analysis_tasks.drawing_ahead`);
    the muscle chapter's are drawn by the main process (:func:`run`), so that the muscle worker
    can start before the report's modules are imported (:mod:`jointlab.head_start`)."""
    if t0 is None:
        return [Task(MUSCLE, muscle_task, (config, key)), Task("bio", bio_task)]
    return [timed_muscle_task(config, key, t0),
            Task("bio", drawing_ahead, (bio_task, (), "bio", t0))]


# --------------------------------------------------------------------------------------------


def run(project: Project, *, out: Path, progress: Progress = quiet,
        started: float | None = None, head: HeadStart | None = None) -> CheckStatus:
    """The whole pipeline as one transaction; returns the CheckStatus (report written even
    when a check fails). ``started`` (``time.time()`` when the command started): the times
    count from then, and the imports and the project's loading before this call are the step
    ``startup`` (its CPU: this process's until now). ``head``: the command's workers, with the
    muscle worker perhaps already running (:mod:`jointlab.head_start`; adopted only when it
    computes what this project asks for); the caller's ``with`` stops them."""
    from jointlab import pipeline, report_steps, stages
    from jointlab.artifacts import write_json

    t0, now, c_run = time.perf_counter(), time.time(), time.process_time()
    t_run = now if started is None else min(started, now)
    clock = stages.StageClock(t_run, "main")
    if started is not None:
        clock.times.append(stages.StageTime(name="startup", process="main", start_s=0.0,
                                            end_s=now - t_run, cpu_s=c_run))
    plan = stages.plan(project)  # what the project's data supports (docs/stages.md)
    for stage in plan.skipped:
        progress(stage.line())
    config = preflight(project) if plan.runs("muscle") else None
    runs = {s.name: plan.runs(s.name) for s in plan.stages}
    preload(muscle=config is not None)
    key = project.muscle.read_bytes() if config is not None else None  # read once: one key
    tasks = muscle_tasks(config, key, t0=t_run) if config is not None else []
    own = head is None
    head = HeadStart(Workers([])) if own else head
    adopted = head.adopt(config, project.muscle, key)
    with OutputTransaction(out, inputs=run_inputs(project)) as tx, \
            (head.workers if own else contextlib.nullcontext(head.workers)) as workers:
        for task in tasks:  # forked now: they inherit what preload imported
            if not (adopted and task.name == MUSCLE):
                workers.start(task)
        clock.times.append(stages.StageTime(name="prepare", process="main",
                                            start_s=now - t_run, end_s=time.time() - t_run,
                                            cpu_s=time.process_time() - c_run))  # + preload
        progress(f"run: {project.name} into {out} (staged in {tx.path.name})")
        stages.write(plan, tx.path)
        loaded = clock("load_logs", lambda: pipeline.load_logs(project))
        # with the muscle analyses beside it, the drive branch ends first: it draws its figures
        workers.start(Task("drive", drive_task, (project, loaded, tx.path, runs, Path(out)),
                           {"t0": t_run, "draw_ahead": config is not None}))
        del loaded
        drawn, muscle_ = [], None
        while not all(workers.done(n) for n in ["drive"] + [t.name for t in tasks]):
            workers.poll()
            if config is not None and muscle_ is None and workers.done(MUSCLE):
                # the muscle chapter's figures, drawn here while the other workers still run
                muscle_, muscle_times = workers.result(MUSCLE)
                drawn.append(clock("muscle_figures", lambda m=muscle_: (
                    report_steps.draw_analysis_ahead(MUSCLE, m))))
        status, drive_times, drive_drawn = workers.result("drive")
        clock.times += drive_times
        drawn += [drive_drawn] if drive_drawn is not None else []
        if config is not None:
            bio, bio_times, bio_drawn = workers.result("bio")
            write_json(tx.path / "muscle.json", merge_muscle(muscle_, bio))
            clock.times += muscle_times + bio_times
            drawn.append(bio_drawn)
        workers.reap()
        # every part's figures were drawn ahead: the report only assembles the page
        clock("report", lambda: pipeline.report(project, out=tx.path, progress=progress,
                                                drawn=drawn))
        timed = stages.timed(plan, clock.times)
        stages.write(timed, tx.path)
        tx.commit()
    for step in timed.times:
        progress(step.line())
    progress(f"critical path: {' -> '.join(timed.critical_path)}")
    # from the command's start, like the stage times above (startup included)
    done = (time.perf_counter() - t0) + (now - t_run)
    progress(f"done in {done:.1f} s: {out / 'report.html'}")
    return status


# --------------------------------------------------------------------------------------------
# the single-stage verbs: the same output checks, before the work


def identify(project: Project, *, out: Path, progress: Progress) -> Path:
    """``jointlab identify``: provenance.json and identified.json, moved in together."""
    from jointlab import pipeline

    preflight_logs_only(project)
    # what was derived from the identification it replaces goes with it (one run per --out)
    with OutputTransaction(out, inputs=run_inputs(project),
                           artifacts=("provenance.json", "identified.json"),
                           stale=DERIVED_FROM_IDENTIFY) as tx:
        pipeline.identify(project, out=tx.path, progress=progress)
        tx.commit()
    return out / "identified.json"


def muscle(muscle_file: str | Path | None, *, out: Path, progress: Progress = quiet) -> Path:
    """``jointlab muscle``: virtual muscles (Chapters 2–3) and bio-inspired control (Chapters
    3–5) into muscle.json; the two run as separate worker processes."""
    from design.muscle.config import default_muscle_config_path, load_muscle_config
    from jointlab.artifacts import write_json
    from jointlab.paths import check_output_dir

    path = Path(muscle_file or default_muscle_config_path())
    config = load_muscle_config(path)  # validated even when the result is cached
    check_output_dir(out, inputs=[Path(muscle_file)] if muscle_file else [],
                     artifacts=("muscle.json",))
    with Workers(muscle_tasks(config, path.read_bytes())) as workers:
        result = merge_muscle(workers.result("muscle"), workers.result("bio"))
    return write_json(out / "muscle.json", result)


def identified_for(project: Project, out, *, progress: Progress) -> str:
    """The identified.json the robust gate uses when none is given: ``OUT/identified.json`` of
    an earlier ``jointlab identify``/``run``, else the project's logs are identified now into
    a temporary folder (the uncertainty of the gate is that of the identification)."""
    import atexit
    import shutil
    import tempfile

    from jointlab import pipeline

    path = Path(out) / "identified.json"
    if path.is_file():
        progress(f"robust: using {path}")
        return str(path)
    progress("robust: no identified.json given; identifying from the project's logs")
    tmp = Path(tempfile.mkdtemp(prefix="jointlab-robust-"))
    atexit.register(shutil.rmtree, tmp, ignore_errors=True)   # nothing left behind
    return str(pipeline.identify(project, out=tmp, progress=progress))


def preflight_logs_only(project: Project) -> None:
    for exp in project.experiments.values():
        for path in (*exp.files, *exp.validation):
            check_regular_file(path, what=f"[experiments.{exp.name}] log file")


def design(project: Project, *, out: Path, identified: str | None, progress: Progress) -> Path:
    from jointlab import pipeline
    from jointlab.paths import check_output_dir

    inputs = run_inputs(project) + ([Path(identified)] if identified else [])
    check_output_dir(out, inputs=inputs, artifacts=("design.json",))
    return pipeline.design(project, out=out, identified=identified, progress=progress)


def check(project: Project, *, identified: str | None, json_path: str | None,
          junit: str | None, progress: Progress, robust=None):
    from jointlab import pipeline
    from jointlab.paths import check_output_file, same_file
    from sysid.errors import ArtifactError

    inputs = run_inputs(project) + ([Path(identified)] if identified else [])
    if json_path and junit and same_file(Path(json_path), Path(junit)):
        raise ArtifactError(f"--json {json_path} and --junit {junit} are the same file; give "
                            "two paths")
    for path, what in ((json_path, "--json file"), (junit, "--junit file")):
        if path:
            check_output_file(Path(path), what=what, inputs=inputs)
    return pipeline.check(project, identified=identified, json_path=json_path, junit=junit,
                          progress=progress, robust=robust)


def export(project: Project, *, out: Path, numeric: str, identified: str | None,
           progress: Progress):
    """``jointlab export``: jointlab_ctrl.h, jointlab_ctrl.c and export.json, moved in together
    (docs/firmware.md)."""
    from jointlab import export_steps
    from jointlab.pipeline import numerical_failures

    inputs = run_inputs(project) + ([Path(identified)] if identified else [])
    with OutputTransaction(out, inputs=inputs, artifacts=export_steps.ARTIFACTS) as tx:
        with numerical_failures("the export of the loops"):
            art = export_steps.export(project, identified_path=identified, out=tx.path,
                                      numeric=numeric, progress=progress)
        tx.commit()
    return art


def tune(project: Project, *, out: Path, loop: str, identified: str | None, robust: bool,
         filters: bool, progress: Progress):
    """``jointlab tune``: tuned.toml and tune.json, moved in together (docs/tuning.md)."""
    from jointlab import tune_steps
    from jointlab.pipeline import _read_identified, numerical_failures

    tune_steps.check_options(loop, robust=robust)
    inputs = run_inputs(project) + ([Path(identified)] if identified else [])
    ident = _read_identified(identified, project)
    with OutputTransaction(out, inputs=inputs, artifacts=tune_steps.ARTIFACTS) as tx:
        with numerical_failures("the tuning of the loop"):
            draws = tune_steps.robust_draws(project, ident, progress=progress) if robust \
                else None
            outcome = tune_steps.tune(project, loop=loop, identified=ident, filters=filters,
                                      robust=draws, progress=progress)
        tune_steps.write(outcome, tx.path)
        tx.commit()
    return outcome


def report(project: Project, *, out: Path, progress: Progress) -> Path:
    """``jointlab report``: the artifacts in ``out`` are the user's input here (they may have
    been edited or come from another version), so a structure the renderer cannot read is a
    bad-input error, not a crash."""
    from jointlab import pipeline
    from jointlab.artifacts import check_one_run
    from jointlab.paths import check_output_dir
    from sysid.errors import ArtifactError, WorkbenchError

    check_output_dir(out, artifacts=("report.html",))
    check_one_run(Path(out), RUN_ARTIFACTS)  # one run's artifacts, not two mixed
    try:
        return pipeline.report(project, out=out, progress=progress)
    except WorkbenchError:  # already says what is wrong (some are ValueErrors too)
        raise
    except (TypeError, KeyError, ValueError, AttributeError, IndexError) as exc:
        raise ArtifactError(f"an artifact in {out} does not have the structure jointlab writes "
                            f"({type(exc).__name__} while rendering); regenerate them with "
                            f"jointlab run PROJECT --out {out}") from None
