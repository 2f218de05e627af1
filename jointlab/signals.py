"""SIGINT and SIGTERM end a jointlab command cleanly: exit 130 or 143 (128 + signal number).

The handler raises :class:`Interrupted` in the main thread; the ``with`` blocks on the way out
stop the worker processes (:mod:`jointlab.workers`) and remove the run's temporary folder
(:mod:`jointlab.transaction`). ``Interrupted`` is a ``BaseException`` but not a
``KeyboardInterrupt``, so that click does not turn it into its generic "Aborted!" and no library
swallows it with ``except Exception``. After the first signal further ones are ignored: the
cleanup is short and bounded and must not itself be interrupted.

May import: the standard library only.
"""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(BaseException):  # noqa: N818 - it is not an error of the user's
    """A SIGINT or SIGTERM arrived; ``exit_code`` is 128 + the signal number."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum
        self.name = signal.Signals(signum).name
        self.exit_code = 128 + signum


def _handler(signum, _frame) -> None:
    for sig in SIGNALS:
        signal.signal(sig, signal.SIG_IGN)
    raise Interrupted(signum)


@contextmanager
def handle_signals() -> Iterator[None]:
    """Install the handlers for the duration of a command (the main thread only)."""
    old = {sig: signal.getsignal(sig) for sig in SIGNALS}
    try:
        for sig in SIGNALS:
            signal.signal(sig, _handler)
    except ValueError:  # not the main thread (e.g. a test runner's worker thread)
        yield
        return
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
