"""A real SIGINT/SIGTERM sent to the process group of a real ``jointlab run`` (issue 12).

The signal goes out when the run reaches a stage (early: the logs are being read; middle: the
drive design; late: the muscle NLP and the bio-inspired studies), which under load is a steadier
clock than seconds. Each time the run must end promptly with 130 (143), leave ``--out`` exactly
as it was (a folder with an earlier run's artifact in it), leave no temporary folder next to it
and no process of its group alive. Nothing here asserts a duration tighter than the hang the
issue reported: the 2 s of the issue are printed, the assertion allows for a loaded machine.
"""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

pytestmark = pytest.mark.slow

#: generous bound for "ended" on a loaded 2-core machine; a hang is unbounded
END_BOUND_S = 15.0


def snapshot(root):
    return {name: hashlib.sha256((root / name).read_bytes()).hexdigest()
            for name in sorted(os.listdir(root))}


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # pragma: no cover
        return True
    return True


def interrupt_run(tmp_path, marker: str, sig: int):
    out = tmp_path / "out"
    out.mkdir()
    (out / "identified.json").write_text('{"from": "an earlier run"}\n')
    (out / "notes.txt").write_text("the user's own file\n")
    before, siblings = snapshot(out), sorted(os.listdir(tmp_path))
    # no analysis cache: a cached bio branch would finish before the marker is ever printed
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", JOINTLAB_CACHE="off")
    proc = subprocess.Popen([sys.executable, "-m", "jointlab.cli", "run", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            start_new_session=True)
    lines: list[str] = []
    seen = threading.Event()

    def reader():
        for line in proc.stderr:
            lines.append(line)
            if marker in line:
                seen.set()

    thread = threading.Thread(target=reader, daemon=True)
    thread.start()
    if not seen.wait(timeout=600):
        os.killpg(proc.pid, signal.SIGKILL)
        pytest.fail(f"the run never reached {marker!r}: {''.join(lines)[-2000:]}")
    t0 = time.monotonic()
    os.killpg(proc.pid, sig)
    try:
        proc.wait(timeout=END_BOUND_S)
    except subprocess.TimeoutExpired:
        # what was still alive, and where it was, for the report of a hang (seen once under
        # the whole suite's load, not reproduced alone)
        group = subprocess.run(["ps", "-o", "pid,stat,wchan:24,etime,args", "-g",
                                str(proc.pid)], capture_output=True, text=True).stdout
        os.killpg(proc.pid, signal.SIGKILL)
        pytest.fail(f"jointlab run did not end within {END_BOUND_S} s of the signal (hang); "
                    f"its process group:\n{group}\nits last output:\n"
                    f"{''.join(lines)[-2000:]}")
    took = time.monotonic() - t0
    thread.join(5)
    print(f"{marker!r}: ended {took:.2f} s after {signal.Signals(sig).name}")
    deadline = time.monotonic() + 5
    while _group_alive(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _group_alive(proc.pid), "a worker process outlived the interrupted run"
    err = "".join(lines)
    assert proc.returncode == 128 + sig, err[-3000:]
    assert "Traceback" not in err and "internal error" not in err, err[-3000:]
    assert [ln for ln in err.splitlines() if ln.startswith("error:")][-1].startswith(
        "error: interrupted")
    assert snapshot(out) == before, "--out changed"
    assert sorted(os.listdir(tmp_path)) == siblings, "a temporary folder was left behind"


@pytest.mark.parametrize("marker", [
    "identify:",                         # early (~5 s): logs are read, workers just started
    "design: speed loop",                # middle (~15 s): drive design, muscle NLP running
    "bio: controllers on the drive twin",  # late (~25 s): the last bio study
])
def test_sigint_at_three_stages_leaves_out_as_it_was(tmp_path, marker):
    interrupt_run(tmp_path, marker, signal.SIGINT)


def test_sigterm_exits_143(tmp_path):
    interrupt_run(tmp_path, "muscle NLP: start", signal.SIGTERM)
