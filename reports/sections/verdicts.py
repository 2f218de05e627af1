"""The verdict table: every spec and check, pass/fail, required and achieved with units.

Rows are the :class:`design.drive.artifacts.CheckRow` objects of checks.json; without it, the specs
of every loop of design.json. May import :mod:`design.drive.artifacts` and :mod:`reports.sections`.
"""

from __future__ import annotations

from design.drive.artifacts import CheckRow, ChecksArtifact, DesignArtifact
from reports.sections import Section, cell, fmt, note, status_cell, table

_KIND = {"max": "≤ ", "min": "≥ ", "equal": "= ", "range": ""}


def required_text(req, kind, unit) -> str:
    """``≤ 0.2 s``, ``≥ 45 deg``, ``[0, 1] rad`` …"""
    if isinstance(req, tuple) and len(req) == 2 and kind == "range":
        text = f"[{fmt(req[0])}, {fmt(req[1])}]"
    else:
        text = _KIND.get(kind or "", "") + fmt(req)
    return f"{text} {unit}".strip() if unit and unit != "1" else text


def achieved_text(value, unit) -> str:
    text = fmt(value)
    return f"{text} {unit}".strip() if unit and unit != "1" and value is not None else text


def rows_from(artifacts: dict) -> tuple[list[CheckRow], str]:
    """The check rows of checks.json, else the spec rows of every loop of design.json (each
    artifact read once into its object)."""
    checks: ChecksArtifact | None = artifacts.get("checks")
    if checks is not None:
        return list(checks.checks), "checks.json"
    design: DesignArtifact | None = artifacts.get("design")
    rows = [] if design is None else [CheckRow.of(name, s, loop.source)
                                      for name, loop in design.loops.items()
                                      for s in loop.specs]
    return rows, "design.json"


def implausible(artifacts: dict) -> list[str]:
    """'experiment (model): why' for every identified experiment whose selected fit is marked
    ``plausible: false`` (sysid.results.plausibility)."""
    out = []
    ident = artifacts.get("identified")  # an IdentifiedArtifact (reports.artifacts.typed)
    for name, experiment in (ident.items() if ident else ()):
        if not experiment.plausible:
            why = "; ".join(experiment.plausibility) or "marked implausible"
            out.append(f"{name} ({experiment.selected.model}): {why}")
    return out


def section(artifacts: dict) -> Section:
    sec = Section("verdicts", "Verdicts")
    bad_fits = implausible(artifacts)
    if bad_fits:  # first thing in the report, in red: the gate does not pass on these
        sec.blocks.append({"type": "summary", "level": "fail",
                           "text": "physically implausible identification — "
                                   + " | ".join(bad_fits)})
    checks: ChecksArtifact | None = artifacts.get("checks")
    if checks is not None and checks.gain_sources:
        sec.blocks.append(note("Gains checked: " + "; ".join(
            f"{loop}: {src}" for loop, src in checks.gain_sources.items()) + ".", "info"))
    rows, source = rows_from(artifacts)
    if not rows:
        sec.available = False
        sec.blocks.append(note("No spec checks are available: neither checks.json nor loop specs "
                               "in design.json were found. Run `jointlab check PROJECT` (or "
                               "`jointlab run`) to produce them.", "warning"))
        return sec
    n_fail = sum(1 for r in rows if not r.passed)
    summary = (f"{len(rows) - n_fail} of {len(rows)} checks passed"
               + (f", {n_fail} FAILED" if n_fail else "") + f" (from {source}).")
    sec.blocks.append({"type": "summary", "text": summary,
                       "level": "fail" if n_fail else "pass"})
    with_source = any(r.source for r in rows)
    body = [[status_cell(r.passed), fmt(r.loop)] + ([fmt(r.source)] if with_source else [])
            + [fmt(r.name), cell(required_text(r.required, r.kind, r.unit), "num"),
               cell(achieved_text(r.achieved, r.unit), "num"), fmt(r.note) if r.note else ""]
            for r in rows]
    tab = table(["result", "loop"] + (["gains"] if with_source else [])
                + ["check", "required", "achieved", "note"], body,
                "Every spec and check, with required and achieved values"
                + (" (gains: the firmware's, from the project file, or designed)"
                   if with_source else "") + ".")
    tab["id"] = "verdict-table"
    sec.blocks.append(tab)
    return sec
