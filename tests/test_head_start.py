"""jointlab.head_start: the muscle worker of ``jointlab run`` started before the drive's modules
are imported (issue 23), adopted only when it computes what the validated project asks for."""

from __future__ import annotations

import subprocess
import sys
import time

from conftest import REPO
from jointlab import head_start
from jointlab.workers import Task, Workers

DEFAULT = REPO / "datasets" / "thesis_drive" / "project.toml"


def test_the_head_start_imports_none_of_the_drive_modules():
    """The point of the head start: the muscle task's modules are light. python-control,
    pandas and pint (≈ 2.5 s of CPU) must not come with them, nor with ``import design``."""
    code = ("import sys, jointlab.head_start, jointlab.analysis_tasks, design.muscle.analysis, "
            "jointlab.cache, jointlab.stages; "
            "print(sorted(m for m in ('control', 'pandas', 'pint', 'matplotlib', 'scipy.signal')"
            " if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=REPO, check=True).stdout.strip()
    assert out == "[]"


def test_design_still_re_exports_its_api():
    import design
    from design import analyse_loop, routh_table
    from design.drive.routh import routh_table as direct

    assert routh_table is direct and callable(analyse_loop)
    assert sorted(design.__all__) == sorted(design._EXPORTS)
    assert set(design.__all__) <= set(dir(design))


def _write(path, text):
    path.write_text(text)
    return path


def test_no_guess_when_the_project_names_no_usable_muscle_file(tmp_path):
    muscle = (REPO / "jointlab" / "defaults" / "muscle.toml").read_text()
    cases = {
        "missing.toml": None,
        "bad.toml": "name = [",
        "none.toml": 'name = "x"\n',
        "number.toml": 'name = "x"\n[muscle]\nfile = 3\n',
        "gone.toml": 'name = "x"\n[muscle]\nfile = "nowhere.toml"\n',
        "broken.toml": 'name = "x"\n[muscle]\nfile = "broken_muscle.toml"\n',
    }
    _write(tmp_path / "broken_muscle.toml", muscle + "\n[spline]\nno_such_key = 1\n")
    import os

    os.mkfifo(tmp_path / "fifo.toml")  # would hang a plain read
    cases["fifo_project.toml"] = 'name = "x"\n[muscle]\nfile = "fifo.toml"\n'

    for name, text in cases.items():
        path = tmp_path / name if text is None else _write(tmp_path / name, text)
        assert head_start._guess(path) is None, name


def test_the_guess_is_what_the_project_loader_reads(tmp_path):
    from jointlab.pipeline import load
    from jointlab.runner import preflight

    config, muscle_file, key = head_start._guess(None)  # None: the default project
    project = load(None)
    assert muscle_file == project.muscle and key == project.muscle.read_bytes()
    assert config == preflight(project)


def test_adopted_only_when_equal_and_cancelled_otherwise(tmp_path):
    from dataclasses import replace

    config, muscle_file, key = head_start._guess(DEFAULT)
    # a stand-in for the muscle worker (the real one would compute for seconds)
    head = head_start.HeadStart(Workers([]), config=config, key=key, muscle_file=muscle_file)
    with head.workers as workers:
        workers.start(Task(head_start.MUSCLE, time.sleep, (60,)))
        assert head.adopt(config, muscle_file, key)
        assert workers.running(head_start.MUSCLE)
        other = replace(config, optimal_setup=replace(config.optimal_setup, seed=1))
        assert not head.adopt(other, muscle_file, key)  # a different configuration
        assert not workers.running(head_start.MUSCLE)
        assert not head.adopt(config, muscle_file, key)  # nothing left to adopt


def test_a_changed_file_or_no_muscle_stage_cancels(tmp_path):
    config, muscle_file, key = head_start._guess(DEFAULT)
    for args in ((config, muscle_file, key + b"\n"), (config, tmp_path / "m.toml", key),
                 (None, None, None)):
        head = head_start.HeadStart(Workers([]), config=config, key=key,
                                    muscle_file=muscle_file)
        with head.workers as workers:
            workers.start(Task(head_start.MUSCLE, time.sleep, (60,)))
            assert not head.adopt(*args)
            assert not workers.running(head_start.MUSCLE)


def test_begin_starts_the_muscle_worker_on_the_default_project():
    head = head_start.begin(None, t0=time.time())
    with head.workers as workers:
        assert workers.running(head_start.MUSCLE)
        assert head.config is not None and head.muscle_file.name == "muscle.toml"
    # leaving the block stopped it (the real command adopts it in jointlab.runner.run)


def test_cancel_stops_the_process():
    import os

    import pytest

    with Workers([Task("slow", time.sleep, (60,))]) as workers:
        pid = workers._procs["slow"].pid
        workers.cancel("slow")
        assert not workers.running("slow")
        with pytest.raises(ProcessLookupError):  # stopped and reaped, not left as a zombie
            os.kill(pid, 0)
        workers.cancel("slow")  # nothing to stop: no error


def _collector_on() -> bool:
    import gc

    return gc.isenabled()


def test_a_worker_collects_garbage_although_the_parent_imports_without():
    """`jointlab run` imports with the collector off (cli.run); a worker forked meanwhile (the
    head start) must turn it on for its own work, and the parent's state is left as it was."""
    import gc

    gc.disable()
    try:
        with Workers([Task("gc", _collector_on)]) as workers:
            assert workers.result("gc") is True
        assert not gc.isenabled()
    finally:
        gc.enable()


def test_run_turns_the_collector_on_after_its_imports(tmp_path, monkeypatch):
    """cli.run: off for the imports, on (with the imported objects frozen) before the run."""
    import gc

    from jointlab import cli, runner

    seen = {}

    def fake_run(project, **kw):
        seen["enabled"] = gc.isenabled()
        seen["frozen"] = gc.get_freeze_count()
        raise cli.CheckFailed("stop here")

    monkeypatch.setattr(runner, "run", fake_run)
    gc.unfreeze()  # earlier forks in this process froze theirs
    try:
        assert cli.main(["run", "--out", str(tmp_path / "out")]) == cli.EXIT_CHECK_FAILED
    finally:
        gc.enable()
        gc.unfreeze()
    assert seen["enabled"] is True and seen["frozen"] > 10_000
