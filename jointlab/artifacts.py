"""Writing artifacts atomically: a run that fails leaves no half-written file behind."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

from sysid.errors import ArtifactError
from sysid.results import plain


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
    """JSON-plain ``data`` (numpy values converted, NaN/inf as null) written atomically."""
    return write_text(path, json.dumps(plain(data), indent=2, allow_nan=False) + "\n")


def read_json(path: str | Path, *, what: str) -> dict:
    path = Path(path)
    if not path.is_file():
        raise ArtifactError(f"{what} {path} does not exist; run the step that writes it first "
                            "(e.g. jointlab identify PROJECT)")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ArtifactError(f"{what} {path} is not readable JSON ({exc}); regenerate it") from None
