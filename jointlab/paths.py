"""Output paths checked before any work: a folder (or file) that can be written, that is not a
special file, and that does not overwrite or lie inside one of the run's inputs.

A run that would only fail when it writes its first artifact, minutes in, fails here instead,
with the path and the fix (issue 12). Also where the checkout's bundled inputs are
(:data:`REPO_ROOT`, :data:`DEFAULT_PROJECT`).

May import: :mod:`sysid` (errors, files).
"""

from __future__ import annotations

import errno
import os
import stat
import tempfile
from collections.abc import Iterable
from pathlib import Path

from sysid.errors import ArtifactError
from sysid.files import check_path_text, file_kind

#: the checkout (or installed source tree) this package runs from
REPO_ROOT = Path(__file__).resolve().parents[1]
#: the bundled default project (`jointlab run` without PROJECT)
DEFAULT_PROJECT = REPO_ROOT / "datasets" / "thesis_drive" / "project.toml"

_NAME_MAX = 255
_PATH_MAX = 4096


def _resolved(paths: Iterable[Path]) -> set[Path]:
    out = set()
    for p in paths:
        try:
            out.add(Path(p).resolve())
        except (OSError, RuntimeError):  # a link loop: it cannot be an output target anyway
            continue
    return out


def _check_text(path: Path, what: str) -> None:
    check_path_text(path, what=what, error=ArtifactError)
    text = os.fsencode(str(path))
    if len(text) > _PATH_MAX or any(len(part) > _NAME_MAX for part in text.split(b"/")):
        raise ArtifactError(f"{what} {str(path)[:80]}...: the path or one of its names is too "
                            f"long (limits {_NAME_MAX} bytes a name, {_PATH_MAX} a path)")


def _stat(path: Path, what: str) -> os.stat_result | None:
    """stat following links; None when nothing is there."""
    try:
        return os.stat(path)
    except FileNotFoundError:
        if os.path.lexists(path):
            raise ArtifactError(f"{what} {path} is a dangling symbolic link; remove it or "
                                "choose another path") from None
        return None
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise ArtifactError(f"{what} {path} is a symbolic link loop; remove it or choose "
                                "another path") from None
        if exc.errno == errno.ENOTDIR:
            raise ArtifactError(f"{what} {path}: a part of the path is a file, not a folder; "
                                "choose another path") from None
        raise ArtifactError(f"{what} {path} cannot be examined ({exc.strerror})") from None


def _existing_ancestor(path: Path, what: str) -> Path:
    """The nearest existing folder above ``path``; a file on the way is an error."""
    for parent in Path(path).absolute().parents:
        st = _stat(parent, what)
        if st is None:
            continue
        if not stat.S_ISDIR(st.st_mode):
            raise ArtifactError(f"{what} {path}: {parent} is {file_kind(st.st_mode)}, not a "
                                "folder; choose a path in a folder")
        return parent
    raise ArtifactError(f"{what} {path}: no existing folder above it")  # pragma: no cover


def _probe_writable(folder: Path, what: str, path: Path) -> None:
    """Create and remove a file in ``folder``: the only test that also holds for root, read-only
    mounts and ACLs."""
    try:
        with tempfile.TemporaryFile(dir=folder, prefix=".jointlab-probe-"):
            pass
    except OSError as exc:
        raise ArtifactError(f"{what} {path}: cannot write in {folder} ({exc.strerror}); "
                            "choose a writable path") from None


def _not_an_input(target: Path, inputs: set[Path], what: str, shown: Path) -> None:
    try:
        real = target.resolve()
    except (OSError, RuntimeError):
        return
    for inp in inputs:
        if real == inp:
            raise ArtifactError(f"{what} {shown} is an input of this run ({inp}); writing "
                                "there would overwrite it: choose another path")
        if inp in real.parents:
            raise ArtifactError(f"{what} {shown} lies inside the input file {inp}; choose "
                                "another path")


def check_output_dir(out: Path, *, inputs: Iterable[Path] = (),
                     artifacts: Iterable[str] = ()) -> None:
    """``out`` can be a writable output folder whose ``artifacts`` overwrite no input."""
    what = "output folder (--out)"
    out = Path(out)
    _check_text(out, what)
    ins = _resolved(inputs)
    _not_an_input(out, ins, what, out)
    st = _stat(out, what)
    if st is None:
        folder = _existing_ancestor(out, what)
    else:
        if not stat.S_ISDIR(st.st_mode):
            raise ArtifactError(f"{what} {out} is {file_kind(st.st_mode)}, not a folder; "
                                "give a folder (it is created when missing)")
        folder = out
        for name in artifacts:
            target = out / name
            tst = _stat(target, f"{what}: {name}")
            if tst is not None and not stat.S_ISREG(tst.st_mode):
                raise ArtifactError(f"{what}: {target} is {file_kind(tst.st_mode)}; the run "
                                    f"writes its {name} there: remove it or choose another "
                                    "--out")
            _not_an_input(target, ins, what, target)
    _probe_writable(folder, what, out)
    if folder == out:  # the transaction's temporary folder lives next to out
        _probe_writable(_existing_ancestor(out, what), what, out)


def same_file(a: Path, b: Path) -> bool:
    """``a`` and ``b`` name one file: equal once ``..`` and symbolic links are resolved, or
    (when both exist) the same inode, e.g. two hard links."""
    try:
        if Path(os.path.realpath(a)) == Path(os.path.realpath(b)):
            return True
        return os.path.samefile(a, b)
    except (OSError, ValueError):
        return False


def check_output_file(path: Path, *, what: str, inputs: Iterable[Path] = ()) -> None:
    """``path`` can be written as a regular file (``--junit``, ``--json``)."""
    path = Path(path)
    _check_text(path, what)
    _not_an_input(path, _resolved(inputs), what, path)
    st = _stat(path, what)
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise ArtifactError(f"{what} {path} is {file_kind(st.st_mode)}, not a regular file; "
                            "give a file path")
    _probe_writable(_existing_ancestor(path, what), what, path)
