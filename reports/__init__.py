"""The design report: figures (matplotlib, only here) and one self-contained HTML file.

* :func:`reports.html.render_report` — the report from the JSON artifacts (never recomputes).
* :mod:`reports.figures` — ``draw_<thing>(ax, data)`` functions and :func:`render_svg`.
* :mod:`reports.sections` — one module per section, artifact → blocks.

May import: :mod:`reports.html` (lazily). The package imports :mod:`sysid` and :mod:`design`,
never :mod:`jointlab`.
"""

from __future__ import annotations

__all__ = ["render_report"]


def render_report(artifacts: dict, *, command: str, title: str | None = None,
                  rendered_at: str | None = None) -> str:
    """See :func:`reports.html.render_report`."""
    from reports.html import render_report as _render

    return _render(artifacts, command=command, title=title, rendered_at=rendered_at)
