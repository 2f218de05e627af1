"""Report step: render ``report.html`` from the JSON artifacts in the output folder.

The report reads only the artifacts (``provenance.json``, ``identified.json``, ``design.json``,
``checks.json``, ``muscle.json``, ``stages.json``, ``robust.json``, ``export.json``,
``tune.json``), each once, into its typed
object (:func:`reports.artifacts.typed`); it never recomputes. Absent artifacts are said plainly
in the report; when none is there, :class:`sysid.errors.ArtifactError` tells the user what to
run. May import: :mod:`jointlab.artifacts`, :mod:`reports`, :mod:`sysid`.
"""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

from jointlab.artifacts import read_json, write_text
from reports.artifacts import ARTIFACTS, typed
from reports.html import render_report
from sysid.errors import ArtifactError


def read_json_artifacts(out: Path) -> dict[str, dict]:
    """The artifacts present in ``out`` as parsed JSON (name → object); unreadable ones raise."""
    found = {}
    for name in ARTIFACTS:
        path = out / f"{name}.json"
        if path.is_file():
            data = read_json(path, what=f"artifact {name}.json")
            if not isinstance(data, dict):
                raise ArtifactError(f"artifact {path} holds a JSON {type(data).__name__}, "
                                    "expected an object; regenerate it")
            found[name] = data
    return found


def read_artifacts(out: Path) -> dict:
    """The artifacts present in ``out``, each read once into its typed object (name → object)."""
    raw = read_json_artifacts(out)
    try:
        return typed(raw)
    except ArtifactError as exc:
        raise ArtifactError(f"{out}/{exc}") from None


def render(project, *, out, progress) -> Path:
    """Write ``out/report.html`` atomically from the artifacts in ``out``."""
    out = Path(out)
    artifacts = read_artifacts(out)
    if not artifacts:
        raise ArtifactError(f"no artifacts in {out} (looked for "
                            f"{', '.join(n + '.json' for n in ARTIFACTS)}); run jointlab "
                            "identify/design first (or jointlab run)")
    progress(f"report: {', '.join(artifacts)} from {out}")
    command = " ".join(shlex.quote(a) for a in sys.argv) if sys.argv and sys.argv[0] else \
        "jointlab report"
    title = getattr(project, "name", None)
    html = render_report(artifacts, command=command, title=title)
    return write_text(out / "report.html", html)
