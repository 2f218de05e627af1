"""The one place jointlab gathers versions: of Python and of installed distributions.

:func:`versions` is what the artifacts record (provenance.json's ``versions``, the report's
footer, design.json's ``check_inputs``, the fleet's and the analysis cache's keys), so that a
result says which code made it. May import: the standard library only (every package may
import this module).
"""

from __future__ import annotations

import platform
from importlib.metadata import PackageNotFoundError, version

__all__ = ["RUN_DISTRIBUTIONS", "REPORT_DISTRIBUTIONS", "NOT_INSTALLED", "version_of",
           "versions"]

#: the distributions a run depends on (provenance.json, the report footer's "run" column)
RUN_DISTRIBUTIONS = ("jointlab", "numpy", "scipy", "pandas", "control", "casadi", "matplotlib",
                     "jinja2", "pint", "click")
#: the distributions that draw the report (the footer's "rendered with")
REPORT_DISTRIBUTIONS = ("jointlab", "matplotlib", "jinja2")
#: what stands for a distribution that is not installed
NOT_INSTALLED = "not installed"


def version_of(dist: str) -> str:
    """The installed version of distribution ``dist``, or :data:`NOT_INSTALLED`."""
    try:
        return version(dist)
    except PackageNotFoundError:
        return NOT_INSTALLED


def versions(dists: tuple[str, ...] = RUN_DISTRIBUTIONS, *, python: bool = True) -> dict[str, str]:
    """``{"python": ..., dist: version, ...}`` in that order (``python=False``: without it)."""
    out = {"python": platform.python_version()} if python else {}
    out.update((d, version_of(d)) for d in dists)
    return out
