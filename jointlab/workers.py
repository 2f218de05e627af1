"""Worker processes with an explicit shutdown, for the independent branches of ``jointlab run``.

Why not a bare ``ProcessPoolExecutor``: on Ctrl-C every process of the group gets SIGINT, a pool
worker turns it into a result, goes back to its blocking pipe read, and the parent waits on it
forever (issue 12). Here each task is one process that ignores SIGINT (the parent decides), sends
one message (its result or its exception) over its own pipe, and is stopped with SIGTERM, then
SIGKILL, by :meth:`Workers.shutdown` — which ``with`` always calls. The parent only ever waits
with a timeout, so a signal handler in the parent runs within a fraction of a second. A worker
whose parent is gone (killed with SIGKILL) exits by itself.

May import: the standard library only.
"""

from __future__ import annotations

import gc
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from typing import Any

#: how long a worker gets to exit after SIGTERM before it is killed (s)
TERMINATE_GRACE_S = 0.5
_POLL_S = 0.1


@dataclass(frozen=True)
class Task:
    """``fn(*args, **kwargs)`` run in a worker; its result (or exception) must pickle."""

    name: str
    fn: Callable[..., Any]
    args: tuple = ()
    kwargs: dict = field(default_factory=dict)


class WorkerFailed(Exception):
    """A worker died without a message (killed, out of memory, a crash in C code)."""


def _watch_parent(parent: int) -> None:
    while True:
        time.sleep(0.5)
        if os.getppid() != parent:
            os._exit(1)


def _child(conn: Connection, task: Task, parent: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops us; no half-sent results
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    # forked with both blocked (see Workers.start); a pending SIGTERM now ends us
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    gc.enable()  # the parent may be importing with the collector off (jointlab run)
    try:
        value = task.fn(*task.args, **task.kwargs)
        result = ("ok", value)
    except BaseException as exc:  # noqa: BLE001 - everything goes back to the parent
        tb = traceback.format_exc()
        try:
            import pickle

            pickle.dumps(exc)
            result = ("error", exc, tb)
        except Exception:  # an exception that does not pickle: its text
            result = ("error", RuntimeError(f"{type(exc).__name__}: {exc}"), tb)
    try:
        conn.send(result)
    finally:
        conn.close()


class Workers:
    """Start :class:`Task` s in processes; :meth:`results` collects them; leaving the ``with``
    block stops whatever still runs (always, also on an exception or a signal)."""

    def __init__(self, tasks: list[Task]):
        # fork: the child starts with the parent's signal mask (blocked in start(), so no
        # signal can reach it before it has set its own handlers; spawn resets the mask and a
        # Ctrl-C during the new interpreter's imports printed a traceback) and with the
        # arguments in memory (no pickling of large logs). The parent has no threads then.
        self._ctx = mp.get_context("fork")
        self._tasks = tasks
        self._procs: dict[str, Any] = {}
        self._conns: dict[str, Connection] = {}
        self._results: dict[str, Any] = {}

    def __enter__(self) -> Workers:
        for task in self._tasks:
            self.start(task)
        return self

    def start(self, task: Task) -> None:
        """Start one more task (e.g. once its inputs are validated)."""
        recv, send = self._ctx.Pipe(duplex=False)
        proc = self._ctx.Process(target=_child, args=(send, task, os.getpid()),
                                 name=f"jointlab-{task.name}", daemon=True)
        # everything alive now moves to the collector's permanent generation (Python's gc docs
        # on fork without exec): the worker's collections no longer traverse the parent's
        # ~10^5 objects, each collection's writes to their headers no longer copy the shared
        # pages, and the parent's later ones skip them too (≈ 0.3 s of CPU per worker)
        gc.freeze()
        old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        try:  # the child inherits the mask: no signal before it has set its handlers
            proc.start()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)
        send.close()
        self._procs[task.name], self._conns[task.name] = proc, recv

    def __exit__(self, *exc) -> None:
        self.shutdown()

    def running(self, name: str) -> bool:
        """Task ``name`` was started (and not cancelled)."""
        return name in self._procs

    def cancel(self, name: str) -> None:
        """Stop task ``name`` (SIGTERM, then SIGKILL) and forget it; its result, if one
        arrived, is dropped. Nothing when no such task runs."""
        proc, conn = self._procs.pop(name, None), self._conns.pop(name, None)
        self._results.pop(name, None)
        if proc is not None:
            _stop([proc])
            proc.close() if proc.exitcode is not None else None
        if conn is not None:
            conn.close()

    def poll(self, timeout: float = _POLL_S) -> None:
        """Receive the messages that arrived within ``timeout``; re-raise a worker's error."""
        pending = {conn: name for name, conn in self._conns.items()
                   if name not in self._results}
        if not pending:
            return
        for conn in wait(list(pending), timeout=timeout):
            name = pending[conn]
            try:
                msg = conn.recv()
            except (EOFError, OSError):
                code = self._procs[name].exitcode
                raise WorkerFailed(f"the {name} worker ended without a result "
                                   f"(exit code {code})") from None
            if msg[0] == "error":
                _, exc, tb = msg
                if os.environ.get("JOINTLAB_DEBUG"):
                    print(tb, file=sys.stderr)
                raise exc
            self._results[name] = msg[1]

    def done(self, name: str) -> bool:
        return name in self._results

    def result(self, name: str) -> Any:
        """Wait (in short polls, so that signals are handled) for task ``name``."""
        while name not in self._results:
            self.poll()
        return self._results[name]

    def reap(self) -> None:
        """Wait for the workers whose result arrived to exit (they do right after sending), so
        that their CPU time is counted now and not in a later step's children."""
        for name, proc in self._procs.items():
            if name in self._results:
                proc.join(TERMINATE_GRACE_S)

    def shutdown(self) -> None:
        """Stop every worker still running: SIGTERM, then SIGKILL after the grace time."""
        _stop(self._procs.values())
        for proc in self._procs.values():
            proc.join(0)
            proc.close() if proc.exitcode is not None else None
        for conn in self._conns.values():
            conn.close()


def _stop(procs) -> None:
    """SIGTERM to every process still alive, SIGKILL to those alive after the grace time."""
    alive = [p for p in procs if p.is_alive()]
    for proc in alive:
        proc.terminate()
    deadline = time.monotonic() + TERMINATE_GRACE_S
    for proc in alive:
        proc.join(max(deadline - time.monotonic(), 0.0))
        if proc.is_alive():
            proc.kill()
            proc.join(1.0)
