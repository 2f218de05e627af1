"""The stage times and the critical path of ``jointlab run`` (issue 23): ``stages.json``'s
``times`` and ``critical_path`` (:func:`jointlab.stages.timed`, :class:`StageClock`)."""

from __future__ import annotations

import time

import pytest

from jointlab import pipeline
from jointlab.stages import StageClock, plan, timed
from sysid.run_artifacts import StagePlan, StageTime


def _plan():
    return plan(pipeline.load(None))


def _times(drive_end: float) -> list[StageTime]:
    return [StageTime("prepare", "main", 0.0, 3.0, 3.0),
            StageTime("muscle", "muscle", 2.9, 12.0, 9.0),
            StageTime("bio", "bio", 2.95, 11.0, 8.0),
            StageTime("load_logs", "main", 3.0, 3.2, 0.2),
            StageTime("identify", "drive", 3.3, 5.0, 1.7),
            StageTime("design", "drive", 5.0, drive_end - 0.2, 2.0),
            StageTime("check", "drive", drive_end - 0.2, drive_end, 0.2),
            StageTime("report", "main", 13.0, 18.0, 8.0)]


def test_critical_path_follows_the_worker_that_ends_last():
    """The main process's steps before the last worker started, its steps, the steps after."""
    assert timed(_plan(), _times(drive_end=6.0)).critical_path == ("prepare", "muscle", "report")
    slow_drive = timed(_plan(), _times(drive_end=12.5))
    assert slow_drive.critical_path == ("prepare", "load_logs", "identify", "design", "check",
                                        "report")
    # every step is listed once, in the order it started
    assert [t.name for t in slow_drive.times] == ["prepare", "muscle", "bio", "load_logs",
                                                  "identify", "design", "check", "report"]


def test_times_round_trip_and_an_untimed_plan_still_reads():
    p = timed(_plan(), _times(drive_end=6.0))
    assert StagePlan.from_dict(p.to_dict()) == p
    d = _plan().to_dict()
    assert d["times"] == [] and d["critical_path"] == []
    old = {k: v for k, v in d.items() if k not in ("times", "critical_path")}
    assert StagePlan.from_dict(old) == _plan()  # a stages.json written before issue 23


def test_stage_clock_measures_wall_and_cpu():
    clock = StageClock(time.time(), "main")
    assert clock("busy", lambda: sum(i * i for i in range(200_000))) > 0
    (t,) = clock.times
    assert t.name == "busy" and t.process == "main"
    assert 0.0 <= t.start_s <= t.end_s and t.cpu_s > 0.0
    assert t.line().startswith("stage busy: ")


@pytest.mark.slow  # a worker draws a chapter's figures: ~5 s CPU
def test_a_worker_draws_its_chapters_figures_as_a_step_of_its_own():
    """runner.drawing_ahead: the bio worker's analysis, then its chapter's report figures (the
    bio half of a real muscle.json), each a step of the ``bio`` process in order."""
    import json
    from pathlib import Path

    from design.bio.artifact import MuscleArtifact
    from jointlab.runner import drawing_ahead

    data = Path(__file__).with_name("data") / "report_artifacts.json"
    bio = MuscleArtifact.from_dict(json.loads(data.read_text(encoding="utf-8"))["muscle"]).bio
    t0 = time.time()
    value, times, drawn = drawing_ahead(lambda: bio, (), "bio", t0)
    assert value is bio
    assert [(t.name, t.process) for t in times] == [("bio", "bio"), ("bio_figures", "bio")]
    assert 0.0 <= times[0].end_s <= times[1].start_s <= times[1].end_s <= time.time() - t0
    assert drawn.part == "bio" and drawn.figures
    assert all(key.startswith("bio.") for key in drawn.figures)


@pytest.mark.slow
def test_run_times_its_startup_from_the_command_start(tmp_path):
    """The imports and the project's loading before the run are the step ``startup`` of the
    main process, from the command's start (its CPU: the process's until the run began); the
    other steps follow it."""
    import json

    from conftest import REAL
    from jointlab.cli import main

    out = tmp_path / "sea"
    assert main(["run", str(REAL / "sea_spring" / "project.toml"), "--out", str(out)]) == 0
    times = [StageTime.from_dict(t) for t in json.loads((out / "stages.json").read_text())["times"]]
    first, prepare = times[0], next(t for t in times if t.name == "prepare")
    assert (first.name, first.process, first.start_s) == ("startup", "main", 0.0)
    assert 0.0 < first.end_s <= prepare.start_s and first.cpu_s > 0.0
    assert all(t.start_s >= first.end_s for t in times[1:])
