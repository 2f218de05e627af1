"""Report step: render ``report.html`` from the JSON artifacts in the output folder.

The report reads only the artifacts (``provenance.json``, ``identified.json``, ``design.json``,
``checks.json``, ``muscle.json``, ``stages.json``, ``robust.json``, ``export.json``,
``tune.json``), each once, into its typed
object (:func:`reports.artifacts.typed`); it never recomputes. Absent artifacts are said plainly
in the report; when none is there, :class:`sysid.errors.ArtifactError` tells the user what to
run. ``jointlab run`` draws each part's figures ahead, in the worker that made its artifact
(:func:`draw_ahead`: the drive's; :func:`draw_analysis_ahead`: the muscle and bio-inspired
chapters'; :class:`DrawnFigures`), and :func:`render` takes them while the artifact content they
came from is unchanged. May import: :mod:`jointlab.artifacts`, :mod:`reports`, :mod:`sysid`.
"""

from __future__ import annotations

import hashlib
import json
import shlex
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from jointlab.artifacts import read_json, write_text
from reports.artifacts import ARTIFACTS, typed
from reports.html import DRIVE_FIGURE_ARTIFACTS, FIGURE_PARTS, draw_part_figures, render_report
from sysid.errors import ArtifactError
from sysid.serial import plain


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
    return _typed(out, read_json_artifacts(out, names))


@dataclass(frozen=True)
class DrawnFigures:
    """One part's figures drawn ahead (:func:`draw_ahead`, :func:`draw_analysis_ahead`; the
    parts: :data:`reports.html.FIGURE_PARTS`) and the digest of the artifact content they were
    drawn from: :func:`render` uses them only while that content is the same."""

    part: str
    digest: str
    figures: dict


def _canonical(value) -> bytes:
    """JSON content without its layout (key order kept: it is the order things are drawn)."""
    return json.dumps(value, allow_nan=False, separators=(",", ":")).encode()


def _figure_inputs(part: str, raw: dict) -> str:
    """A digest of the artifact content (parsed JSON, ``raw``: name -> object) that ``part``'s
    figures are drawn from: the same however the file is laid out or who wrote it."""
    h = hashlib.sha256()
    for name, key in FIGURE_PARTS[part]:
        piece = raw.get(name)
        if key is not None and isinstance(piece, dict):
            piece = piece.get(key)
        h.update(f"{name}.{key}:".encode())
        h.update(b"(absent)" if piece is None else _canonical(piece))
    return h.hexdigest()


def draw_ahead(out) -> DrawnFigures:
    """The drive sections' figures from the artifacts in ``out``, drawn now (``jointlab run``:
    in the drive worker, while the muscle analyses still run), for :func:`render`."""
    raw = read_json_artifacts(Path(out), DRIVE_FIGURE_ARTIFACTS)
    return DrawnFigures("drive", _figure_inputs("drive", raw), draw_part_figures("drive", raw))


def draw_analysis_ahead(part: str, analysis) -> DrawnFigures:
    """``part``'s figures (``muscle`` or ``bio``) from its half of muscle.json, drawn now in the
    worker that computed ``analysis`` (a MuscleAnalysis or BioAnalysis), for :func:`render`.
    They are drawn from the half as the report will read it back (its JSON form, read into
    its type again), so the page is the same as drawn from the file."""
    piece = json.loads(_canonical(plain(analysis)))
    (name, key), = FIGURE_PARTS[part]
    return DrawnFigures(part, _figure_inputs(part, {name: {key: piece}}),
                        draw_part_figures(part, type(analysis).from_dict(piece)))


def _typed(out: Path, raw: dict) -> dict:
    try:
        return typed(raw)
    except ArtifactError as exc:
        raise ArtifactError(f"{out}/{exc}") from None


def render(project, *, out, progress, drawn: Iterable[DrawnFigures] | None = ()) -> Path:
    """Write ``out/report.html`` atomically from the artifacts in ``out`` (``drawn``: parts'
    figures drawn ahead, each taken only when drawn from the same content as is in ``out``)."""
    out = Path(out)
    raw = read_json_artifacts(out)
    figures = {}
    for ahead in drawn or ():
        if ahead.digest == _figure_inputs(ahead.part, raw):
            figures.update(ahead.figures)
    artifacts = _typed(out, raw)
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
