"""The self-contained HTML design report: Jinja2 templates with autoescape, inline SVG figures,
inline CSS with a print stylesheet, no network, no JavaScript.

``artifacts`` maps artifact names to their parsed JSON or to the objects read from it (any may be
missing or None): ``provenance``, ``identified``, ``design``, ``checks``, ``muscle``, ``stages``,
``robust``. :func:`reports.artifacts.typed` reads each once into its type; the sections draw the
objects. The report reads only these (it never recomputes a result) and says plainly what was
not run.

Escaping: the Jinja2 environment autoescapes every ``.html`` template; all user strings
(project name and text, experiment, file and column names, model names, notes) reach the
template as plain ``str`` and are escaped. The only :class:`markupsafe.Markup` values are the
SVG strings made by :func:`reports.figures.render_svg` from our own drawing code, whose text
matplotlib's SVG backend escapes itself.

May import: :mod:`reports.artifacts`, :mod:`reports.sections` (every section), Jinja2.
"""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import PurePath

from jinja2 import Environment, PackageLoader, StrictUndefined, select_autoescape

from reports.artifacts import ARTIFACTS, typed
from reports.sections import Builder, report_workers
from reports.sections import design as design_section
from reports.sections import firmware as firmware_section
from reports.sections import footer as footer_section
from reports.sections import frequency_response as frequency_response_section
from reports.sections import identification as identification_section
from reports.sections import muscle as muscle_section
from reports.sections import provenance as provenance_section
from reports.sections import robust as robust_section
from reports.sections import stages as stages_section
from reports.sections import tuning as tuning_section
from reports.sections import verdicts as verdicts_section

__all__ = ["ARTIFACTS", "DRIVE_FIGURE_ARTIFACTS", "FIGURE_PARTS", "draw_part_figures",
           "environment",
           "project_name", "render_report"]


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
    if checks is not None and checks.project:
        return checks.project
    prov = artifacts.get("provenance")
    if prov is not None and prov.project:
        return PurePath(prov.project).parent.name or prov.project
    return "jointlab project"


#: the artifacts that the drive's figures are drawn from
DRIVE_FIGURE_ARTIFACTS = ("identified", "design", "robust", "export")

#: the parts of the page whose figures can be drawn ahead (:func:`draw_part_figures`), each
#: from the pieces of the artifacts named here ((artifact, key in it or None for all of it)):
#: the drive sections, the muscle chapter (Figs. 2.x, 3.11) and the bio-inspired one (Figs.
#: 3.x-5.x), by the workers of ``jointlab run`` that computed them
FIGURE_PARTS = {"drive": tuple((name, None) for name in DRIVE_FIGURE_ARTIFACTS),
                "muscle": (("muscle", "muscle"),),
                "bio": (("muscle", "bio"),)}


def _drive_sections(artifacts: dict, b: Builder) -> list:
    """The sections with the drive's figures, in the page's order."""
    with b.part("drive"):
        return [identification_section.section(artifacts, b),
                design_section.section(artifacts, b),
                frequency_response_section.section(artifacts, b),
                robust_section.section(artifacts, b),
                firmware_section.section(artifacts, b)]


def _drive_figures(artifacts: dict, b: Builder) -> None:
    _drive_sections(typed({k: v for k, v in artifacts.items() if k in DRIVE_FIGURE_ARTIFACTS}),
                    b)


#: what each part's figures are made from: the typed artifacts (drive), the MuscleAnalysis
#: (muscle), the BioAnalysis (bio)
_PART_FIGURES = {"drive": _drive_figures, "muscle": muscle_section.muscle_figures,
                 "bio": muscle_section.bio_figures}


def draw_part_figures(part: str, data, *, workers: int = 1) -> dict:
    """The figures of one part of the page (:data:`FIGURE_PARTS`), drawn now from ``data`` (the
    artifacts for ``drive``, of which only :data:`DRIVE_FIGURE_ARTIFACTS` are read; the
    MuscleAnalysis for ``muscle``, the BioAnalysis for ``bio``): ``jointlab run`` draws them
    in the worker that computed them, while the others still run, and hands them to
    :func:`render_report` (``drawn``), which then draws only the rest. Opaque to the caller:
    the figure's key in its part -> (what the figure is, its SVG or why it is missing)."""
    b = Builder()
    _PART_FIGURES[part](data, b)  # each opens its part of the page (Builder.part)
    return b.draw_pending(workers=workers)


def render_report(artifacts: dict, *, command: str, title: str | None = None,
                  rendered_at: str | None = None, workers: int | None = None,
                  drawn: dict | None = None) -> str:
    """The report as one HTML string.

    ``command`` is the command line shown in the reproducibility footer; ``title`` defaults to
    the project name found in the artifacts; ``rendered_at`` (ISO date) defaults to now — pass
    it to make the output byte-for-byte reproducible. ``workers``: processes drawing the
    figures (default :func:`reports.sections.report_workers`); the output does not depend on it.
    ``drawn``: figures that :func:`draw_part_figures` drew from the same artifacts (the
    caller vouches for that: same content); a figure is taken from it only when its key in
    its part, caption, drawer and size match.
    """
    artifacts = typed(artifacts)
    rendered_at = rendered_at or datetime.now(UTC).isoformat(timespec="seconds")
    b = Builder(drawn)
    sections = [
        stages_section.section(artifacts.get("stages"), artifacts.get("identified")),
        verdicts_section.section(artifacts),
        provenance_section.section(artifacts.get("provenance")),
        *_drive_sections(artifacts, b),
        tuning_section.section(artifacts, b),
        muscle_section.section(artifacts, b),
    ]
    b.render(workers=report_workers() if workers is None else workers)
    stages_section.mark_skipped(sections, artifacts.get("stages"))
    name = title or project_name(artifacts)
    not_run = [s.title for s in sections if not s.available and not s.optional]
    return environment().get_template("report.html").render(
        title=name, sections=sections, not_run=not_run,
        footer=footer_section.footer(artifacts.get("provenance"), present=artifacts,
                                     command=command, rendered_at=rendered_at),
        problems=b.problems, n_figures=b.n_figures)
