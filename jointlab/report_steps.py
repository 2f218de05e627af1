"""Report step: render ``report.html`` from the JSON artifacts in the output folder.

The report reads only the artifacts (``provenance.json``, ``identified.json``, ``design.json``,
``checks.json``, ``muscle.json``, ``stages.json``, ``robust.json``, ``export.json``,
``tune.json``), each once, into its typed
object (:func:`reports.artifacts.typed`); it never recomputes. Absent artifacts are said plainly
in the report; when none is there, :class:`sysid.errors.ArtifactError` tells the user what to
run. ``jointlab run`` draws the drive's figures ahead, in the drive worker
(:func:`draw_ahead`, :class:`DrawnFigures`), and :func:`render` takes them while their artifact
files are unchanged. May import: :mod:`jointlab.artifacts`, :mod:`reports`, :mod:`sysid`.
"""

from __future__ import annotations

import hashlib
import shlex
import sys
from dataclasses import dataclass
from pathlib import Path

from jointlab.artifacts import read_json, write_text
from reports.artifacts import ARTIFACTS, typed
from reports.html import DRIVE_FIGURE_ARTIFACTS, draw_drive_figures, render_report
from sysid.errors import ArtifactError


def read_json_artifacts(out: Path, names=ARTIFACTS) -> dict[str, dict]:
    """The artifacts (of ``names``) present in ``out`` as parsed JSON (name → object);
    unreadable ones raise."""
    found = {}
    for name in names:
        path = out / f"{name}.json"
        if path.is_file():
            data = read_json(path, what=f"artifact {name}.json")
            if not isinstance(data, dict):
                raise ArtifactError(f"artifact {path} holds a JSON {type(data).__name__}, "
                                    "expected an object; regenerate it")
            found[name] = data
    return found


def read_artifacts(out: Path, names=ARTIFACTS) -> dict:
    """The artifacts (of ``names``) present in ``out``, each read once into its typed object
    (name → object)."""
    raw = read_json_artifacts(out, names)
    try:
        return typed(raw)
    except ArtifactError as exc:
        raise ArtifactError(f"{out}/{exc}") from None


@dataclass(frozen=True)
class DrawnFigures:
    """The drive's figures drawn ahead (:func:`draw_ahead`) and the digest of the artifact
    files they were drawn from: :func:`render` uses them only while those files are the same."""

    digest: str
    figures: dict


def _figure_inputs(out: Path) -> str:
    """A digest of the bytes of the artifacts the drive's figures are drawn from."""
    h = hashlib.sha256()
    for name in DRIVE_FIGURE_ARTIFACTS:
        path = out / f"{name}.json"
        h.update(f"{name}:".encode())
        h.update(path.read_bytes() if path.is_file() else b"(absent)")
    return h.hexdigest()


def draw_ahead(out) -> DrawnFigures:
    """The drive sections' figures from the artifacts in ``out``, drawn now (``jointlab run``:
    in the drive worker, while the muscle analyses still run), for :func:`render`."""
    out = Path(out)
    digest = _figure_inputs(out)
    return DrawnFigures(digest, draw_drive_figures(read_artifacts(out, DRIVE_FIGURE_ARTIFACTS)))


def render(project, *, out, progress, drawn: DrawnFigures | None = None) -> Path:
    """Write ``out/report.html`` atomically from the artifacts in ``out`` (``drawn``: figures
    :func:`draw_ahead` drew from the same files, else ignored)."""
    out = Path(out)
    figures = drawn.figures if drawn is not None and drawn.digest == _figure_inputs(out) \
        else None
    artifacts = read_artifacts(out)
    if not artifacts:
        raise ArtifactError(f"no artifacts in {out} (looked for "
                            f"{', '.join(n + '.json' for n in ARTIFACTS)}); run jointlab "
                            "identify/design first (or jointlab run)")
    progress(f"report: {', '.join(artifacts)} from {out}")
    command = " ".join(shlex.quote(a) for a in sys.argv) if sys.argv and sys.argv[0] else \
        "jointlab report"
    title = getattr(project, "name", None)
    html = render_report(artifacts, command=command, title=title, drawn=figures)
    return write_text(out / "report.html", html)
