"""A head start for ``jointlab run``'s muscle analyses: started before the drive's modules are
imported (issue 23, the default run in 15 s).

``jointlab run`` spends its first seconds on one core importing python-control, scipy.signal,
pandas, pint and matplotlib before it can read the project. The muscle analyses need none of
these (numpy, scipy and casadi only, :mod:`jointlab.analysis_tasks`) and depend on the project
only through its muscle file. So the command peeks at the project file (TOML only, no
validation), and if it names a muscle file that parses, starts the muscle worker at once, on the
second core, while the main process goes on importing and then loads and validates the project.

The head start is a guess that is checked, never trusted: :func:`jointlab.runner.run` adopts
the running worker only when the project, as validated, runs the muscle stage on a
configuration equal to the guessed one from the same file bytes; otherwise the worker is
stopped and the muscle analyses start afresh (:meth:`HeadStart.adopt`). Any problem with the
peek (a missing file, bad TOML, a muscle file that does not parse) means no head start: the
project's own loading then says what is wrong, as without it. The worker runs inside the
command's :class:`jointlab.workers.Workers`, so an error, Ctrl-C or SIGTERM stops it too.

May import: :mod:`jointlab.analysis_tasks`, :mod:`jointlab.paths`, :mod:`jointlab.workers`,
:mod:`sysid` (config, files), :mod:`design.muscle.config` (light modules only: see above).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from jointlab.analysis_tasks import MUSCLE, timed_muscle_task
from jointlab.workers import Workers

if TYPE_CHECKING:
    from design.muscle.config import MuscleConfig


@dataclass
class HeadStart:
    """The command's workers, and what the muscle worker (if any) was started on."""

    workers: Workers
    config: MuscleConfig | None = None
    key: bytes | None = None
    muscle_file: Path | None = None

    def adopt(self, config: MuscleConfig | None, muscle_file: Path | None,
              key: bytes | None) -> bool:
        """True when the running muscle worker computes exactly what the validated project
        asks for (same file, same bytes, equal configuration); else it is stopped (if one was
        started) and False is returned."""
        if self.config is None:
            return False
        same = (config is not None and muscle_file == self.muscle_file and key == self.key
                and config == self.config)
        if not same:
            self.workers.cancel(MUSCLE)
            self.config = self.key = self.muscle_file = None
        return same


def _guess(project: str | Path | None) -> tuple[MuscleConfig, Path, bytes] | None:
    """The muscle configuration the project file names, read without validating the project
    (None when there is none or anything is off: the project's loading will say what)."""
    from design.muscle.config import load_muscle_config
    from jointlab.paths import DEFAULT_PROJECT
    from sysid.config import read_toml
    from sysid.files import SMALL_FILE_LIMIT, read_bytes

    path = Path(project) if project is not None else DEFAULT_PROJECT
    try:
        path = path.resolve()
        value = read_toml(path).get("muscle", {}).get("file")
        if not isinstance(value, str) or not value:
            return None
        muscle_file = (path.parent / value).resolve()  # as jointlab.project resolves it
        # a regular file within the limit, as the run's preflight asks (a FIFO would hang)
        key = read_bytes(muscle_file, what="[muscle].file", limit=SMALL_FILE_LIMIT)
        return load_muscle_config(muscle_file), muscle_file, key
    except Exception:  # noqa: BLE001 - a guess: the project's own loading reports problems
        return None


def begin(project: str | Path | None, *, t0: float) -> HeadStart:
    """Start the muscle worker of ``jointlab run PROJECT`` (None: the default project) if the
    project names a muscle file that parses; ``t0``: the run's start (``time.time()``). Use the
    returned ``workers`` as a context manager around the rest of the command."""
    head = HeadStart(Workers([]))
    guess = _guess(project)
    if guess is None:
        return head
    head.config, head.muscle_file, head.key = guess
    head.workers.start(timed_muscle_task(head.config, head.key, t0))
    return head
