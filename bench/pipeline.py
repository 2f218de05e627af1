"""Benchmark: the whole default pipeline (`jointlab run`) against a plain sequential run.

Both run the same stages on the bundled default project (datasets/thesis_drive/project.toml) and
write the same artifacts: the baseline calls identify, design, muscle, check and report one after
another in one process; `jointlab run` (jointlab.pipeline.run) runs the muscle branch, which does
not depend on the identification, in a second process beside identify → design. The stage times
of the baseline show where the time goes. Budget: the issue asks for the default pipeline in
under 60 s on 2 cores.

Usage: ``python bench/pipeline.py``. Last line: ``speedup: <baseline time / run time>``.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from jointlab import pipeline


def sequential(project, out: Path) -> dict[str, float]:
    times = {}
    for name, step in (
        ("identify", lambda: pipeline.identify(project, out=out)),
        ("design", lambda: pipeline.design(project, out=out)),
        ("muscle", lambda: pipeline.muscle(project.muscle, out=out)),
        ("check", lambda: pipeline.check(project, identified=out / "identified.json",
                                         json_path=out / "checks.json",
                                         junit=out / "checks.xml")),
        ("report", lambda: pipeline.report(project, out=out)),
    ):
        t0 = time.perf_counter()
        step()
        times[name] = time.perf_counter() - t0
    return times


def main() -> None:
    project = pipeline.load(None)
    with tempfile.TemporaryDirectory() as tmp:
        stages = sequential(project, Path(tmp) / "baseline")
        base = sum(stages.values())
        print("baseline (sequential stages): " + ", ".join(f"{k} {v:.1f} s"
                                                         for k, v in stages.items())
              + f"; total {base:.1f} s")
        t0 = time.perf_counter()
        status = pipeline.run(project, out=Path(tmp) / "run")
        run_time = time.perf_counter() - t0
        print(f"jointlab run (muscle branch on a second core): {run_time:.1f} s; "
              f"checks {'passed' if status.passed else 'FAILED'}")
    print(f"speedup: {base / run_time:.2f}")


if __name__ == "__main__":
    main()
