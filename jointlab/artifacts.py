"""Writing artifacts atomically: a run that fails leaves no half-written file behind."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

from sysid.errors import ArtifactError
from sysid.files import read_bytes
from sysid.serial import plain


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


def write_json(path: str | Path, data: Any) -> Path:
    """``data`` written atomically as JSON under the one rule of :func:`sysid.serial.plain`."""
    return write_text(path, json.dumps(plain(data), indent=2, allow_nan=False) + "\n")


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
