"""Writing artifacts atomically: a run that fails leaves no half-written file behind.

Every JSON artifact (an object with an ``artifact`` key) written inside a transaction
(:func:`run_scope`, entered by :class:`jointlab.transaction.OutputTransaction`) carries that
run's ``run_id``; the worker processes of a run are forked inside the scope and stamp the same
id. :func:`check_one_run` refuses an ``--out`` whose artifacts name different runs (issue 22:
a concurrent ``run`` and ``identify`` mixed two projects in one folder).

May import: :mod:`sysid` (errors, files, serial) and the standard library.
"""

from __future__ import annotations

import json
import os
import tempfile
import uuid
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from sysid.errors import ArtifactError
from sysid.files import read_bytes
from sysid.serial import dumps, plain


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` via a temporary file in the same folder and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; artifacts are ordinary files
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_run_id: str | None = None


def new_run_id() -> str:
    return uuid.uuid4().hex


@contextmanager
def run_scope(run_id: str) -> Iterator[str]:
    """JSON artifacts written in the block (also by processes forked in it) carry ``run_id``."""
    global _run_id
    old, _run_id = _run_id, run_id
    try:
        yield run_id
    finally:
        _run_id = old


def current_run_id() -> str | None:
    return _run_id


def write_json(path: str | Path, data: Any) -> Path:
    """``data`` written atomically as JSON under the one rule of :func:`sysid.serial.plain`;
    an artifact gets the current run's ``run_id`` (:func:`run_scope`)."""
    data = plain(data)
    if _run_id is not None and isinstance(data, dict) and "artifact" in data:
        data = {**data, "run_id": _run_id}
    return write_text(path, dumps(data) + "\n")  # json.dumps(indent=2), faster


def check_one_run(out: Path, names: Iterable[str]) -> str | None:
    """The run id shared by the JSON artifacts ``names`` present in ``out`` (None: none has
    one); artifacts of two different runs are an ArtifactError naming both."""
    seen: dict[str, str] = {}
    for name in names:
        path = Path(out) / name
        if not name.endswith(".json") or not path.is_file():
            continue
        data = read_json(path, what=f"artifact {name}")
        rid = data.get("run_id") if isinstance(data, dict) else None
        if isinstance(rid, str):
            seen[name] = rid
    if len(set(seen.values())) > 1:
        (a, ra), (b, rb) = next(iter(seen.items())), next(
            (n, r) for n, r in seen.items() if r != next(iter(seen.values())))
        raise ArtifactError(f"{out}: {a} (run {ra[:8]}) and {b} (run {rb[:8]}) were written by "
                            "different runs into one folder; rerun jointlab run PROJECT --out "
                            f"{out} to make them one run")
    return next(iter(seen.values()), None)


#: largest JSON artifact read back (the default run's are a few MB)
JSON_SIZE_LIMIT = 256 << 20


def read_json(path: str | Path, *, what: str) -> Any:
    """Parsed JSON of a regular file (special files and oversized files refused unread)."""
    path = Path(path)
    if not os.path.lexists(path):
        raise ArtifactError(f"{what} {path} does not exist; run the step that writes it first "
                            "(e.g. jointlab identify PROJECT)")
    raw = read_bytes(path, what=what, limit=JSON_SIZE_LIMIT, error=ArtifactError)
    try:
        return json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise ArtifactError(f"{what} {path} is not UTF-8 text; regenerate it") from None
    except (json.JSONDecodeError, RecursionError) as exc:
        where = f"line {exc.lineno}, column {exc.colno}: {exc.msg}" if isinstance(
            exc, json.JSONDecodeError) else "nested too deeply"
        raise ArtifactError(f"{what} {path} is not valid JSON ({where}); regenerate it"
                            ) from None
