"""Control design: per loop of ``design.json`` gains, verdict, specs, Bode with margins
(Figs. 5.11, 5.13), root locus with the forbidden region (Fig. 5.13), step response against
the spec box (Fig. 5.12(b)), the Routh table and (k_τ, i_τ) stability region (Section 5.3.2),
discrete against continuous, impedance envelopes and the passivity bound (Fig. 5.14)."""

from __future__ import annotations

import math

import numpy as np

from reports.figures import array, num
from reports.figures import control as fig
from reports.figures.generic import draw_plot_spec, is_plot_spec
from reports.sections import (
    Builder,
    Section,
    cell,
    details,
    fmt,
    fmt_complex,
    heading,
    items,
    note,
    status_cell,
    table,
)
from reports.sections.verdicts import achieved_text, required_text

#: thesis figures reproduced for the loops of the reference cascade (Section 5.3)
THESIS_FIGURES = {("speed", "bode"): "Fig. 5.11", ("speed", "step"): "Fig. 5.12(b)",
                  ("torque", "bode"): "Fig. 5.13 (left)",
                  ("torque", "root_locus"): "Fig. 5.13 (right)"}
LOOP_KEYS = ("open_loop", "open_loop_discrete", "verdict", "specs", "gains", "num", "bode",
             "step", "closed_loop_poles")
TOP_LEVEL = ("impedance", "routh", "stability_region", "plots")


def is_loop(value) -> bool:
    return isinstance(value, dict) and any(k in value for k in LOOP_KEYS)


def _split(value) -> tuple[dict | None, dict | None]:
    """``(continuous, discrete)`` of a piece stored either flat (continuous only) or as
    ``{continuous: ..., discrete: ...}`` (design.loops)."""
    if not isinstance(value, dict):
        return None, None
    if "continuous" in value or "discrete" in value:
        c, d = value.get("continuous"), value.get("discrete")
        return (c if isinstance(c, dict) else None), (d if isinstance(d, dict) else None)
    return value, None


def normalise_loop(loop: dict) -> dict:
    """A ``design.json`` loop in the one shape the drawers read.

    Accepts the documented flat shape (``verdict``, ``verdict_discrete``, ``bode``, ``step``,
    ``step_discrete``, ``root_locus``, ``routh``, ``stability_region``) and design.loops'
    shape: ``verdict``/``closed_loop_poles``/``open_loop`` as ``{continuous, discrete}``,
    the curves under ``report`` (``report.bode.{continuous, discrete}.{omega, magnitude_db,
    phase_deg}``, ``report.step.{continuous, discrete, box}``, ``report.root_locus.
    {branches_real, branches_imag, open_loop_poles, open_loop_zeros}``, ``report.routh.
    {table, region}``, ``report.forbidden_real_part``, ``report.fig_5_13``).
    """
    out = dict(loop)
    rep = loop.get("report") if isinstance(loop.get("report"), dict) else {}
    vc, vd = _split(loop.get("verdict"))
    if vc is not None and not isinstance(vc.get("status", vc.get("stable")), str | bool):
        vc = None
    out["verdict"] = vc
    vd = vd if vd is not None else loop.get("verdict_discrete")
    out["verdict_discrete"] = vd if isinstance(vd, dict) else None
    pc, _ = _split(loop.get("closed_loop_poles")) if isinstance(
        loop.get("closed_loop_poles"), dict) else (None, None)
    if isinstance(loop.get("closed_loop_poles"), dict):
        out["closed_loop_poles"] = loop["closed_loop_poles"].get("continuous")
    for key in ("bode", "root_locus", "routh", "stability_region", "cases", "plots"):
        if key not in out and isinstance(rep.get(key), dict | list):
            out[key] = rep[key]
    st = loop.get("step") if isinstance(loop.get("step"), dict) else rep.get("step")
    if isinstance(st, dict):
        out["step"] = st
        if isinstance(st.get("box"), dict):
            out["step_box"] = st["box"]
    routh = out.get("routh")
    if isinstance(routh, dict) and isinstance(routh.get("table"), dict):
        # design.loops: {table: RouthTable, region: StabilityRegion, i_upper_at_k, ...}
        if "stability_region" not in loop and isinstance(routh.get("region"), dict):
            region = dict(routh["region"])
            gains = loop.get("gains") if isinstance(loop.get("gains"), dict) else {}
            if num(gains.get("k")) is not None and num(gains.get("i")) is not None:
                region.setdefault("design", {"k": gains["k"], "i": gains["i"],
                                             "label": f"gains (k = {fmt(gains['k'])}, "
                                                      f"i = {fmt(gains['i'])})"})
            cases = rep.get("fig_5_13") if isinstance(rep.get("fig_5_13"), list) else []
            points = [{"k": c["gains"].get("k"), "i": c["gains"].get("i"),
                       "label": str(c.get("label", "case")),
                       "stable": (c.get("continuous") or {}).get("stable")}
                      for c in cases if isinstance(c, dict) and isinstance(c.get("gains"), dict)
                      and c.get("gains") != gains]
            if points and "points" not in region:
                region["points"] = points
            out["stability_region"] = region
        out["routh"] = routh["table"]
    frp = num(rep.get("forbidden_real_part"))
    if frp is not None and "forbidden_region" not in out:
        out["forbidden_region"] = {"min_decay_rate": -frp}
    return out


def loop_blocks(name: str, loop: dict, b: Builder) -> list[dict]:
    out = [heading(f"{name} loop")]
    view = normalise_loop(loop)
    fw = loop.get("firmware") if isinstance(loop.get("firmware"), dict) else None
    fw_view = normalise_loop(fw) if fw else None
    if name == "position" or ("k_p" in loop and "d_p" in loop and view["verdict"] is None):
        return out + position_blocks(name, loop, fw, b)
    out.append(gains_table(name, loop, fw))
    columns = []
    for label, v in (("designed", view), ("firmware", fw_view)):
        if v is None:
            continue
        if v["verdict"] is not None:
            columns.append((f"{label} continuous" if fw else "continuous", v["verdict"]))
        if v["verdict_discrete"] is not None:
            columns.append((f"{label} discrete" if fw else "discrete", v["verdict_discrete"]))
    if columns:
        out.append(verdict_table(name, columns))
        out += pole_details(name, columns)
        for label, v in columns:
            notes = v.get("notes")
            if isinstance(notes, list) and notes:
                out.append(items(notes, f"Notes on the {name} loop verdict ({label})"))
        odd = consistency(name, view, fw_view)
        if odd:
            out.append(items(odd, f"Inconsistent numbers in the stored {name} loop verdict "
                                  "(shown as stored; to be fixed in the design step)",
                             "warning"))
        rep = loop.get("report") if isinstance(loop.get("report"), dict) else {}
        extra = extra_table(name, rep, (fw or {}).get("report"))
        if extra:
            out.append(extra)
    else:
        out.append(note(f"No verdict is stored for the {name} loop.", "warning"))
    out.append(specs_table(name, loop.get("specs"), (fw or {}).get("specs"),
                           loop.get("passed"), (fw or {}).get("passed")))
    if fw_view is not None:
        view = dict(view, compare=dict(fw_view, label="firmware"))
    out.append(b.figure(fig.draw_bode, view, nrows=2, sharex=True, size=(7.0, 5.0),
                        figure=_fig_no(name, "bode", view.get("bode")),
                        caption=f"Bode diagram of the {name} open loop: designed gains "
                                "(continuous black, discrete red)"
                                + (", firmware gains dashed" if fw_view else "")
                                + "; gain crossovers (dashed verticals) and phase margins "
                                  "(bars) from the stored verdicts"))
    out.append(b.figure(fig.draw_step, view, size=(7.0, 3.4),
                        figure=_fig_no(name, "step", view.get("step")),
                        caption=f"Closed-loop step response of the {name} loop against its "
                                "spec box (shaded: forbidden)"
                                + ("; firmware gains dashed" if fw_view and
                                   fig.step_series(fw_view) else
                                   "; no step response is stored for the firmware gains"
                                   if fw_view else "")))
    rl = view.get("root_locus") if isinstance(view.get("root_locus"), dict) else {}
    pair = bool(rl.get("branches") or rl.get("branches_real"))
    out.append(b.figure(fig.draw_root_locus_pair if pair else fig.draw_root_locus, view,
                        ncols=2 if pair else 1, size=(9.0, 3.9) if pair else (5.8, 4.2),
                        figure=_fig_no(name, "root_locus", view.get("root_locus")),
                        caption=f"Root locus of the {name} loop (continuous, designed gains) "
                                "with the forbidden region shaded"
                                + (" (Re s > −ln(1/band)/t_s from the settling-time spec)"
                                   if view.get("forbidden_region") else "")))
    rep = loop.get("report") if isinstance(loop.get("report"), dict) else {}
    if isinstance(rep.get("fig_5_13"), list):
        out.append(cases_table(name, rep["fig_5_13"]))
    out += piece_blocks(name, view, b)
    return out


def consistency(name: str, view: dict, fw_view: dict | None) -> list[str]:
    """Gain crossovers of a stored verdict where the loop's Bode curve is not at 0 dB (by more
    than 3 dB): the stored curve of the same loop, else — for a discrete crossing at
    ω·dt < 0.1, where the discrete loop approaches the continuous one — the continuous curve.
    Such a crossing (and the numbers derived from it) comes from an inaccurate evaluation in
    the design step, not from the loop."""
    out = []
    for who, v in (("designed", view), ("firmware", fw_view)):
        if not isinstance(v, dict):
            continue
        curves = {("discrete" if "discrete" in c[0] else "continuous"): c
                  for c in fig.bode_curves(v)}
        for part, verdict in (("continuous", v.get("verdict")),
                              ("discrete", v.get("verdict_discrete"))):
            if not isinstance(verdict, dict):
                continue
            dt = num(verdict.get("dt"))
            for gc in verdict.get("gain_crossovers") or []:
                om = num((gc or {}).get("omega_rad_s"))
                if om is None or om <= 0:
                    continue
                ref = curves.get(part)
                against = "the stored Bode magnitude" if isinstance(
                    v.get("bode"), dict | list) else "the Bode magnitude"
                if (ref is None or not len(ref[1]) or not ref[1][0] <= om <= ref[1][-1]) \
                        and part == "discrete" and dt and om * dt < 0.1:
                    ref, against = curves.get("continuous"), "the continuous loop's magnitude"
                if ref is None or not len(ref[1]) or not ref[1][0] <= om <= ref[1][-1]:
                    continue
                mag = float(np.interp(math.log(om), np.log(ref[1]), ref[2]))
                if abs(mag) > 3.0:
                    out.append(f"{who} {part}: the verdict lists a gain crossover at "
                               f"{fmt(om, 3)} rad/s (φ_M {fmt(gc.get('phase_margin_deg'), 3)}°) "
                               f"where {against} is {fmt(mag, 3)} dB")
            bw, wc = num(verdict.get("bandwidth_rad_s")), num(verdict.get(
                "crossover_frequency_rad_s"))
            if bw is not None and wc and bw < 0.01 * wc:
                out.append(f"{who} {part}: the verdict's bandwidth {fmt(bw, 3)} rad/s is "
                           f"far below its crossover {fmt(wc, 3)} rad/s")
    return out


def gains_table(name: str, loop: dict, fw: dict | None) -> dict:
    g = loop.get("gains") if isinstance(loop.get("gains"), dict) else {}
    gf = fw.get("gains") if isinstance(fw, dict) and isinstance(fw.get("gains"), dict) else {}
    keys = list(g) + [k for k in gf if k not in g]
    src = str(loop.get("source") or "designed")
    cols = ["gain", src if src != "designed" else "designed"]
    if gf:
        cols.append("firmware")
    rows = [[k, cell(fmt(g.get(k)), "num")] + ([cell(fmt(gf.get(k)), "num")] if gf else [])
            for k in keys]
    return table(cols, rows, f"Gains of the {name} controller")


def _crossings(d: dict) -> str:
    parts = []
    for gc in d.get("gain_crossovers") or []:
        if isinstance(gc, dict):
            dm = num(gc.get("delay_margin_s"))
            parts.append(f"|L| = 1 at {fmt(gc.get('omega_rad_s'), 3)} rad/s: φ_M "
                         f"{fmt(gc.get('phase_margin_deg'), 3)}°"
                         + (f", delay margin {fmt(dm * 1e3, 3)} ms" if dm is not None else ""))
    for pc in d.get("phase_crossovers") or []:
        if isinstance(pc, dict):
            parts.append(f"∠L = −180° at {fmt(pc.get('omega_rad_s'), 3)} rad/s: "
                         f"{pc.get('kind', '?')} (gain ×{fmt(pc.get('margin'), 3)}, "
                         f"{fmt(pc.get('margin_db'), 3)} dB)")
    return "\n".join(parts) or "none"


def _margin(d: dict, side: str) -> str:
    db, w = d.get(f"gain_margin_{side}_db"), d.get(f"gain_margin_{side}_omega_rad_s")
    txt = fmt(db)
    if num(db) is not None and math.isinf(num(db)):
        return "∞ (none)"
    return f"{txt} dB at {fmt(w, 3)} rad/s" if w is not None else txt


def _poles_summary(d: dict) -> str:
    poles = d.get("closed_loop_poles") or []
    crit = d.get("critical_pole")
    txt = f"{len(poles)} poles" if poles else "—"
    if crit is not None:
        txt += f"; slowest {fmt_complex(crit)}"
    if num(d.get("decay_rate_1_s")) is not None:
        txt += f" (decay {fmt(d['decay_rate_1_s'], 3)} 1/s)"
    return txt


def _step(d: dict, key: str, scale: float = 1.0, unit: str = "") -> str:
    st = d.get("step") if isinstance(d.get("step"), dict) else {}
    v = num(st.get(key))
    return "—" if v is None else f"{fmt(v * scale)}{unit}"


#: the verdict rows: label, function of one LoopVerdict dict
VERDICT_ROWS = [
    ("closed loop (from the poles)", lambda d: str(d.get("status") or (
        "stable" if d.get("stable") else "unstable" if d.get("stable") is False else "—"))
     .upper()),
    ("closed-loop poles", _poles_summary),
    ("phase margin φ_M", lambda d: (f"{fmt(d.get('phase_margin_deg'))}° at "
                                    f"{fmt(d.get('phase_margin_omega_rad_s'), 3)} rad/s")
     if d.get("phase_margin_deg") is not None else "—"),
    ("upper gain margin", lambda d: _margin(d, "upper")),
    ("lower gain margin", lambda d: _margin(d, "lower")),
    ("delay margin", lambda d: f"{fmt(num(d['delay_margin_s']) * 1e3)} ms"
     + (f" ({fmt(d['delay_margin_samples'], 3)} samples)"
        if num(d.get("delay_margin_samples")) is not None else "")
     if num(d.get("delay_margin_s")) is not None else fmt(d.get("delay_margin_s"))),
    ("every crossing", _crossings),
    ("crossover ω_C [rad/s]", lambda d: fmt(d.get("crossover_frequency_rad_s"))),
    ("bandwidth (−3 dB closed loop) [rad/s]", lambda d: fmt(d.get("bandwidth_rad_s"))),
    ("overshoot", lambda d: _step(d, "overshoot", 100, " %")),
    ("rise time", lambda d: _step(d, "rise_time_s", 1e3, " ms")),
    ("settling time (band)", lambda d: _step(d, "settling_time_s", 1e3, " ms")
     + (f" (±{fmt(100 * d['step']['settling_band'])} %)" if isinstance(d.get("step"), dict)
        and num(d["step"].get("settling_band")) is not None else "")),
    ("peak", lambda d: _step(d, "peak") + (f" at {_step(d, 'peak_time_s', 1e3, ' ms')}")),
    ("sample time", lambda d: f"{fmt(num(d['dt']) * 1e3)} ms" if num(d.get("dt")) else
     "continuous"),
]


def verdict_table(name: str, columns, vd=None) -> dict:
    """Verdict rows × columns (``[(label, LoopVerdict dict)]``; a bare verdict dict and an
    optional discrete one are accepted too)."""
    if isinstance(columns, dict):
        columns = [("continuous" if isinstance(vd, dict) else "value", columns)] + (
            [("discrete", vd)] if isinstance(vd, dict) else [])
    rows = []
    for label, f in VERDICT_ROWS:
        row = [label]
        for _, d in columns:
            try:
                txt = f(d)
            except (TypeError, ValueError, KeyError, AttributeError):
                txt = "—"
            if label.startswith("closed loop ("):
                row.append(cell(txt, "pass" if txt == "STABLE" else
                                "fail" if txt not in ("—",) else "na"))
            elif label == "every crossing":
                row.append(cell(txt, "wrap"))
            else:
                row.append(cell(txt, "num"))
        rows.append(row)
    bad = [lab for lab, d in columns if d.get("margins_meaningful") is False]
    if bad:
        rows.append(["note"] + [cell("margins are not meaningful: the closed loop is not "
                                     "stable", "fail") if d.get("margins_meaningful") is False
                                else "" for _, d in columns])
    t = table(["quantity"] + [lab for lab, _ in columns], rows,
              f"Verdict of the {name} loop (closed-loop status from the poles first; margins "
              "labelled upper/lower by the eigenvalues on either side of the critical gain)")
    t["class"] = "verdict"
    return t


def pole_details(name: str, columns) -> list[dict]:
    rows = []
    n = max((len(d.get("closed_loop_poles") or []) for _, d in columns), default=0)
    for i in range(n):
        row = [str(i + 1)]
        for _, d in columns:
            poles = d.get("closed_loop_poles") or []
            row.append(cell(fmt_complex(poles[i]) if i < len(poles) else "", "num"))
        rows.append(row)
    if not rows:
        return []
    return [details(f"All closed-loop poles of the {name} loop ({n})",
                    [table(["#"] + [lab for lab, _ in columns], rows,
                           "discrete loops: z-plane poles (stable inside the unit circle)")])]


def extra_table(name: str, rep: dict, rep_fw) -> dict | None:
    """The design step's extra numbers (3 dB bandwidth, G_ω(0), PI zero …) next to each
    other for designed and firmware gains."""
    rows = []
    reps = [r for r in (rep, rep_fw) if isinstance(r, dict)]
    for key, label in (("bandwidth_3db_rad_s", "−3 dB bandwidth of the closed loop [rad/s]"),
                       ("verdict_bandwidth_rad_s", "bandwidth in the verdict [rad/s]"),
                       ("G_omega_dc", "G_ω(0)"), ("one_over_G_omega_dc_db", "1/G_ω(0) [dB]"),
                       ("zero_rad_s", "PI zero i/k [rad/s]")):
        vals = []
        for r in reps:
            c, d = _split(r.get(key)) if isinstance(r.get(key), dict) else (r.get(key), None)
            vals.append(fmt(c) + (f" / {fmt(d)}" if d is not None else ""))
        if any(v != "—" for v in vals):
            rows.append([label] + [cell(v, "num") for v in vals])
    if not rows:
        return None
    cols = ["quantity", "designed (continuous / discrete)"] + (
        ["firmware (continuous / discrete)"] if len(reps) > 1 else [])
    return table(cols, rows, f"Further numbers of the {name} loop design")


def specs_table(name: str, specs, specs_fw, passed=None, passed_fw=None) -> dict:
    specs = [s for s in specs or [] if isinstance(s, dict)]
    fw = {str(s.get("name")): s for s in specs_fw or [] if isinstance(s, dict)}
    rows = []
    for s in specs:
        unit = s.get("unit") or ""
        row = [status_cell(s.get("pass")), fmt(s.get("name")),
               cell(required_text(s.get("required"), s.get("kind"), unit), "num"),
               cell(achieved_text(s.get("achieved"), unit), "num")]
        if fw:
            f = fw.get(str(s.get("name"))) or {}
            row += [status_cell(f.get("pass")), cell(achieved_text(f.get("achieved"),
                                                                   f.get("unit") or ""), "num")]
        row.append(fmt(s.get("note")) if s.get("note") else "")
        rows.append(row)
    cols = ["designed", "spec", "required", "achieved"] + (
        ["firmware", "achieved (firmware)"] if fw else []) + ["note"]
    cap = f"Specs of the {name} loop"
    if passed is not None:
        cap += f": designed gains {'pass' if passed else 'FAIL'}"
    if fw and passed_fw is not None:
        cap += f", firmware gains {'pass' if passed_fw else 'FAIL'}"
    return table(cols, rows, cap)


def cases_table(name: str, cases: list) -> dict:
    rows = []
    for c in cases:
        if not isinstance(c, dict):
            continue
        g = c.get("gains") if isinstance(c.get("gains"), dict) else {}
        for part in ("continuous", "discrete"):
            d = c.get(part) if isinstance(c.get(part), dict) else {}
            st = str(d.get("status") or "—").upper()
            rows.append([fmt(c.get("label")), fmt(g), part,
                         cell(st, "pass" if st == "STABLE" else "fail"),
                         cell(fmt(d.get("phase_margin_deg")), "num"),
                         cell(fmt(d.get("crossover_frequency_rad_s")), "num"),
                         cell(fmt(d.get("bandwidth_rad_s")), "num"),
                         cell(fmt_complex(d.get("critical_pole")), "num")])
    return table(["case", "gains", "model", "closed loop", "φ_M [deg]", "ω_C [rad/s]",
                  "bandwidth [rad/s]", "slowest pole"], rows,
                 f"Fig. 5.13 cases of the {name} loop: closed-loop verdicts of the design "
                 "gains and the stored variations of the integral gain")


def position_blocks(name: str, loop: dict, fw, b: Builder) -> list[dict]:
    """The position PD loop (eq. (5.12)): stability over the (k_p, d_p) grid."""
    out = []
    g = loop.get("gains")
    if isinstance(g, dict) and g:
        out.append(gains_table(name, loop, fw))
    kp, dp = loop.get("k_p"), loop.get("d_p")
    st, mr = loop.get("stable"), loop.get("max_real_part")
    if isinstance(st, list) and st:
        n_st = sum(1 for row in st if isinstance(row, list) for v in row if v is True)
        n_all = sum(len(row) for row in st if isinstance(row, list))
        worst = max((v for row in (mr or []) if isinstance(row, list) for v in row
                     if num(v) is not None), default=None)
        out.append(table(["quantity", "value"], [
            ["closed loop over the grid", cell(f"{n_st} of {n_all} (k_p, d_p) points STABLE",
                                               "pass" if n_st == n_all else "fail")],
            ["k_p range [N·m/rad]", cell(f"{fmt(min(kp))} … {fmt(max(kp))}", "num")
             if isinstance(kp, list) and kp else "—"],
            ["d_p range [N·m·s/rad]", cell(f"{fmt(min(dp))} … {fmt(max(dp))}", "num")
             if isinstance(dp, list) and dp else "—"],
            ["largest real part of a closed-loop pole [1/s]", cell(fmt(worst), "num")],
            ["closed-loop order", cell(fmt(loop.get("closed_loop_order")), "num")]],
            f"Verdict of the {name} loop (PD, eq. (5.12)): stability from the closed-loop "
            "poles at every grid point; no margins are defined for a grid of gains"))
    else:
        out.append(note(f"No verdict is stored for the {name} loop.", "warning"))
    out.append(specs_table(name, loop.get("specs"), (fw or {}).get("specs"),
                           loop.get("passed"), (fw or {}).get("passed")))
    out.append(b.figure(fig.draw_gain_grid, loop, size=(6.0, 3.6),
                        caption=f"{name} loop: largest real part of the closed-loop poles over "
                                "the (k_p, d_p) grid (every point marked ✓ stable, ✗ unstable)"))
    return out


def section(artifacts: dict, b: Builder) -> Section:
    sec = Section("design", "Control design")
    design = artifacts.get("design")
    if not isinstance(design, dict) or not design:
        sec.available = False
        sec.blocks.append(note("design.json was not found: the control design was not run. "
                               "Run `jointlab design PROJECT`.", "warning"))
        return sec
    if isinstance(design.get("drive"), dict):
        sec.blocks.append(drive_table(design))
    # check_inputs (what jointlab check compares to reuse the evaluations) holds specs and
    # gains but is no loop
    loops = {k: v for k, v in design.items() if k != "check_inputs" and is_loop(v)}
    for name, loop in loops.items():
        sec.blocks += loop_blocks(name, loop, b)
    extras = {k: v for k, v in design.items() if k not in loops}
    cmp_ = extras.get("impedance_comparison")
    if isinstance(cmp_, dict) or any(k in extras for k in TOP_LEVEL):
        sec.blocks.append(heading("Whole drive: output impedance (Section 5.3.4)"))
    if isinstance(cmp_, dict):
        sec.blocks += impedance_comparison_blocks(cmp_, extras.get("impedance"), b)
        if isinstance(extras.get("impedance"), dict):
            sec.blocks += passivity_blocks(extras["impedance"])
            if not ({"envelopes", "cases"} & extras["impedance"].keys()):
                extras = {k: v for k, v in extras.items() if k != "impedance"}
    if any(k in extras for k in TOP_LEVEL):
        sec.blocks += piece_blocks("drive", extras, b)
    shown = {"drive", "parameter_sources", "project", "identified", "plant_options",
             "impedance_comparison", "impedance"}
    others = [k for k in extras if k not in TOP_LEVEL and k not in shown]
    if others:
        sec.blocks.append(note("design.json also holds " + ", ".join(map(str, others)) +
                               " (not shown)."))
    if not loops and not any(k in extras for k in TOP_LEVEL) and not isinstance(cmp_, dict):
        sec.available = False
        sec.blocks.append(note("design.json holds no loops.", "warning"))
    return sec


def _fig_no(loop: str, what: str, piece) -> str | None:
    if isinstance(piece, dict) and piece.get("figure"):
        return str(piece["figure"])
    return THESIS_FIGURES.get((loop, what))


def drive_table(design: dict) -> dict:
    """The drive parameters the design used and where each came from (collapsed)."""
    drive, src = design["drive"], design.get("parameter_sources") or {}
    src = src if isinstance(src, dict) else {}
    rows = []

    def add(prefix, d):
        for k, v in d.items():
            if isinstance(v, dict):
                add(f"{prefix}{k}.", v)
            elif k != "type":
                key = f"{prefix}{k}"
                short = key.split(".", 1)[1] if key.count(".") and not key.startswith(
                    "motor.") else key
                rows.append([key, cell(fmt(v), "num"), fmt(src.get(key, src.get(short, "")))])
    add("", drive)
    opts = design.get("plant_options")
    cap = "Drive model used by the design" + (" (" + ", ".join(
        f"{k} = {fmt(v)}" for k, v in opts.items()) + ")" if isinstance(opts, dict) else "")
    return details(cap, [table(["parameter", "value", "source"], rows, "")], open_=False)


def impedance_comparison_blocks(c: dict, imp, b: Builder) -> list[dict]:
    """Fig. 5.14 from ``design.json["impedance_comparison"]`` (design.bio.impedance): (a) the
    bio-inspired range against the elbow model alone, (b) the PD range, both with the
    elastomer's impedance as the passivity bound (eq. (5.16))."""
    out = []
    bound = {"y": c.get("elastomer_passivity_bound"),
             "label": "elastomer coupling (passivity bound)"}
    # design.json["impedance"].output_inertia is J_L·ω of the drive alone; the comparison is
    # computed with the lever on the output, so only the comparison's own line is drawn
    lines = []
    if array(c.get("output_inertia")):
        lines.append({"label": "output inertia", "y": c["output_inertia"]})
    a_case = {"omega": c.get("omega"), "passivity_bound": bound, "envelopes": [
        {"label": "bio-inspired control on the drive", "lower": c.get("bio_min"),
         "upper": c.get("bio_max")},
        {"label": "elbow model alone (no drive)", "lower": c.get("elbow_min"),
         "upper": c.get("elbow_max")}]}
    b_case = {"omega": c.get("omega"), "passivity_bound": bound, "lines": lines,
              "envelopes": [{"label": "PD position control (eq. (5.12))",
                             "lower": c.get("pd_min"), "upper": c.get("pd_max")}]}
    fno = str(c.get("figure") or "Fig. 5.14")
    out.append(b.figure(fig.draw_impedance, a_case, size=(6.4, 3.8), figure=f"{fno}(a)",
                        caption="Output impedance range |Z_L(jω)| with the bio-inspired "
                                "controller (eq. (5.13)) over the co-activation range, against "
                                "the elbow model without the drive; red: the elastomer "
                                "coupling's impedance (below it the drive is passive)"))
    out.append(b.figure(fig.draw_impedance, b_case, size=(6.4, 3.8), figure=f"{fno}(b)",
                        caption="Output impedance range |Z_L(jω)| with the PD position "
                                "controller over its stable (k_p, d_p) grid; red: the "
                                "elastomer coupling" + ("; dashed: the output inertia" if lines
                                                        else "")))
    thesis = c.get("thesis") if isinstance(c.get("thesis"), dict) else {}
    defs = c.get("definitions") if isinstance(c.get("definitions"), dict) else {}
    rows = []
    for key, label in (("pd_above_bio_until_rad_s", "PD max impedance above the bio-inspired "
                                                    "one up to"),
                       ("bio_controllable_until_rad_s", "bio-inspired impedance controllable "
                                                        "up to"),
                       ("bio_below_elastomer_until_rad_s", "bio-inspired max impedance below "
                                                           "the elastomer up to")):
        if key in c:
            rows.append([label, cell(f"{fmt(c[key], 3)} rad/s", "num"),
                         cell(f"{fmt(thesis[key], 3)} rad/s" if key in thesis else "—", "num"),
                         fmt(defs.get(key, ""))])
    if rows:
        out.append(table(["quantity", "ours", "thesis (Section 5.3.4)", "definition"], rows,
                         f"{fno} numbers next to the thesis's 60 and 300 rad/s"))
    if c.get("method"):
        out.append(note(f"Method: {c['method']}"))
    return out


def passivity_blocks(imp: dict) -> list[dict]:
    rows = []
    for key, label in (("passivity_elastomer", "elastomer coupling ECM(s)/s"),
                       ("passivity_intrinsic", "intrinsic drive impedance (eq. (5.16))")):
        pas = imp.get(key)
        if isinstance(pas, dict) and "passive" in pas:
            why = "; ".join(str(r) for r in pas.get("reasons") or [])
            rows.append([label, status_cell(bool(pas["passive"])),
                         cell(fmt(pas.get("min_real_part")), "num"), why or "—"])
    extra = []
    for key, label in (("controllable_up_to_rad_s", "PD impedance controllable up to"),
                       ("elastomer_static_stiffness", "elastomer static stiffness")):
        if num(imp.get(key)) is not None:
            extra.append(f"{label} {fmt(imp[key])}")
    if not rows:
        return []
    return [table(["impedance", "passive", "min Re Z(jω)", "reasons"], rows,
                  "Passivity of the drive's impedances (positive real)"
                  + (" — " + "; ".join(extra) if extra else ""))]


def piece_blocks(name: str, data: dict, b: Builder) -> list[dict]:
    """Routh table, stability region, impedance and plot specs of a loop or the drive."""
    out = []
    routh = data.get("routh")
    if isinstance(routh, dict):
        out.append(routh_table(name, routh))
    region = data.get("stability_region")
    if isinstance(region, dict):
        if is_plot_spec(region):
            out.append(b.figure(draw_plot_spec, region, caption=f"Stability region ({name})",
                                figure=region.get("figure")))
        else:
            out.append(b.figure(fig.draw_stability_region, region, size=(5.6, 3.6),
                                figure=region.get("figure"),
                                caption="Stable (k_τ, i_τ) region from the Routh–Hurwitz "
                                        "conditions of the closed-loop denominator (Section "
                                        "5.3.2); design gains"
                                        + (" and the compared gains" if region.get("points")
                                           else "") + " marked"))
    imp = data.get("impedance")
    if isinstance(imp, dict):
        cases = imp.get("cases") if isinstance(imp.get("cases"), list) else [imp]
        for i, c in enumerate(cases):
            if not isinstance(c, dict):
                continue
            sub = f"({'ab'[i]})" if len(cases) > 1 and i < 2 else ""
            out.append(b.figure(fig.draw_impedance, c, size=(6.0, 3.8),
                                figure=c.get("figure") or f"Fig. 5.14{sub}",
                                caption=f"Output impedance |Z_L(jω)| (eq. (5.14)): "
                                        f"{c.get('label', 'envelopes')} and the passivity "
                                        "bound"))
    pas = data.get("passivity")
    if isinstance(pas, dict) and "passive" in pas:
        why = "; ".join(str(r) for r in pas.get("reasons") or [])
        out.append(note(f"Passivity ({name}): " + ("PASSIVE" if pas["passive"] else
                                                    "NOT PASSIVE") + (f" — {why}" if why else ""),
                        "info" if pas["passive"] else "warning"))
    plots = data.get("plots")
    if isinstance(plots, dict):
        for pname, spec in plots.items():
            if is_plot_spec(spec):
                out.append(b.figure(draw_plot_spec, spec, caption=str(spec.get("caption",
                                                                             pname)),
                                    figure=spec.get("figure")))
    return out


def routh_table(name: str, routh: dict) -> dict:
    rows_in = routh.get("rows") or routh.get("table") or []
    powers = routh.get("powers") or []
    rows = []
    width = max((len(r) for r in rows_in if isinstance(r, list)), default=0)
    for i, r in enumerate(rows_in):
        if not isinstance(r, list):
            continue
        p = powers[i] if i < len(powers) else len(rows_in) - 1 - i
        rows.append([f"s^{p}"] + [cell(fmt(c), "num warn" if i < len(rows_in) and j == 0 and
                                       isinstance(c, int | float) and c <= 0 else "num")
                                  for j, c in enumerate(r)] + [""] * (width - len(r)))
    sc = routh.get("sign_changes")
    cap = f"Routh table of the {name} closed-loop denominator"
    if sc is not None:
        cap += f": {fmt(sc)} sign change(s) in the first column"
    if routh.get("status") or routh.get("stable") is not None:
        cap += " — " + str(routh.get("status") or ("stable" if routh["stable"] else "unstable"))
    special = [c for c in routh.get("special_cases") or [] if isinstance(c, dict)]
    if special:
        cap += " (special cases: " + ", ".join(f"{c.get('kind')} at s^{c.get('power')}"
                                               for c in special) + ")"
    return table(["power"] + [f"col {j + 1}" for j in range(width)], rows, cap)
