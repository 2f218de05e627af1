"""The self-contained HTML design report: Jinja2 templates with autoescape, inline SVG figures,
inline CSS with a print stylesheet, no network, no JavaScript.

``artifacts`` maps artifact names to their parsed JSON (any may be missing or None):
``provenance``, ``identified``, ``design``, ``checks``, ``muscle``, ``stages``. The report reads
only these (it never recomputes a result) and says plainly what was not run. ``identified`` is
read once into a :class:`sysid.identified.IdentifiedArtifact` (it may be given as one), which the
sections draw.

Escaping: the Jinja2 environment autoescapes every ``.html`` template; all user strings
(project name and text, experiment, file and column names, model names, notes) reach the
template as plain ``str`` and are escaped. The only :class:`markupsafe.Markup` values are the
SVG strings made by :func:`reports.figures.render_svg` from our own drawing code, whose text
matplotlib's SVG backend escapes itself.
"""

from __future__ import annotations

from collections.abc import Mapping
from datetime import UTC, datetime
from pathlib import PurePath

from jinja2 import Environment, PackageLoader, StrictUndefined, select_autoescape

from reports.sections import Builder, report_workers
from reports.sections import design as design_section
from reports.sections import footer as footer_section
from reports.sections import identification as identification_section
from reports.sections import muscle as muscle_section
from reports.sections import provenance as provenance_section
from reports.sections import robust as robust_section
from reports.sections import stages as stages_section
from reports.sections import verdicts as verdicts_section

ARTIFACTS = ("provenance", "identified", "design", "checks", "muscle", "stages", "robust")


def environment() -> Environment:
    """The report's Jinja2 environment: autoescape for .html templates (CSS included raw)."""
    return Environment(
        loader=PackageLoader("reports", "templates"),
        autoescape=select_autoescape(enabled_extensions=("html", "htm", "xml"),
                                     disabled_extensions=("css",), default_for_string=True,
                                     default=True),
        undefined=StrictUndefined, trim_blocks=True, lstrip_blocks=True,
        keep_trailing_newline=True)


def project_name(artifacts: dict) -> str:
    checks = artifacts.get("checks")
    if isinstance(checks, dict) and checks.get("project"):
        return str(checks["project"])
    prov = artifacts.get("provenance")
    if isinstance(prov, dict) and prov.get("project"):
        return PurePath(str(prov["project"])).parent.name or str(prov["project"])
    return "jointlab project"


def typed_identified(artifacts: dict) -> tuple[dict, str | None]:
    """``artifacts`` with ``identified`` read into an :class:`IdentifiedArtifact` (once, here),
    and why it could not be read (then ``identified`` is None)."""
    from sysid.errors import ArtifactError
    from sysid.identified import IdentifiedArtifact

    ident = artifacts.get("identified")
    if not isinstance(ident, Mapping):
        return artifacts, None
    try:
        return dict(artifacts, identified=IdentifiedArtifact.from_dict(ident)), None
    except ArtifactError as exc:
        return dict(artifacts, identified=None), str(exc)


def render_report(artifacts: dict, *, command: str, title: str | None = None,
                  rendered_at: str | None = None, workers: int | None = None) -> str:
    """The report as one HTML string.

    ``command`` is the command line shown in the reproducibility footer; ``title`` defaults to
    the project name found in the artifacts; ``rendered_at`` (ISO date) defaults to now — pass
    it to make the output byte-for-byte reproducible. ``workers``: processes drawing the
    figures (default :func:`reports.sections.report_workers`); the output does not depend on it.
    """
    unknown = sorted(set(artifacts) - set(ARTIFACTS))
    if unknown:
        raise ValueError(f"unknown artifact names {unknown}; known: {', '.join(ARTIFACTS)}")
    rendered_at = rendered_at or datetime.now(UTC).isoformat(timespec="seconds")
    artifacts, unreadable = typed_identified(artifacts)
    b = Builder()
    sections = [
        stages_section.section(artifacts),
        verdicts_section.section(artifacts),
        provenance_section.section(artifacts),
        identification_section.section(artifacts, b, unreadable=unreadable),
        design_section.section(artifacts, b),
        robust_section.section(artifacts, b),
        muscle_section.section(artifacts, b),
    ]
    b.render(workers=report_workers() if workers is None else workers)
    stages_section.mark_skipped(sections, artifacts)
    name = title or project_name(artifacts)
    not_run = [s.title for s in sections if not s.available]
    return environment().get_template("report.html").render(
        title=name, sections=sections, not_run=not_run,
        footer=footer_section.footer(artifacts, command=command, rendered_at=rendered_at),
        problems=b.problems, n_figures=b.n_figures)
