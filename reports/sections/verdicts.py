"""The verdict table: every spec and check, pass/fail, required and achieved with units.

Rows come from ``checks.json`` (``checks: [{loop, name, required, achieved, pass, unit,
kind}]``); without it, from the ``specs`` of every loop in ``design.json``.
"""

from __future__ import annotations

from reports.sections import Section, cell, fmt, note, status_cell, table

_KIND = {"max": "≤ ", "min": "≥ ", "equal": "= ", "range": ""}


def required_text(req, kind, unit) -> str:
    """``≤ 0.2 s``, ``≥ 45 deg``, ``[0, 1] rad`` …"""
    if isinstance(req, list | tuple) and len(req) == 2 and kind in (None, "range"):
        text = f"[{fmt(req[0])}, {fmt(req[1])}]"
    elif isinstance(req, dict) and {"min", "max"} <= req.keys():
        text = f"[{fmt(req['min'])}, {fmt(req['max'])}]"
    else:
        text = _KIND.get(kind or "", "") + fmt(req)
    return f"{text} {unit}".strip() if unit and unit != "1" else text


def achieved_text(value, unit) -> str:
    text = fmt(value)
    return f"{text} {unit}".strip() if unit and unit != "1" and value is not None else text


def rows_from(artifacts: dict) -> tuple[list[dict], str]:
    checks = artifacts.get("checks")
    if isinstance(checks, dict) and isinstance(checks.get("checks"), list):
        return [c for c in checks["checks"] if isinstance(c, dict)], "checks.json"
    design = artifacts.get("design")
    rows = []
    if isinstance(design, dict):
        for loop, data in design.items():
            if isinstance(data, dict) and isinstance(data.get("specs"), list):
                rows += [dict(s, loop=s.get("loop", loop)) for s in data["specs"]
                         if isinstance(s, dict)]
    return rows, "design.json"


def implausible(artifacts: dict) -> list[str]:
    """'experiment (model): why' for every identified experiment whose selected fit is marked
    ``plausible: false`` (sysid.results.plausibility)."""
    out = []
    ident = artifacts.get("identified")  # an IdentifiedArtifact (read_artifacts)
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
    checks = artifacts.get("checks")
    if isinstance(checks, dict) and isinstance(checks.get("gain_sources"), dict):
        sec.blocks.append(note("Gains checked: " + "; ".join(
            f"{loop}: {src}" for loop, src in checks["gain_sources"].items()) + ".", "info"))
    rows, source = rows_from(artifacts)
    if not rows:
        sec.available = False
        sec.blocks.append(note("No spec checks are available: neither checks.json nor loop specs "
                               "in design.json were found. Run `jointlab check PROJECT` (or "
                               "`jointlab run`) to produce them.", "warning"))
        return sec
    n_fail = sum(1 for r in rows if r.get("pass") is False)
    n_na = sum(1 for r in rows if r.get("pass") not in (True, False))
    summary = (f"{len(rows) - n_fail - n_na} of {len(rows)} checks passed"
               + (f", {n_fail} FAILED" if n_fail else "")
               + (f", {n_na} without a verdict" if n_na else "") + f" (from {source}).")
    sec.blocks.append({"type": "summary", "text": summary,
                       "level": "fail" if n_fail else "pass"})
    body = []
    with_source = any(r.get("source") for r in rows)
    for r in rows:
        unit = r.get("unit") or ""
        body.append([status_cell(r.get("pass")), fmt(r.get("loop", ""))]
                    + ([fmt(r.get("source") or "")] if with_source else [])
                    + [fmt(r.get("name", "")),
                       cell(required_text(r.get("required"), r.get("kind"), unit), "num"),
                       cell(achieved_text(r.get("achieved"), unit), "num"),
                       fmt(r.get("note", "")) if r.get("note") else ""])
    tab = table(["result", "loop"] + (["gains"] if with_source else [])
                + ["check", "required", "achieved", "note"], body,
                "Every spec and check, with required and achieved values"
                + (" (gains: the firmware's, from the project file, or designed)"
                   if with_source else "") + ".")
    tab["id"] = "verdict-table"
    sec.blocks.append(tab)
    return sec
