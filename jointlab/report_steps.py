"""Report step: render report.html from the JSON artifacts."""

from __future__ import annotations

from jointlab.pipeline import NotAvailable


def render(project, *, out, progress):
    raise NotAvailable("jointlab report is not available yet: the HTML design report lands "
                       "with the report issue")
