"""Benchmark: the whole default pipeline (`jointlab run`) against a plain sequential run.

All runs do the same stages on the bundled default project (datasets/thesis_drive/project.toml)
and write the same artifacts, in the same call:

1. *sequential* (the baseline): identify, design, muscle (+ bio-inspired analyses), check and
   report one after another in one process, with the analysis cache off
   (``JOINTLAB_CACHE=off``) and the report's figures drawn in one process
   (``JOINTLAB_REPORT_WORKERS=1``): what a run cost before any of this work. Its stage times
   show where the time goes.
2. ``jointlab run PROJECT --out OUT`` as a user types it (a fresh interpreter: its imports,
   the project's loading and the command's head start count) with an empty analysis cache (a
   first run: the muscle branch computes and stores, jointlab/cache.py), on a copy of the
   default project's folder;
3. the same command again with that cache warm (every later run on the same code and muscle
   file: the project-independent analyses are read, not recomputed).

The cache lives in a temporary directory of this call (``JOINTLAB_CACHE_DIR``), so the user's
cache is neither used nor touched. BLAS runs on one thread. The cold run's steps and critical
path are printed from its stages.json. Last line: ``cold_wall_s: X warm_wall_s: Y speedup: Z``
with X and Y the wall times of the cold (empty cache: issue 23's ≤ 15 s goal) and the warm
``jointlab run``, Z the sequential baseline's time over Y. CPU seconds (this process and its
children) are printed beside the wall-clock ones: on a loaded machine they show what the work
itself costs.

    python bench/pipeline.py [--smoke]

``--smoke``: the default project without its ``[muscle]`` table (tests/test_bench_smoke.py).
"""

# smoke: slow (tests/test_bench_smoke.py runs this --smoke with the slow tests: tens of seconds)
from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import re  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from jointlab import pipeline, runner  # noqa: E402
from jointlab.artifacts import read_json  # noqa: E402
from sysid.run_artifacts import StagePlan  # noqa: E402


def cpu() -> float:
    """CPU seconds of this process and of its finished children (the run's muscle branch and
    report workers): on a loaded machine the wall clock follows the other jobs, this does not."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def one_process_muscle(muscle_file: Path, out: Path) -> Path:
    """muscle.json with the muscle and the bio analyses one after the other in this process
    (``jointlab muscle`` runs them as two worker processes: not a sequential baseline)."""
    from design.muscle.config import load_muscle_config
    from jointlab.artifacts import write_json

    config = load_muscle_config(muscle_file)
    result = runner.merge_muscle(runner.muscle_task(config, muscle_file.read_bytes()),
                                 runner.bio_task())
    return write_json(out / "muscle.json", result)


def sequential(project, out: Path) -> dict[str, float]:
    times = {}
    muscle = [("muscle+bio", lambda: one_process_muscle(project.muscle, out))
              ] if project.muscle is not None else []
    for name, step in (
        ("identify", lambda: pipeline.identify(project, out=out)),
        ("design", lambda: pipeline.design(project, out=out)),
        *muscle,
        ("check", lambda: pipeline.check(project, identified=out / "identified.json",
                                         json_path=out / "checks.json",
                                         junit=out / "checks.xml")),
        ("report", lambda: pipeline.report(project, out=out)),
    ):
        t0 = time.perf_counter()
        step()
        times[name] = time.perf_counter() - t0
    return times


def timed_run(project_file: Path, out: Path) -> tuple[float, float, bool]:
    """``jointlab run PROJECT --out OUT`` as a user types it: a fresh interpreter, so the
    wall and CPU times include its imports and the project's loading (the step ``startup``)
    and the command's head start (jointlab/head_start.py). CPU: the command and its workers
    (all reaped children)."""
    t0, c0 = time.perf_counter(), cpu()
    proc = subprocess.run([sys.executable, "-c", "import sys; from jointlab.cli import main; "
                           "sys.exit(main())", "run", str(project_file), "--out", str(out)],
                          capture_output=True, text=True)
    wall, used = time.perf_counter() - t0, cpu() - c0
    if proc.returncode not in (0, 1):
        sys.exit(f"jointlab run failed (exit {proc.returncode}):\n{proc.stderr[-2000:]}")
    return wall, used, proc.returncode == 0


def reference_loop_s() -> float:
    """CPU seconds of a fixed pure-Python loop (8·10^6 multiply-adds): the speed of this machine
    at this moment. On the shared 2-core machine it varied from 0.9 to 2.0 s within minutes, with
    every stage's CPU time moving alike, so a figure is only comparable with its reference."""
    c0, s = time.process_time(), 0
    for i in range(8_000_000):
        s += i * i
    return time.process_time() - c0


def project_copy(tmp: Path, *, muscle: bool) -> Path:
    """The default project's folder copied into ``tmp`` (its logs are relative to it);
    without ``muscle`` its ``[muscle]`` table is dropped (the plan then skips the stage)."""
    folder = tmp / "project"
    shutil.copytree(pipeline.DEFAULT_PROJECT.parent, folder)
    path = folder / pipeline.DEFAULT_PROJECT.name
    if not muscle:
        text = path.read_text()
        cut = re.sub(r"(?ms)^\[muscle\]\n.*?(?=^\[|\Z)", "", text)
        assert cut != text and "[muscle]" not in cut, "no [muscle] table found to drop"
        path.write_text(cut)
    return path


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--smoke", action="store_true",
                    help="the default project without its [muscle] table (the plan skips the "
                         "muscle stage): the same three phases in seconds")
    args = ap.parse_args(argv)
    project = pipeline.load(None)
    if args.smoke:
        project = dataclasses.replace(project, muscle=None)
    print(f"machine: {os.cpu_count()} cores, load average "
          + " ".join(f"{v:.2f}" for v in os.getloadavg()) + " (1, 5, 15 min), reference loop "
          f"{reference_loop_s():.2f} s CPU")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        os.environ["JOINTLAB_CACHE_DIR"] = str(tmp / "cache")
        os.environ["JOINTLAB_CACHE"] = "off"
        os.environ["JOINTLAB_REPORT_WORKERS"] = "1"
        c0 = cpu()
        stages = sequential(project, tmp / "baseline")
        c_base = cpu() - c0
        del os.environ["JOINTLAB_REPORT_WORKERS"]
        base = sum(stages.values())
        print("sequential (cache off, report on one process): "
              + ", ".join(f"{k} {v:.1f} s" for k, v in stages.items())
              + f"; total {base:.1f} s wall, {c_base:.1f} s CPU")
        os.environ["JOINTLAB_CACHE"] = "on"
        project_file = project_copy(tmp, muscle=not args.smoke)
        cold, c_cold, ok_cold = timed_run(project_file, tmp / "cold")
        print(f"jointlab run, empty cache: {cold:.1f} s wall (speedup {base / cold:.2f}), "
              f"{c_cold:.1f} s CPU; checks {'passed' if ok_cold else 'FAILED'}")
        plan = StagePlan.from_dict(read_json(tmp / "cold" / "stages.json", what="stages file"))
        for step in plan.times:  # the cold run's own record of its steps (stages.json)
            print(f"    {step.line()}")
        print(f"    critical path: {' -> '.join(plan.critical_path)}")
        warm, c_warm, ok_warm = timed_run(project_file, tmp / "warm")
        print(f"jointlab run, warm cache: {warm:.1f} s wall, {c_warm:.1f} s CPU; checks "
              f"{'passed' if ok_warm else 'FAILED'}")
        if project.muscle is not None:
            # equal but for the run's own id (every artifact of a run carries it: issue 22)
            cold_m, warm_m = (read_json(tmp / k / "muscle.json", what="muscle file")
                              for k in ("cold", "warm"))
            same = ({k: v for k, v in cold_m.items() if k != "run_id"}
                    == {k: v for k, v in warm_m.items() if k != "run_id"})
            print("muscle.json of the cold and warm runs identical (but for run_id): "
                  + ("yes" if same else "NO"))
    print(f"reference loop after the runs: {reference_loop_s():.2f} s CPU")
    print(f"cold_wall_s: {cold:.1f} warm_wall_s: {warm:.1f} speedup: {base / warm:.2f}")


if __name__ == "__main__":
    main()
