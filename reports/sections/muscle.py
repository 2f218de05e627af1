"""Virtual muscles and bio-inspired control (``muscle.json``), when configured.

Layout: the claims summary; the acceptance numbers next to the thesis's (Table 2.5 spline RMS,
Table 2.4 node, node prediction against "≈4×", the NLP result against Table 3.5 and 0.796,
Table 4.1, Fig. 4.9 stiffness means, Fig. 3.13 peaks); every claim as a pass/fail list and the
``not_reproduced`` entries; then the figures, each with its thesis number (Figs. 2.6–2.10,
2.14, 3.11, 3.13, 3.2–3.17, 4.2, 4.9, 5.16–5.22); the long raw tables collapsed at the end.

Pieces are read from design.muscle's keys (``spline_knots``, ``node_table_2_4``, ``regions``,
``node_prediction``, ``optimal_setup``, ``nlp``, ``stiffness_surfaces``, ``elbow_curves``,
``table_4_1``, ``fig_4_9``) and design.bio's ``bio`` (``stability``, ``fig_4_9``,
``chapter_3.{runs, surfaces}``, ``drive.runs``, ``claims``, ``not_reproduced``). The older
generic shapes (``curves``/``plots`` plot specs, ``surfaces`` x/y/z grids, ``simulations``)
are still drawn. Nothing is recomputed: every number is the artifact's.
"""

from __future__ import annotations

from reports.figures import array, num
from reports.figures import muscle as fig
from reports.figures.generic import draw_plot_spec, is_plot_spec
from reports.sections import (
    Builder,
    Section,
    cell,
    details,
    fmt,
    heading,
    kv_table,
    note,
    records_table,
    status_cell,
    table,
)

TABLES = {"spline_knots": "Spline knots and RMS error against the Gaussian (Table 2.5)",
          "node_table_2_4": "Stiffness nodes (Table 2.4)"}

#: keys whose content is arrays drawn as figures (left out of the collapsed raw tables)
RAW_SKIP = {"curves", "plots", "surfaces", "simulations", "controllers", "elbow_curves",
            "stiffness_surfaces", "bio"}


def section(artifacts: dict, b: Builder) -> Section:
    sec = Section("muscle", "Virtual muscles and bio-inspired control")
    data = artifacts.get("muscle")
    if not isinstance(data, dict) or not data:
        sec.available = False
        sec.blocks.append(note("muscle.json was not found: virtual muscles are not configured "
                               "for this project, or `jointlab muscle` was not run.", "info"))
        return sec
    bio = data.get("bio") if isinstance(data.get("bio"), dict) else {}
    sec.blocks += claims_summary(bio)
    acc = acceptance_blocks(data, bio)
    if acc:
        sec.blocks.append(heading("Acceptance numbers next to the thesis"))
        sec.blocks += acc
    sec.blocks += claims_blocks(bio)
    sec.blocks += chapter_2_figures(data, b)
    sec.blocks += chapter_3_figures(data, bio, b)
    sec.blocks += chapter_4_figures(bio, b)
    sec.blocks += drive_figures(bio, b)
    for key in ("curves", "plots", "surfaces", "simulations", "controllers"):
        if isinstance(data.get(key), dict):
            sec.blocks += blocks_for(key, data[key], b)
    raw = []
    for key, value in data.items():
        if key in RAW_SKIP:
            continue
        raw += generic(str(key), value, b, figures=False)
    if raw:
        sec.blocks.append(heading("Raw numbers"))
        sec.blocks.append(details("All tables of muscle.json (long; collapsed)", raw))
    return sec


# ---- claims ----------------------------------------------------------------------------------


def _claims(bio: dict) -> list[dict]:
    return [c for c in bio.get("claims") or [] if isinstance(c, dict) and "claim" in c]


def claims_summary(bio: dict) -> list[dict]:
    claims = _claims(bio)
    if not claims:
        return []
    n_ok = sum(1 for c in claims if c.get("holds") is True)
    n_nr = len([c for c in bio.get("not_reproduced") or [] if isinstance(c, dict)])
    text = (f"{n_ok} of {len(claims)} checked claims against the thesis hold"
            + (f", {len(claims) - n_ok} do NOT" if n_ok < len(claims) else "")
            + (f"; {n_nr} thesis results are reported as not reproduced (listed below, with "
               "the reason)" if n_nr else "") + " (from muscle.json).")
    return [{"type": "summary", "text": text, "level": "pass" if n_ok == len(claims)
             else "fail"}]


def _claim_value(c: dict) -> str:
    v, th, rel = c.get("value"), c.get("threshold"), c.get("relation")
    if v is None:
        return ""
    return f"{fmt(v)} {rel} {fmt(th)}" if rel and th is not None else fmt(v)


def claims_blocks(bio: dict) -> list[dict]:
    out = []
    claims = _claims(bio)
    if claims:
        out.append({"type": "claims", "caption": "Every checked claim (value relation "
                                                 "threshold, from the artifact)",
                    "items": [{"text": str(c["claim"]), "holds": c.get("holds"),
                               "value": _claim_value(c), "note": ""} for c in claims]})
    nr = [c for c in bio.get("not_reproduced") or [] if isinstance(c, dict)]
    if nr:
        # the reason of a not-reproduced entry is often "see text": find it in the sub-runs
        reasons = {}
        for piece in bio.values():
            if isinstance(piece, dict):
                for c in piece.get("not_reproduced") or []:
                    if isinstance(c, dict) and c.get("reason") and c.get("claim") and \
                            c["reason"] != "see text":
                        reasons[str(c["claim"])] = str(c["reason"])
        out.append({"type": "claims", "kind": "not-reproduced",
                    "caption": "Not reproduced (thesis results this "
                                                 "implementation does not reproduce, and why)",
                    "items": [{"text": str(c.get("claim")), "holds": False,
                               "badge": "NOT REPRODUCED",
                               "value": _claim_value(c),
                               "note": _reason(c, reasons)} for c in nr]})
    return out


def _reason(c: dict, reasons: dict) -> str:
    why = reasons.get(str(c.get("claim"))) or c.get("reason")
    return f"Reason: {why}" if why and why != "see text" else ""


# ---- acceptance numbers --------------------------------------------------------------------


def _row(quantity, ours, thesis, source, ok=None) -> list:
    return [quantity, cell(ours, "num"), cell(thesis, "num"), source,
            status_cell(ok) if ok is not None else cell("—", "na")]


def acceptance_blocks(data: dict, bio: dict) -> list[dict]:
    out = []
    knots = [k for k in data.get("spline_knots") or [] if isinstance(k, dict)]
    if knots:
        rows = []
        for k in knots:
            rows.append([cell(fmt(k.get("m")), "num"),
                         cell(fmt(k.get("rms"), 4), "num"),
                         cell(fmt(k.get("rms_table_2_5"), 4), "num"),
                         cell(fmt(k.get("rms_printed_table_2_5"), 4), "num"),
                         fmt([round(x, 3) for x in k.get("knots") or []
                              if num(x) is not None]),
                         fmt(k.get("knots_table_2_5")),
                         status_cell(k.get("beats_table_2_5"))])
        out.append(table(["m", "RMS ours", "RMS of the Table 2.5 knots", "RMS printed",
                          "knots ours", "knots Table 2.5", "ours ≤ table"], rows,
                         "Table 2.5: cubic-spline force-length fit, RMS error against the "
                         "Gaussian per number of knots m"))
    rows = []
    nt = data.get("node_table_2_4") if isinstance(data.get("node_table_2_4"), dict) else {}
    if nt:
        rows.append(_row("Table 2.4: node position, quadratic curve (a1/a2 = "
                         f"{fmt(nt.get('ratio'))})", fmt(nt.get("alpha"), 3), "0.05 rad",
                         "Table 2.4", _close(nt.get("alpha"), 0.05, 0.01)))
        if nt.get("alpha_gaussian") is not None:
            rows.append(_row("  same setup, Gaussian curve", fmt(nt["alpha_gaussian"], 3),
                             "—", "eq. (2.22)"))
        if nt.get("alpha_spline") is not None:
            rows.append(_row(f"  same setup, spline ({fmt(nt.get('spline'))})",
                             fmt(nt["alpha_spline"], 3), "—", "Section 2.3.4"))
    npred = data.get("node_prediction") if isinstance(data.get("node_prediction"),
                                                      dict) else {}
    if npred:
        rows.append(_row("Node prediction: mean error, quadratic [rad]",
                         fmt(npred.get("mean_error_quadratic"), 3), "—", "Fig. 2.14(a)"))
        rows.append(_row("Node prediction: mean error, spline [rad]",
                         fmt(npred.get("mean_error_spline"), 3), "—", "Fig. 2.14(b)"))
        r = num(npred.get("ratio"))
        rows.append(_row("Node prediction: ratio quadratic / spline", fmt(r, 3), "≈ 4×",
                         "Section 2.3.4", None if r is None else r > 1.0))
    opt = data.get("optimal_setup") if isinstance(data.get("optimal_setup"), dict) else {}
    nlp = data.get("nlp") if isinstance(data.get("nlp"), dict) else {}
    if opt:
        o, ot = num(opt.get("objective")), num(opt.get("objective_table_3_5"))
        rows.append(_row("NLP objective (eq. (3.7)), found / Table 3.5 setup",
                         f"{fmt(o, 4)} / {fmt(ot, 4)}", "Table 3.5 setup",
                         "Section 3.3", None if o is None or ot is None else o <= ot))
        ms = opt.get("max_stiffness_zero_torque_alpha0")
        ms_found = opt.get("max_stiffness_zero_torque_alpha0_found")
        rows.append(_row("max stiffness at τ = 0, α = 0 (Table 3.5 setup / found)",
                         f"{fmt(ms, 3)} / {fmt(ms_found, 3)}",
                         "0.796", "Fig. 3.11", _close(ms, 0.796, 0.01)))
        if nlp:
            rows.append(_row("NLP solve (IPOPT)", f"{fmt(nlp.get('status'))}, "
                             f"{fmt(nlp.get('iterations'))} it., "
                             f"{fmt(nlp.get('solve_time_s'), 3)} s", "—",
                             f"{fmt(nlp.get('n_angles'))} angles × {fmt(nlp.get('n_bins'))} "
                             f"torque bins, smoothing {fmt(nlp.get('smoothing'))}"))
    t41 = data.get("table_4_1") if isinstance(data.get("table_4_1"), dict) else \
        (bio.get("stability") or {}).get("table_4_1")
    if isinstance(t41, dict):
        for side, a1 in (("low", 0), ("high", 1)):
            v, th = t41.get(f"a2_{side}"), t41.get(f"a2_{side}_thesis")
            rows.append(_row(f"Table 4.1: a2 for a1 = {a1}", fmt(v, 3), fmt(th, 3),
                             "Table 4.1", _close(v, th, 0.03)))
    f49 = data.get("fig_4_9") if isinstance(data.get("fig_4_9"), dict) else \
        (bio.get("fig_4_9") or {}).get("summary")
    if isinstance(f49, dict):
        ref = f49.get("stiffness_reference")
        for key, label in (("stiffness_slow_load_mean", "slow load: mean K"),
                           ("stiffness_fast_load_mean", "fast load: mean K"),
                           ("stiffness_collision_mean", "collision: mean K"),
                           ("stiffness_pulses_max", "pulses: max K")):
            if key in f49:
                rows.append(_row(f"Fig. 4.9: {label} [N·m/rad]", fmt(f49[key], 3),
                                 f"K_ref = {fmt(ref)}", "Fig. 4.9"))
    surf = (bio.get("chapter_3") or {}).get("surfaces") if isinstance(
        bio.get("chapter_3"), dict) else None
    if isinstance(surf, dict) and isinstance(surf.get("peak_max_stiffness"), dict):
        th = surf.get("thesis_peak_max_stiffness") or {}
        for k, v in surf["peak_max_stiffness"].items():
            rows.append(_row(f"Fig. 3.13: peak max stiffness, {k}", fmt(v, 3),
                             fmt(th.get(k), 3) if k in th else "—", "Fig. 3.13",
                             _close(v, th.get(k), 0.05) if k in th else None))
    if rows:
        out.append(table(["quantity", "ours", "thesis", "source", "agrees"], rows,
                         "Acceptance numbers (agrees: within 0.01 of a position, 0.03 of an "
                         "activation, 0.05 of a normalised stiffness; NLP: no worse than the "
                         "thesis's setup)"))
    if opt and all(isinstance(opt.get(k), list) for k in ("L_off", "w_L0", "K_p")):
        t35 = opt.get("table_3_5") if isinstance(opt.get("table_3_5"), dict) else {}
        prow = []
        for k in ("L_off", "w_L0", "K_p"):
            prow.append([f"{k} (found)"] + [cell(fmt(v, 3), "num") for v in opt[k]])
            if isinstance(t35.get(k), list):
                prow.append([f"{k} (Table 3.5)"] + [cell(fmt(v, 3), "num") for v in t35[k]])
        out.append(table(["parameter", "M1", "M2", "M3", "M4"], prow,
                         "Optimal four-muscle setup (Section 3.3): found by the NLP against "
                         "Table 3.5"))
    return out


def _close(value, ref, tol) -> bool | None:
    v, r = num(value), num(ref)
    if v is None or r is None:
        return None
    return abs(v - r) <= tol


# ---- figures ------------------------------------------------------------------------------


def _pair(blocks: list[dict]) -> dict:
    return {"type": "figures", "blocks": [b for b in blocks if b]}


def chapter_2_figures(data: dict, b: Builder) -> list[dict]:
    out = []
    ec = data.get("elbow_curves") if isinstance(data.get("elbow_curves"), dict) else None
    if ec:
        out.append(heading("Joint stiffness, torque and viscosity against angle "
                           "(Section 2.3)"))
        co = [num(c) for c in ec.get("coactivation") or []]
        labels = [f"a1 = a2 = {fmt(c)}" for c in co]
        ff = ec.get("force_full_activation") if isinstance(
            ec.get("force_full_activation"), dict) else {}
        figs = [b.figure(fig.draw_forces, {"alpha": ec.get("alpha"), "forces": ff},
                         size=(4.6, 3.1), figure="Fig. 2.6",
                         caption="Muscle forces of the antagonistic pair at full activation, "
                                 "static case")]
        for key, fno, ylabel, what in (
                ("stiffness", "Fig. 2.7", "stiffness K [N·m/rad]", "Joint stiffness"),
                ("net_torque", "Fig. 2.8", "net torque [N·m]", "Net torque"),
                ("viscosity", "Fig. 2.9", "viscosity [N·m·s/rad]", "Joint viscosity")):
            figs.append(b.figure(fig.draw_angle_curves, {"alpha": ec.get("alpha"),
                                                         "curves": ec.get(key),
                                                         "labels": labels, "ylabel": ylabel},
                                 size=(4.6, 3.1), figure=fno,
                                 caption=f"{what} against the joint angle for perfect "
                                         "co-activation (a1 = a2; darkest: highest)"))
        out.append(_pair(figs))
    setups = []
    for label, reg, nodes in _region_setups(data):
        setups.append({"label": label, "active_ranges": reg.get("active_ranges"),
                       "region_1": reg.get("region_1"), "nodes": nodes})
    npred = data.get("node_prediction") if isinstance(data.get("node_prediction"),
                                                      dict) else None
    figs = []
    if setups:
        figs.append(b.figure(fig.draw_regions, {"setups": setups}, size=(4.8, 3.2),
                             figure="Fig. 2.10",
                             caption="Regions: active range of each muscle's force-length "
                                     "curve over the joint angle, region 1 shaded, stiffness "
                                     "nodes dashed"))
    if npred:
        figs.append(b.figure(fig.draw_node_errors, npred, ncols=2, size=(5.6, 3.0),
                             figure="Fig. 2.14",
                             caption="Mean prediction error of the node positions against the "
                                     "Gaussian force-length curve: (a) quadratic, (b) spline"))
    if figs:
        out.append(heading("Regions and stiffness nodes (Sections 2.3.3–2.3.4)"))
        out.append(_pair(figs))
    return out


def _region_setups(data: dict):
    regions = data.get("regions") if isinstance(data.get("regions"), dict) else {}
    nt = data.get("node_table_2_4") if isinstance(data.get("node_table_2_4"), dict) else {}
    node_alphas = [r.get("alpha") for r in nt.get("quadratic_nodes") or []
                   if isinstance(r, dict) and r.get("exists")]
    for name, reg in regions.items():
        if isinstance(reg, dict):
            nodes = node_alphas if name.endswith("_node") and "no_node" not in name else []
            yield name.replace("_", " ").replace("table 2 4", "Table 2.4"), reg, nodes
    four = data.get("four_muscle_nodes")
    if isinstance(four, list):
        for r in four[:1]:
            if isinstance(r, dict) and isinstance(r.get("regions"), dict):
                node = r.get("node") if isinstance(r.get("node"), dict) else {}
                yield (f"four muscles ({fmt(r.get('setup'))})", r["regions"],
                       [node.get("alpha")] if node.get("exists") else [])


def _surface_grid(s: dict, key: str):
    return s.get(key) if isinstance(s, dict) else None


def chapter_3_figures(data: dict, bio: dict, b: Builder) -> list[dict]:
    out = []
    ss = data.get("stiffness_surfaces") if isinstance(data.get("stiffness_surfaces"),
                                                      dict) else {}
    found = ss.get("found") if isinstance(ss.get("found"), dict) else None
    if found:
        t35 = ss.get("table_3_5") if isinstance(ss.get("table_3_5"), dict) else {}
        panels = [{"title": "(b) max stiffness, found setup", "z": found.get("s_max")},
                  {"title": "(e) min stiffness, found setup", "z": found.get("s_min")}]
        if t35:
            panels += [{"title": "max stiffness, Table 3.5 setup", "z": t35.get("s_max")},
                       {"title": "min stiffness, Table 3.5 setup", "z": t35.get("s_min")}]
        out.append(heading("Stiffness surfaces of the four-muscle setup (Section 3.3)"))
        out.append(b.figure(fig.draw_heatmaps, {"x": found.get("angles"),
                                                "y": found.get("torque_centres"),
                                                "panels": panels, "ncols": 2,
                                                "zlabel": "stiffness (normalised)"},
                            nrows=2 if t35 else 1, ncols=2, size=(7.4, 5.2 if t35 else 2.9),
                            figure="Fig. 3.11",
                            caption="Max and min stiffness over joint angle and torque (top "
                                    "views, blank: torque not reachable) with the optimal "
                                    "activations, for the setup found by the NLP and for "
                                    "Table 3.5's"))
    ch3 = bio.get("chapter_3") if isinstance(bio.get("chapter_3"), dict) else {}
    surf = ch3.get("surfaces") if isinstance(ch3.get("surfaces"), dict) else None
    if surf:
        names = ["optimal"] + list((surf.get("strategies") or {}).keys())
        letters = surf.get("panels") if isinstance(surf.get("panels"), dict) else {}
        panels = []
        for row, key in (("a", "s_max"), ("b", "s_min")):
            for i, n in enumerate(names):
                piece = surf.get("optimal") if n == "optimal" else surf["strategies"].get(n)
                panels.append({"title": f"({row}{i + 1}) {n.replace('_', ' ')}: "
                                        f"{'max' if key == 's_max' else 'min'}",
                               "z": _surface_grid(piece, key)})
        out.append(b.figure(fig.draw_heatmaps, {"x": surf.get("angles"),
                                                "y": surf.get("torque_centres"),
                                                "panels": panels, "ncols": len(names),
                                                "zlabel": "stiffness (normalised)"},
                            nrows=2, ncols=len(names), size=(10.0, 4.4), figure="Fig. 3.13",
                            caption="Max (top) and min (bottom) stiffness reached by the "
                                    "control strategies (" + ", ".join(
                                        f"{k}: {v}" for k, v in letters.items())
                                    + ") against the optimal surfaces"))
    runs = [r for r in ch3.get("runs") or [] if isinstance(r, dict)]
    if runs:
        out.append(heading("Concurrent torque/stiffness control (Sections 3.2–3.4)"))
        figs = [b.figure(fig.draw_series_panels, p, nrows=max(len(p["panels"]), 1),
                         sharex=True, size=(4.8, 1.4 * len(p["panels"]) + 0.5),
                         figure=r.get("figure"),
                         caption=f"{fmt(r.get('description'))}: torque and stiffness against "
                                 "their targets (dotted), activations")
                for r, p in ((r, chapter_3_panels(r)) for r in runs)]
        out.append(_pair(figs))
    return out


def _series(run: dict) -> dict[str, dict]:
    return {str(s.get("name")): s for s in run.get("series") or [] if isinstance(s, dict)}


def _s(series: dict, name: str, label: str | None = None, style: str = "line",
       color: str | None = None) -> dict | None:
    s = series.get(name)
    if not s:
        return None
    return {"t": s.get("t"), "y": s.get("y"), "label": label or name, "style": style,
            "color": color}


def _target(series: dict, name: str, value, label: str) -> dict | None:
    s = series.get(name)
    t = array(s.get("t")) if s else None
    if not t or num(value) is None:
        return None
    return {"t": [t[0], t[-1]], "y": [num(value)] * 2, "label": label, "style": "dotted",
            "color": "0.4"}


def chapter_3_panels(run: dict) -> dict:
    s = _series(run)
    tg = run.get("targets") if isinstance(run.get("targets"), dict) else {}
    torque = [x for x in [_s(s, n, color=c) for n, c in (("torque", "black"),
                                                          ("torque_overflow", "black"),
                                                          ("torque_inverse", "#c0392b"))]
              + [_target(s, next((n for n in s if n.startswith("torque")), "torque"),
                         tg.get("tau_des"), "τ_des")] if x]
    stiff = [x for x in [_s(s, n, color=c) for n, c in (("stiffness", "black"),
                                                         ("stiffness_overflow", "black"),
                                                         ("stiffness_inverse", "#c0392b"))]
             + [_target(s, next((n for n in s if n.startswith("stiffness")), "stiffness"),
                        tg.get("k_des"), "K_des")] if x]
    acts = [x for x in [_s(s, n) for n in ("a1", "a2", "a3", "a4", "a_node")] if x]
    panels = [{"ylabel": "torque", "series": torque}, {"ylabel": "stiffness",
                                                         "series": stiff},
              {"ylabel": "activation", "series": acts}]
    return {"panels": [p for p in panels if p["series"]]}


def chapter_4_figures(bio: dict, b: Builder) -> list[dict]:
    out = []
    st = bio.get("stability") if isinstance(bio.get("stability"), dict) else {}
    runs = [r for r in st.get("runs") or [] if isinstance(r, dict)]
    if runs:
        out.append(heading("Stability of the loaded joint and bio-inspired position/stiffness "
                           "control (Chapter 4)"))
        panels = []
        for r in runs:
            s = _series(r)
            lab = f"{fmt(r.get('label'))} activation (a1 = {fmt(r.get('a1'), 3)}, a2 = " \
                  f"{fmt(r.get('a2'), 3)})"
            panels.append({"ylabel": "α [rad]", "title": lab,
                           "series": [x for x in [_s(s, "alpha", "α")] if x]})
            panels.append({"ylabel": "K [N·m/rad]",
                           "series": [x for x in [_s(s, "stiffness", "stiffness (2.14)")] if x]})
        figs = [b.figure(fig.draw_series_panels, {"panels": panels}, nrows=len(panels),
                         sharex=True, size=(4.8, 1.3 * len(panels) + 0.6),
                         figure=st.get("figure") or "Fig. 4.2",
                         caption="Lever trajectory and stiffness for low and high activations; "
                                 "impulsive torque at t = 2 s (top of the thesis figure)")]
        portraits = {"runs": [{"label": f"{fmt(r.get('label'))} activation",
                               "alpha": (_series(r).get("alpha") or {}).get("y"),
                               "omega": (_series(r).get("omega") or {}).get("y")}
                              for r in runs]}
        figs.append(b.figure(fig.draw_phase_portraits, portraits, nrows=len(runs),
                             size=(4.2, 1.9 * len(runs) + 0.5),
                             figure=f"{st.get('figure') or 'Fig. 4.2'} (bottom)",
                             caption="Trajectories in the (α, ω) plane from (α0, ω0)"))
        out.append(_pair(figs))
    f49 = bio.get("fig_4_9") if isinstance(bio.get("fig_4_9"), dict) else {}
    if f49.get("series"):
        s = _series(f49)
        panels = [
            {"ylabel": "α [rad]", "series": [x for x in [
                _s(s, "alpha_des", "α_des", "dashed", "0.5"), _s(s, "alpha", "α", "line",
                                                                  "black")] if x]},
            {"ylabel": "torque [N·m]", "series": [x for x in [
                _s(s, "tau_ext", "external", "line", "#c0392b"),
                _s(s, "tau_net", "net muscle", "line", "black")] if x]},
            {"ylabel": "K [N·m/rad]", "series": [x for x in [
                _s(s, "k_des", "K_des", "dashed", "0.5"),
                _s(s, "k_comp", "K computed", "line", "black")] if x]},
            {"ylabel": "activation", "series": [x for x in [_s(s, "a1"), _s(s, "a2")] if x]}]
        out.append(b.figure(fig.draw_series_panels, {"panels": panels}, nrows=4,
                            sharex=True, size=(7.4, 6.2), figure=f49.get("figure") or
                            "Fig. 4.9", caption="Bio-inspired position/stiffness control of "
                                                "the elbow: free tracking, collision, hold, "
                                                "slow and fast loads, pulses"))
    return out


def drive_figures(bio: dict, b: Builder) -> list[dict]:
    dr = bio.get("drive") if isinstance(bio.get("drive"), dict) else {}
    runs = [r for r in dr.get("runs") or [] if isinstance(r, dict)]
    if not runs:
        return []
    cfg = dr.get("config") if isinstance(dr.get("config"), dict) else {}
    ts, dur = num(cfg.get("t_switch")), num(cfg.get("duration"))
    out = [heading("Experiments on the drive twin (Section 5.4)")]
    figs = []
    for r in runs:
        s = _series(r)
        panels = [
            {"ylabel": "torque [N·m]", "series": [x for x in [
                _s(s, "tau_des", "τ_des", "dashed", "0.5"),
                _s(s, "tau_hat", "τ estimated", "line", "black"),
                _s(s, "disturbance", "disturbance", "line", "#c0392b")] if x]},
            {"ylabel": "θ_L [rad]", "series": [x for x in [
                _s(s, "theta_ref", "θ_des", "dashed", "0.5"),
                _s(s, "theta_l", "θ_L", "line", "black")] if x]}]
        if "k_comp" in s or "k_des" in s:
            panels.append({"ylabel": "K [N·m/rad]", "series": [x for x in [
                _s(s, "k_des", "K_des", "dashed", "0.5"),
                _s(s, "k_comp", "K computed", "line", "black")] if x]})
        met = r.get("metrics") if isinstance(r.get("metrics"), dict) else {}
        mtxt = "; ".join(f"{k.replace('_', ' ')} {fmt(v, 3)}" for k, v in met.items()
                         if num(v) is not None)
        figs.append(b.figure(fig.draw_series_panels,
                             {"panels": panels, "shade": [ts, dur] if ts and dur and any(
                                 "kp_high" in k or "k25" in k for k in met) else None},
                             nrows=len(panels), sharex=True,
                             size=(4.8, 1.35 * len(panels) + 0.7), figure=r.get("figure"),
                             caption=f"{fmt(r.get('controller'))}, disturbance "
                                     f"{fmt(r.get('disturbance'))}"
                                     + (f"; gains switched at t = {fmt(ts)} s (grey)" if ts
                                        and any("kp_high" in k or "k25" in k for k in met)
                                        else "")
                                     + (f" — {mtxt}" if mtxt else "")))
    out.append(_pair(figs))
    return out


# ---- the older generic shapes ----------------------------------------------------------------


def blocks_for(key: str, value, b: Builder) -> list[dict]:
    title = key.replace("_", " ")
    if key in ("curves", "plots") and isinstance(value, dict):
        out = [heading(title)]
        for name, spec in value.items():
            out.append(b.figure(fig.draw_curves, spec, figure=_fig(spec),
                                caption=_caption(spec, name)))
        return out
    if key == "surfaces" and isinstance(value, dict):
        out = [heading("stiffness surfaces")]
        for name, spec in value.items():
            out.append(b.figure(fig.draw_surface, spec, size=(5.6, 3.8), figure=_fig(spec),
                                caption=_caption(spec, name)))
        return out
    if key in ("simulations", "controllers") and isinstance(value, dict):
        out = [heading("controller simulations")]
        for name, spec in value.items():
            n = len(spec.get("panels") or []) if isinstance(spec, dict) else 1
            out.append(b.figure(fig.draw_simulation, spec, nrows=max(n, 1), sharex=True,
                                size=(6.4, 1.7 * max(n, 1) + 0.6), figure=_fig(spec),
                                caption=_caption(spec, name)))
        return out
    return [heading(title)] + generic(key, value, b)


def generic(key: str, value, b: Builder, *, figures: bool = True) -> list[dict]:
    """A list of records → a table; a dict → scalars as a table and nested pieces recursively;
    a plot spec → a figure (or nothing when ``figures`` is false)."""
    caption = TABLES.get(key, key.replace("_", " "))
    if is_plot_spec(value):
        return [b.figure(draw_plot_spec, value, figure=_fig(value),
                         caption=_caption(value, key))] if figures else []
    if isinstance(value, list):
        t = records_table(value, caption)
        return [t] if t else [note(f"{caption}: {fmt(value)}")]
    if isinstance(value, dict):
        out = []
        kv = kv_table(value, caption)
        if kv:
            out.append(kv)
        for k, v in value.items():
            if isinstance(v, dict) and not ({"min", "max"} <= v.keys()) or \
                    isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
                out += generic(f"{key} › {k}", v, b, figures=figures)
        return out
    return [note(f"{caption}: {fmt(value)}")]


def _fig(spec) -> str | None:
    return str(spec["figure"]) if isinstance(spec, dict) and spec.get("figure") else None


def _caption(spec, name) -> str:
    if isinstance(spec, dict):
        return str(spec.get("caption") or spec.get("title") or name)
    return str(name)
