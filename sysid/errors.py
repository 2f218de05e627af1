"""The one exceptions module of jointlab (docs/architecture.md, "Errors").

Every failure a user can cause raises a subclass of :class:`WorkbenchError`. The CLI turns
them into one ``error: ...`` line on stderr and exit status 2.

May import: the standard library only.
"""

from __future__ import annotations


class WorkbenchError(Exception):
    """Base of every error a user of jointlab can cause."""


class DataError(WorkbenchError, ValueError):
    """A log file is missing, unreadable or malformed (names file, column, rows, fix)."""


class ProjectError(WorkbenchError, ValueError):
    """A project or muscle TOML file is invalid (names file and key path)."""


class UnitError(DataError):
    """A unit string cannot be parsed or has the wrong dimension for its signal."""


class NotFittedError(WorkbenchError, ValueError, AttributeError):
    """An estimator was used before ``fit`` was called."""


class SolverError(WorkbenchError, RuntimeError):
    """A numerical solver (least squares, IPOPT, ODE integrator) failed."""


class ArtifactError(WorkbenchError, ValueError):
    """A JSON artifact (identified.json, design.json, ...) is missing or malformed."""
