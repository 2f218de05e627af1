"""Small types every jointlab stage shares: :class:`CheckStatus` (what ``check``/``run``
return) and the ``Progress`` callback type, with its silent default :func:`quiet`.

It sits below every other jointlab module so that the stages (``*_steps``), the stage layer
(:mod:`jointlab.pipeline`) and the transactions (:mod:`jointlab.runner`) can share these
without importing each other. May import: the standard library only.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

__all__ = ["CheckStatus", "Progress", "quiet"]

#: a progress callback: one human-readable line per call
Progress = Callable[[str], None]


def quiet(_: str) -> None:
    """The progress callback that says nothing."""


@dataclass(frozen=True)
class CheckStatus:
    """The outcome of ``check`` (and ``run``): passed, a one-line summary, the table printed."""

    passed: bool
    summary: str
    table: str = ""
