"""Opening user-named input files safely: regular files only, within a size limit.

Every file a user names (project and muscle TOML, logs, plateau tables, ``--identified`` JSON) is
checked here before a byte is read: a FIFO would block the read forever, ``/dev/zero`` would
fill the memory, a directory or a symbolic-link loop would end in an OS error far from the cause.
The file is opened with ``O_NONBLOCK`` and checked again on the open descriptor, so a path that is
swapped for a FIFO between the check and the read cannot hang the run either.

Messages name the file and the fix; they never quote its content.

May import: :mod:`sysid.errors` and the standard library.
"""

from __future__ import annotations

import errno
import gzip
import io
import os
import stat
from pathlib import Path

from sysid.errors import DataError, WorkbenchError

#: largest input file accepted, on disk and after gzip decompression (docs/data.md, "Limits")
LOG_SIZE_LIMIT = 1 << 30  # 1 GiB: ~30 M rows of four columns
#: largest project / muscle / identified file accepted (they are a few kB)
SMALL_FILE_LIMIT = 16 << 20  # 16 MiB

_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISSOCK, "a socket"))


def _size_text(n: int) -> str:
    return f"{n / (1 << 20):.0f} MiB" if n >= 1 << 20 else f"{n} bytes"


def file_kind(mode: int) -> str:
    """'a directory', 'a FIFO (named pipe)', ... for a stat mode that is not a regular file."""
    for test, name in _KINDS:
        if test(mode):
            return name
    return "not a regular file"


def check_path_text(path: str | Path, *, what: str, error: type[WorkbenchError] = DataError
                    ) -> None:
    """Refuse NUL and control characters in a path a user wrote (they cannot be a file name
    the user meant, and the OS would refuse NUL with an unhelpful ValueError)."""
    text = str(path)
    bad = [ch for ch in text if ord(ch) < 32 or ord(ch) == 127]
    if bad:
        raise error(f"{what} {text!r} contains control character(s) "
                    f"({', '.join(sorted({f'U+{ord(c):04X}' for c in bad}))}); "
                    "write the path without them")


def check_regular_file(path: str | Path, *, what: str, limit: int = LOG_SIZE_LIMIT,
                       error: type[WorkbenchError] = DataError) -> os.stat_result:
    """The stat of ``path`` if it is an existing regular file within ``limit`` bytes, else
    ``error`` naming ``what`` and the fix. Symbolic links are followed (a loop is refused)."""
    path = Path(path)
    check_path_text(path, what=what, error=error)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise error(f"{what} {path} does not exist; check the path (relative paths are "
                    "relative to the project file)") from None
    except OSError as exc:
        raise error(f"{what} {path} cannot be opened: {_reason(exc)}") from None
    if not stat.S_ISREG(st.st_mode):
        raise error(f"{what} {path} is {file_kind(st.st_mode)}, not a regular file; give the "
                    "path of the file itself") from None
    if st.st_size > limit:
        raise error(f"{what} {path} is {_size_text(st.st_size)}, over the limit of "
                    f"{_size_text(limit)} for a {what}; split it into several files")
    return st


def _reason(exc: OSError) -> str:
    if exc.errno == errno.ELOOP:
        return "it is a symbolic link loop (or a chain of too many links); point it at a file"
    if exc.errno == errno.ENAMETOOLONG:
        return "the name is too long for the file system; shorten it"
    if exc.errno in (errno.EACCES, errno.EPERM):
        return "permission denied; check its permissions"
    if exc.errno == errno.ENOTDIR:
        return "a part of the path is a file, not a folder; check the path"
    return (exc.strerror or type(exc).__name__).lower()


def read_bytes(path: str | Path, *, what: str, limit: int = LOG_SIZE_LIMIT,
               error: type[WorkbenchError] = DataError, gunzip: bool = False) -> bytes:
    """The bytes of a regular file within ``limit``; with ``gunzip``, a gzip file (by name or
    magic bytes) is decompressed in a stream that stops at ``limit`` (no gzip bomb)."""
    path = Path(path)
    check_regular_file(path, what=what, limit=limit, error=error)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise error(f"{what} {path} cannot be opened: {_reason(exc)}") from None
    try:
        st = os.fstat(fd)  # the file actually opened, not the one stat()ed before
        if not stat.S_ISREG(st.st_mode):
            raise error(f"{what} {path} is {file_kind(st.st_mode)}, not a regular file")
        with os.fdopen(fd, "rb", closefd=True) as fh:
            fd = -1
            raw = fh.read(limit + 1)
    except OSError as exc:
        raise error(f"{what} {path} cannot be read: {_reason(exc)}") from None
    finally:
        if fd >= 0:
            os.close(fd)
    if len(raw) > limit:
        raise error(f"{what} {path} is over the limit of {_size_text(limit)}; split it")
    if gunzip and (path.suffix == ".gz" or raw[:2] == b"\x1f\x8b") and raw:
        raw = _gunzip(raw, path, what=what, limit=limit, error=error)
    return raw


def _gunzip(raw: bytes, path: Path, *, what: str, limit: int, error) -> bytes:
    out = io.BytesIO()
    try:
        with gzip.GzipFile(fileobj=io.BytesIO(raw)) as gz:
            while chunk := gz.read(1 << 22):
                out.write(chunk)
                if out.tell() > limit:
                    raise error(f"{what} {path} decompresses to more than {_size_text(limit)}, "
                                "the limit; split it into several files")
    except (OSError, EOFError, gzip.BadGzipFile, ValueError) as exc:
        raise error(f"{what} {path} is not a valid gzip file ({type(exc).__name__}); "
                    "re-compress it or give the plain .csv") from None
    return out.getvalue()
