"""Content-keyed cache of the analyses that do not depend on the project.

The muscle analyses (Chapters 2–3) depend only on the muscle file and the code; the bio-inspired
analyses (Chapters 3–5) only on the code. Their result records (:class:`sysid.serial.Record`) are
stored as ``to_dict()`` under a key that hashes exactly those inputs and read back with the
record type's ``from_dict()``, so a repeated ``jointlab run`` / ``jointlab muscle`` reads them
instead of recomputing them (≈ 10–20 s of CPU), and any change to what they depend on misses.

* **Key.** SHA-256 of: the kind (``muscle`` / ``bio``), the bytes of the muscle file (muscle
  only), the *code version* — a hash of every ``.py`` file of the packages the analyses import
  (``design``, ``sysid``) and of this module — and the versions of Python, numpy, scipy and
  casadi. Editing a source file, the muscle file or upgrading a numerical package therefore
  invalidates the entry; nothing has to be cleared by hand.
* **Location.** ``$JOINTLAB_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/jointlab``, else
  ``~/.cache/jointlab``; one ``<kind>-<key>.json`` file per entry. ``JOINTLAB_CACHE=off``
  (or ``0``/``no``) disables reading and writing.
* **Safety.** Entries are written atomically (temporary file + rename); an unreadable or
  malformed entry (bad JSON, or one ``from_dict`` rejects) is ignored and recomputed; at most
  :data:`MAX_ENTRIES` entries per kind are kept (the least recently used are removed). A cache
  that cannot be written (read-only home) only costs the recomputation.

May import: :mod:`sysid.errors`, :mod:`sysid.serial`, :mod:`sysid.versions` and the standard
library.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from collections.abc import Callable
from functools import lru_cache
from pathlib import Path
from typing import TypeVar

from sysid.errors import ArtifactError
from sysid.serial import Record
from sysid.versions import versions

__all__ = ["cache_dir", "cached", "code_version", "enabled", "MAX_ENTRIES"]

MAX_ENTRIES = 8
_ROOT = Path(__file__).resolve().parents[1]
#: packages whose source decides the cached results
_PACKAGES = ("design", "sysid")


def enabled() -> bool:
    return os.environ.get("JOINTLAB_CACHE", "on").strip().lower() not in ("off", "0", "no",
                                                                         "false")


def cache_dir() -> Path:
    env = os.environ.get("JOINTLAB_CACHE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "jointlab"


@lru_cache(maxsize=1)
def code_version() -> str:
    """Hash of the analysis code (every .py of design/ and sysid/, and this module) and the
    numerical packages' versions."""
    h = hashlib.sha256()
    files = sorted(p for pkg in _PACKAGES for p in (_ROOT / pkg).rglob("*.py"))
    for path in [*files, Path(__file__).resolve()]:
        h.update(str(path.relative_to(_ROOT)).encode())
        h.update(path.read_bytes())
    for name, ver in versions(("numpy", "scipy", "casadi")).items():
        h.update(f"{name}={ver}".encode())
    return h.hexdigest()


def _key(kind: str, inputs: bytes) -> str:
    h = hashlib.sha256()
    for part in (kind.encode(), inputs, code_version().encode()):
        h.update(len(part).to_bytes(8, "little"))
        h.update(part)
    return h.hexdigest()[:32]


R = TypeVar("R", bound=Record)


def cached(kind: str, inputs: bytes, compute: Callable[[], R], record: type[R]) -> R:
    """``compute()`` (a ``record``), or the ``record`` stored for the same ``kind``, ``inputs``
    and code version (read back with ``record.from_dict``)."""
    if not enabled():
        return compute()
    root = cache_dir()
    path = root / f"{kind}-{_key(kind, inputs)}.json"
    try:
        value = record.from_dict(json.loads(path.read_text(encoding="utf-8")))
        os.utime(path)  # recently used
        return value
    except (OSError, ValueError, ArtifactError, TypeError, KeyError):
        pass
    result = compute()
    try:
        root.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=root, prefix=f".{kind}-", suffix=".tmp")
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(result.to_dict(), f, allow_nan=False)
        os.replace(tmp, path)
        _prune(root, kind)
    except (OSError, TypeError, ValueError):
        try:
            os.unlink(tmp)
        except (OSError, UnboundLocalError):
            pass
    return result


def _prune(root: Path, kind: str) -> None:
    entries = sorted(root.glob(f"{kind}-*.json"), key=lambda p: p.stat().st_mtime, reverse=True)
    for old in entries[MAX_ENTRIES:]:
        try:
            old.unlink()
        except OSError:
            pass
