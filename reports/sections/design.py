"""Control design: per loop of ``design.json`` gains, verdict, specs, Bode with margins
(Figs. 5.11, 5.13), root locus with the forbidden region (Fig. 5.13), step response against
the spec box (Fig. 5.12(b)), the Routh table and (k_τ, i_τ) stability region (Section 5.3.2),
discrete against continuous, impedance envelopes and the passivity bound (Fig. 5.14)."""

from __future__ import annotations

from reports.figures import control as fig
from reports.figures.generic import draw_plot_spec, is_plot_spec
from reports.sections import (
    Builder,
    Section,
    cell,
    fmt,
    fmt_complex,
    heading,
    items,
    kv_table,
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


def section(artifacts: dict, b: Builder) -> Section:
    sec = Section("design", "Control design")
    design = artifacts.get("design")
    if not isinstance(design, dict) or not design:
        sec.available = False
        sec.blocks.append(note("design.json was not found: the control design was not run. "
                               "Run `jointlab design PROJECT`.", "warning"))
        return sec
    loops = {k: v for k, v in design.items() if is_loop(v)}
    for name, loop in loops.items():
        sec.blocks += loop_blocks(name, loop, b)
    extras = {k: v for k, v in design.items() if k not in loops}
    if any(k in extras for k in TOP_LEVEL):
        sec.blocks.append(heading("Whole drive"))
        sec.blocks += piece_blocks("drive", extras, b)
    others = [k for k in extras if k not in TOP_LEVEL]
    if others:
        sec.blocks.append(note("design.json also holds " + ", ".join(map(str, others)) +
                               " (not shown)."))
    if not loops and not any(k in extras for k in TOP_LEVEL):
        sec.available = False
        sec.blocks.append(note("design.json holds no loops.", "warning"))
    return sec


def _fig_no(loop: str, what: str, piece) -> str | None:
    if isinstance(piece, dict) and piece.get("figure"):
        return str(piece["figure"])
    return THESIS_FIGURES.get((loop, what))


def loop_blocks(name: str, loop: dict, b: Builder) -> list[dict]:
    out = [heading(f"{name} loop")]
    verdict = loop.get("verdict") if isinstance(loop.get("verdict"), dict) else None
    gains = loop.get("gains")
    if isinstance(gains, dict) and gains:
        out.append(kv_table(gains, f"Gains of the {name} controller"))
    if verdict:
        out.append(verdict_table(name, verdict, loop.get("verdict_discrete")))
        notes = verdict.get("notes")
        if isinstance(notes, list) and notes:
            out.append(items(notes, f"Notes on the {name} loop verdict"))
    else:
        out.append(note(f"No verdict is stored for the {name} loop.", "warning"))
    specs = loop.get("specs")
    if isinstance(specs, list) and specs:
        rows = [[status_cell(s.get("pass")), fmt(s.get("name")),
                 cell(required_text(s.get("required"), s.get("kind"), s.get("unit") or ""),
                      "num"),
                 cell(achieved_text(s.get("achieved"), s.get("unit") or ""), "num")]
                for s in specs if isinstance(s, dict)]
        out.append(table(["result", "spec", "required", "achieved"], rows,
                         f"Specs of the {name} loop"))
    out.append(b.figure(fig.draw_bode, loop, nrows=2, sharex=True, size=(6.4, 4.6),
                        figure=_fig_no(name, "bode", loop.get("bode")),
                        caption=f"Bode diagram of the {name} open loop, continuous and "
                                "discrete, with gain crossovers (dashed), phase margins and "
                                "gain margins marked"))
    out.append(b.figure(fig.draw_root_locus, loop, size=(5.6, 4.2),
                        figure=_fig_no(name, "root_locus", loop.get("root_locus")),
                        caption=f"Root locus of the {name} loop with the forbidden region "
                                "shaded"))
    out.append(b.figure(fig.draw_step, loop, size=(6.4, 3.2),
                        figure=_fig_no(name, "step", loop.get("step")),
                        caption=f"Closed-loop step response of the {name} loop against its "
                                "spec box (shaded: forbidden)"))
    out += piece_blocks(name, loop, b)
    return out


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
                                        "5.3.2); design gains and the doubled integral gain "
                                        "marked"))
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


def verdict_table(name: str, v: dict, vd=None) -> dict:
    cols = ["quantity", "continuous" if isinstance(vd, dict) else "value"]
    if isinstance(vd, dict):
        cols.append("discrete")
    rows_spec = [
        ("closed loop", lambda d: (d.get("status") or "—").upper()),
        ("closed-loop poles", lambda d: "; ".join(fmt_complex(p) for p in
                                                  d.get("closed_loop_poles") or []) or "—"),
        ("phase margin [deg]", lambda d: fmt(d.get("phase_margin_deg"))),
        ("at ω [rad/s]", lambda d: fmt(d.get("phase_margin_omega_rad_s"))),
        ("upper gain margin [dB]", lambda d: fmt(d.get("gain_margin_upper_db"))),
        ("lower gain margin [dB]", lambda d: fmt(d.get("gain_margin_lower_db"))),
        ("delay margin [s]", lambda d: fmt(d.get("delay_margin_s"))),
        ("crossover ω_C [rad/s]", lambda d: fmt(d.get("crossover_frequency_rad_s"))),
        ("bandwidth [rad/s]", lambda d: fmt(d.get("bandwidth_rad_s"))),
        ("overshoot", lambda d: fmt((d.get("step") or {}).get("overshoot"))),
        ("settling time [s]", lambda d: fmt((d.get("step") or {}).get("settling_time_s"))),
        ("rise time [s]", lambda d: fmt((d.get("step") or {}).get("rise_time_s"))),
        ("sample time [s]", lambda d: fmt(d.get("dt"))),
    ]
    rows = []
    for label, f in rows_spec:
        row = [label]
        for d in [v] + ([vd] if isinstance(vd, dict) else []):
            txt = f(d)
            if label == "closed loop":
                row.append(cell(txt, "pass" if txt == "STABLE" else "fail"))
            else:
                row.append(cell(txt, "num"))
        rows.append(row)
    if not v.get("margins_meaningful", True):
        rows.append(["note", cell("margins are not meaningful: the closed loop is not stable",
                                  "fail")])
    return table(cols, rows, f"Verdict of the {name} loop (from the closed-loop poles first)")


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
