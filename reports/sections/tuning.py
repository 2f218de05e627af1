"""The "Tuning" section: what ``jointlab tune`` found (tune.json) — the objective and the
loop's check rows before and after, the constraints active at the optimum, the solver, the
tuned filters with their coefficients, and the figures: Bode, Nyquist and step of the
project's and the tuned loop, and the scenario envelope (the ``--robust`` scenarios and the
measured FRFs with their discs).

Draws a :class:`design.drive.tune_artifact.TuneArtifact` (read once by :mod:`reports.artifacts`),
or says how to make one; optional like the Firmware section (its absence is not listed as
missing). May import :mod:`design.drive.tune_artifact`, :mod:`reports.figures.tuning` and
:mod:`reports.sections`.
"""

from __future__ import annotations

from design.drive.tune_artifact import TuneArtifact, TuneRow
from reports.figures.tuning import (
    StepPlot,
    draw_tune_bode,
    draw_tune_envelope,
    draw_tune_nyquist,
    draw_tune_step,
)
from reports.sections import Section, cell, details, fmt, items, note, status_cell, table

#: how a user gets this section (also in docs/tuning.md)
HOW = ("`jointlab tune PROJECT --loop speed --out OUT` into the run's own folder OUT (it reads "
       "OUT/identified.json and adds tuned.toml and tune.json beside the run's artifacts), "
       "then `jointlab report PROJECT --out OUT` (docs/tuning.md)")


def _key(r: TuneRow) -> tuple[str, str | None]:
    return r.name, r.experiment


def _value(r: TuneRow | None, unit: str) -> str:
    if r is None:
        return "—"
    if isinstance(r.achieved, bool):
        return "yes" if r.achieved else "no"
    return fmt(r.achieved) + (f" {unit}" if unit not in ("", "1") else "")


def _rows_table(data: TuneArtifact) -> dict:
    before = {_key(r): r for r in data.constraints_before}
    rows = []
    for r in data.constraints_after:
        b = before.get(_key(r))
        req = r.required if not isinstance(r.required, bool) else None
        name = r.name + (f" [{r.experiment}]" if r.experiment else "")
        rows.append([name, cell(fmt(req) if req is not None else "stable", "num"),
                     cell(_value(b, r.unit), "num"), status_cell(b.passed if b else None),
                     cell(_value(r, r.unit), "num"), status_cell(r.passed)])
    return table(["constraint (check row)", "required", "project", "", "tuned", ""], rows,
                 f"The {data.loop} loop's check rows with the project's and the tuned gains "
                 "(measured rows: on the FRF of that experiment)")


def _objective_text(data: TuneArtifact) -> str:
    """The objective as the page names it, with its unit (tune.json's objective_unit)."""
    sense = "minimised" if data.objective == "iae" else "maximised"
    unit = f" [{data.objective_unit}]" if data.objective_unit else ""
    return f"{data.objective} ({sense}){unit}"


def _bound(data: TuneArtifact) -> str:
    """The max|S| bound as the page says it (the position loop has none)."""
    ms = data.modulus_margin_max
    return "" if ms is None else f"max|S| ≤ {fmt(ms)}"


def _pd_table(data: TuneArtifact) -> dict:
    """The position PD's gains: k_p (the stiffness objective) and d_p."""
    p, s, g = data.project_gains, data.start, data.gains
    change = (data.objective_after / data.objective_before - 1) if data.objective_before else None
    after = fmt(data.objective_after) + ("" if change is None else f" ({change:+.1%})")
    rows = [["d_p [N·m·s/rad]", cell(fmt(p.d_p), "num"), cell(fmt(s.d_p), "num"),
             cell(fmt(g.d_p), "num")]]
    if data.objective == "stiffness":
        rows.insert(0, [f"k_p, {_objective_text(data)}", cell(fmt(data.objective_before), "num"),
                        cell(fmt(s.k_p), "num"), cell(after, "num")])
    else:
        rows.insert(0, ["k_p [N·m/rad]", cell(fmt(p.k_p), "num"), cell(fmt(s.k_p), "num"),
                        cell(fmt(g.k_p), "num")])
        rows.append([_objective_text(data), cell(fmt(data.objective_before), "num"),
                     cell("", "num"), cell(after, "num")])
    return table(["", "project", "start", "tuned"], rows,
                 "Gains of the position PD (eq. 5.12)")


def _gains_table(data: TuneArtifact) -> dict:
    if data.loop == "position":
        return _pd_table(data)
    p, s, g = data.project_gains, data.start, data.gains
    change = (data.objective_after / data.objective_before - 1) if data.objective_before else None
    after = fmt(data.objective_after) + ("" if change is None else f" ({change:+.1%})")
    rows = [["k", cell(fmt(p.k), "num"), cell(fmt(s.k), "num"), cell(fmt(g.k), "num")]]
    if data.objective == "integral_gain":   # the objective is the gain i itself
        rows.append([f"i, {_objective_text(data)}", cell(fmt(data.objective_before), "num"),
                     cell(fmt(s.i), "num"), cell(after, "num")])
    else:
        rows.append(["i", cell(fmt(p.i), "num"), cell(fmt(s.i), "num"), cell(fmt(g.i), "num")])
        rows.append([_objective_text(data), cell(fmt(data.objective_before), "num"),
                     cell("", "num"), cell(after, "num")])
    rows.append(["PI zero i/k [rad/s]", cell(fmt(p.zero_rad_s), "num"),
                 cell(fmt(s.zero_rad_s), "num"), cell(fmt(g.zero_rad_s), "num")])
    return table(["", "project", "start (thesis-style design)", "tuned"], rows,
                 f"Gains of the {data.loop} PI ({_bound(data)})")


def section(artifacts: dict, b) -> Section:
    data: TuneArtifact | None = artifacts.get("tune")
    s = Section(id="tuning", title="Tuning", optional=True)
    if data is None:
        s.available = False
        s.blocks.append(note(f"Not tuned: {HOW}."))
        return s
    s.blocks.append(note(
        f"jointlab tune --loop {data.loop}: {_objective_text(data)} from "
        f"{fmt(data.objective_before)} (the project's gains) to {fmt(data.objective_after)} "
        f"under the loop's specs" + (f" and {_bound(data)}" if _bound(data) else "")
        + ", verified with check's own verdicts"
        + ("" if data.robust is None else (
            f", and with check --worst-case ({data.robust.gate_rounds} round(s) of its search, "
            f"{data.robust.worst_case_drives} worst-case drive(s) added as scenarios)"))
        + f"; paste tuned.toml into [design.{data.loop}] to use it."))
    s.blocks.append(_gains_table(data))
    s.blocks.append(items(data.active or ["none: no constraint is at its bound (the gains "
                                          "are limited by the bisection's step)"],
                          "Active constraints at the optimum"))
    s.blocks.append(_rows_table(data))
    if data.filters:
        s.blocks.append(table(["filter", "b (z⁰, z⁻¹, …)", "a"], [
            [f.label, cell(fmt(list(f.b), 10), "num"), cell(fmt(list(f.a), 10), "num")]
            for f in data.filters],
            "Filters of the tuned loop (scipy.signal's order, a[0] = 1; tuned.toml holds them)"))
    sv = data.solver
    s.blocks.append(details("Solver", [table(["", ""], [
        ["solver", sv.name], ["status", sv.status], ["iterations", str(sv.iterations)],
        ["exchange rounds", str(sv.rounds)], ["CPU time [s]", fmt(sv.cpu_s, 3)]], "")]))
    c = data.curves
    if c is None:
        s.blocks.append(note(
            "The loop figures are drawn for the speed loop; this tune.json stores no curves."
            if data.loop != "speed" else
            "This tune.json stores no curves (written by an older jointlab): run jointlab "
            "tune again to draw the loops.", "warning" if data.loop == "speed" else "info"))
        return s
    s.blocks.append(b.figure(draw_tune_bode, c, caption=(
        f"Open loop of the {data.loop} PI with the project's and the tuned gains, as check "
        "builds it (filters, computation delay, ZOH plant, speed estimate): discrete solid, "
        "continuous dashed; dots: the measured loop with the tuned controller"),
        nrows=2, size=(6.4, 4.6), sharex=True))
    s.blocks.append({"type": "figures", "blocks": [
        b.figure(draw_tune_nyquist, c, caption=(
            "Nyquist plot near −1 of the discrete loops; inside the dashed disc |S| exceeds "
            "the bound"), size=(4.2, 4.0)),
        b.figure(draw_tune_step, StepPlot(c, *_step_box(data)), caption=(
            "Closed-loop speed step, discrete (held) and continuous (dashed), in the spec box"),
            size=(4.6, 4.0))]})
    if not c.scenarios:
        s.blocks.append(note("Tuned without --robust: no scenarios in the envelope (jointlab "
                             "tune --robust adds the box faces of the robust gate)."))
    band = next((x for x in c.scenarios if x.label == "tuned"), None)
    s.blocks.append(b.figure(draw_tune_envelope, c, caption=(
        "Scenario envelope of the tuned loop: |S| on the model"
        + (f", its band over {band.count} --robust scenarios (drives of the robust box; "
           f"their largest |S| {fmt(max(band.s_max))}, bound {fmt(c.modulus_margin_max)})"
           if band is not None and band.s_max else "")
        + (", and the largest |S| over each measured line's disc" if c.measured else "")
        + "; right, the same on the Nyquist plane"), ncols=2, size=(8.4, 4.4)))
    return s


def _step_box(data: TuneArtifact) -> tuple[float | None, float | None]:
    """The overshoot and settling-time limits of the loop's check rows."""
    out: dict[str, float] = {}
    for r in data.constraints_after:
        if isinstance(r.required, float) and not isinstance(r.required, bool):
            for spec in ("overshoot", "settling_time"):
                if r.name.startswith(spec + " ") and not r.experiment:
                    out[spec] = r.required
    return out.get("overshoot"), out.get("settling_time")
