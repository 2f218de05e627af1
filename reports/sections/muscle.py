"""Virtual muscles and bio-inspired control (``muscle.json``), when configured.

``muscle.json`` is read once into :class:`design.bio.artifact.MuscleArtifact`; every block below
takes its result objects (:func:`muscle_report`). Layout: the claims summary; the acceptance
numbers next to the thesis's (Table 2.5 spline RMS, Table 2.4 node, node prediction against
"≈4×", the NLP result against Table 3.5 and 0.796, Table 4.1, Fig. 4.9 stiffness means,
Fig. 3.13 peaks); every claim as a pass/fail list and the not-reproduced results; then the
figures, each with its thesis number (Figs. 2.6–2.10, 2.14, 3.11, 3.13, 3.2–3.17, 4.2, 4.9,
5.16–5.22); the long raw tables (the artifact's JSON form) collapsed at the end. Nothing is
recomputed: every number is the artifact's.

May import: :mod:`design.muscle`, :mod:`design.bio`, :mod:`reports.figures`,
:mod:`reports.sections`, :mod:`sysid.errors`.
"""

from __future__ import annotations

import math

from design.bio.analysis import BioAnalysis
from design.bio.artifact import MuscleArtifact
from design.bio.clamped import ControlRun
from design.bio.common import Claim, Series, by_name
from design.bio.drive import DriveExperiments
from design.muscle.analysis import MuscleAnalysis
from reports.figures import muscle as fig
from reports.figures.muscle import AngleCurves, Heatmaps, Line, Panel, Panels, RegionSetup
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

#: pieces drawn as figures (left out of the collapsed raw tables)
RAW_SKIP = {"elbow_curves", "stiffness_surfaces", "bio", "artifact", "version", "muscle"}


def section(artifacts: dict, b: Builder) -> Section:
    sec = Section("muscle", "Virtual muscles and bio-inspired control")
    data = artifacts.get("muscle")
    if not data:
        sec.available = False
        sec.blocks.append(note("muscle.json was not found: virtual muscles are not configured "
                               "for this project, or `jointlab muscle` was not run.", "info"))
        return sec
    sec.blocks += muscle_report(data, b)
    return sec


def muscle_report(art: MuscleArtifact, b: Builder) -> list[dict]:
    """Every block of the section from the artifact's objects."""
    m, bio = art.muscle, art.bio
    out = claims_summary(bio)
    acc = acceptance_blocks(m, bio)
    if acc:
        out.append(heading("Acceptance numbers next to the thesis"))
        out += acc
    out += claims_blocks(bio)
    out += muscle_figures(m, b)
    out += bio_figures(bio, b)
    raw = []
    # the muscle half only (the artifact's to_dict() would convert the bio half too, unused)
    for key, value in art.muscle.to_dict().items():
        if key not in RAW_SKIP:
            raw += generic(str(key), value)
    raw += generic("table_4_1", bio.stability.table_4_1())
    raw += generic("fig_4_9", bio.fig_4_9.fig_4_9())
    if raw:
        out.append(heading("Raw numbers"))
        out.append(details("All tables of muscle.json (long; collapsed)", raw))
    return out


def _v(value):
    """NaN (a number the analysis could not give) shown as a missing value."""
    return None if isinstance(value, float) and math.isnan(value) else value


# ---- claims ----------------------------------------------------------------------------------


def claims_summary(bio: BioAnalysis) -> list[dict]:
    claims = bio.claims
    if not claims:
        return []
    n_ok = sum(1 for c in claims if c.holds)
    n_nr = len(bio.not_reproduced)
    text = (f"{n_ok} of {len(claims)} checked claims against the thesis hold"
            + (f", {len(claims) - n_ok} do NOT" if n_ok < len(claims) else "")
            + (f"; {n_nr} thesis results are reported as not reproduced (listed below, with "
               "the reason)" if n_nr else "") + " (from muscle.json).")
    return [{"type": "summary", "text": text, "level": "pass" if n_ok == len(claims)
             else "fail"}]


def _claim_value(c: Claim | None) -> str:
    if c is None or _v(c.value) is None:
        return ""
    return f"{fmt(c.value)} {c.relation} {fmt(_v(c.threshold))}" if _v(c.threshold) is not None \
        else fmt(c.value)


def claims_blocks(bio: BioAnalysis) -> list[dict]:
    out = []
    if bio.claims:
        out.append({"type": "claims", "caption": "Every checked claim (value relation "
                                                 "threshold, from the artifact)",
                    "items": [{"text": c.claim, "holds": c.holds, "value": _claim_value(c),
                               "note": ""} for c in bio.claims]})
    if bio.not_reproduced:
        out.append({"type": "claims", "kind": "not-reproduced",
                    "caption": "Not reproduced (thesis results this "
                               "implementation does not reproduce, and why)",
                    "items": [{"text": m.text, "holds": False, "badge": "NOT REPRODUCED",
                               "value": _claim_value(m.claim),
                               "note": f"Reason: {m.reason}" if m.reason else ""}
                              for m in bio.not_reproduced]})
    return out


# ---- acceptance numbers --------------------------------------------------------------------


def _row(quantity, ours, thesis, source, ok=None) -> list:
    return [quantity, cell(ours, "num"), cell(thesis, "num"), source,
            status_cell(ok) if ok is not None else cell("—", "na")]


def _close(value, ref, tol) -> bool | None:
    v, r = _v(value), _v(ref)
    if v is None or r is None:
        return None
    return abs(v - r) <= tol


def acceptance_blocks(m: MuscleAnalysis, bio: BioAnalysis) -> list[dict]:
    out = []
    if m.spline_knots:
        rows = [[cell(fmt(k.m), "num"), cell(fmt(_v(k.rms), 4), "num"),
                 cell(fmt(_v(k.rms_table_2_5), 4), "num"),
                 cell(fmt(_v(k.rms_printed_table_2_5), 4), "num"),
                 fmt([round(x, 3) for x in k.knots]), fmt(k.knots_table_2_5),
                 status_cell(k.beats_table_2_5)] for k in m.spline_knots]
        out.append(table(["m", "RMS ours", "RMS of the Table 2.5 knots", "RMS printed",
                          "knots ours", "knots Table 2.5", "ours ≤ table"], rows,
                         "Table 2.5: cubic-spline force-length fit, RMS error against the "
                         "Gaussian per number of knots m"))
    rows = []
    nt = m.node_table_2_4
    rows.append(_row(f"Table 2.4: node position, quadratic curve (a1/a2 = {fmt(nt.ratio)})",
                     fmt(_v(nt.alpha), 3), "0.05 rad", "Table 2.4", _close(nt.alpha, 0.05, 0.01)))
    if nt.alpha_gaussian is not None:
        rows.append(_row("  same setup, Gaussian curve", fmt(nt.alpha_gaussian, 3), "—",
                         "eq. (2.22)"))
    if nt.alpha_spline is not None:
        rows.append(_row(f"  same setup, spline ({fmt(nt.spline)})", fmt(nt.alpha_spline, 3),
                         "—", "Section 2.3.4"))
    npred = m.node_prediction
    rows.append(_row("Node prediction: mean error, quadratic [rad]",
                     fmt(_v(npred.mean_error_quadratic), 3), "—", "Fig. 2.14(a)"))
    rows.append(_row("Node prediction: mean error, spline [rad]",
                     fmt(_v(npred.mean_error_spline), 3), "—", "Fig. 2.14(b)"))
    r = _v(npred.ratio)
    rows.append(_row("Node prediction: ratio quadratic / spline", fmt(r, 3), "≈ 4×",
                     "Section 2.3.4", None if r is None else r > 1.0))
    opt, nlp = m.optimal_setup, m.nlp
    o, ot = _v(opt.objective), _v(opt.objective_table_3_5)
    rows.append(_row("NLP objective (eq. (3.7)), found / Table 3.5 setup",
                     f"{fmt(o, 4)} / {fmt(ot, 4)}", "Table 3.5 setup", "Section 3.3",
                     None if o is None or ot is None else o <= ot))
    rows.append(_row("max stiffness at τ = 0, α = 0 (Table 3.5 setup / found)",
                     f"{fmt(opt.max_stiffness_zero_torque_alpha0, 3)} / "
                     f"{fmt(opt.max_stiffness_zero_torque_alpha0_found, 3)}",
                     "0.796", "Fig. 3.11", _close(opt.max_stiffness_zero_torque_alpha0, 0.796,
                                                  0.01)))
    rows.append(_row("NLP solve (IPOPT)", f"{fmt(nlp.status)}, {fmt(nlp.iterations)} it., "
                     f"{fmt(nlp.solve_time_s, 3)} s", "—",
                     f"{fmt(nlp.n_angles)} angles × {fmt(nlp.n_bins)} torque bins, smoothing "
                     f"{fmt(nlp.smoothing)}"))
    st = bio.stability
    for a1, v, th in ((0, st.a2_low, st.a2_low_thesis), (1, st.a2_high, st.a2_high_thesis)):
        rows.append(_row(f"Table 4.1: a2 for a1 = {a1}", fmt(v, 3), fmt(th, 3), "Table 4.1",
                         _close(v, th, 0.03)))
    f49 = bio.fig_4_9.fig_4_9()
    for key, label in (("stiffness_slow_load_mean", "slow load: mean K"),
                       ("stiffness_fast_load_mean", "fast load: mean K"),
                       ("stiffness_collision_mean", "collision: mean K"),
                       ("stiffness_pulses_max", "pulses: max K")):
        rows.append(_row(f"Fig. 4.9: {label} [N·m/rad]", fmt(f49[key], 3),
                         f"K_ref = {fmt(f49['stiffness_reference'])}", "Fig. 4.9"))
    if bio.chapter_3 is not None:
        surf = bio.chapter_3.surfaces
        th = surf.thesis_peak_max_stiffness
        for k, v in surf.peak_max_stiffness.items():
            rows.append(_row(f"Fig. 3.13: peak max stiffness, {k}", fmt(_v(v), 3),
                             fmt(th.get(k), 3) if k in th else "—", "Fig. 3.13",
                             _close(v, th.get(k), 0.05) if k in th else None))
    out.append(table(["quantity", "ours", "thesis", "source", "agrees"], rows,
                     "Acceptance numbers (agrees: within 0.01 of a position, 0.03 of an "
                     "activation, 0.05 of a normalised stiffness; NLP: no worse than the "
                     "thesis's setup)"))
    prow = []
    for k in ("L_off", "w_L0", "K_p"):
        prow.append([f"{k} (found)"] + [cell(fmt(v, 3), "num") for v in getattr(opt, k)])
        prow.append([f"{k} (Table 3.5)"] + [cell(fmt(v, 3), "num")
                                             for v in getattr(opt.table_3_5, k)])
    out.append(table(["parameter", "M1", "M2", "M3", "M4"], prow,
                     "Optimal four-muscle setup (Section 3.3): found by the NLP against "
                     "Table 3.5"))
    return out


# ---- figures ------------------------------------------------------------------------------


def muscle_figures(m: MuscleAnalysis, b: Builder) -> list[dict]:
    """The figures (and their headings) drawn from the muscle half of muscle.json: Figs.
    2.6-2.10, 2.14 and 3.11 (the page's part ``muscle``: :meth:`Builder.part`)."""
    with b.part("muscle"):
        return chapter_2_figures(m, b) + chapter_3_muscle_figures(m, b)


def bio_figures(bio: BioAnalysis, b: Builder) -> list[dict]:
    """The figures (and their headings) drawn from the bio half: Figs. 3.x-5.x after 3.11
    (the page's part ``bio``)."""
    with b.part("bio"):
        return chapter_3_bio_figures(bio, b) + chapter_4_figures(bio, b) + \
            drive_figures(bio.drive, b)


def _pair(blocks: list[dict]) -> dict:
    return {"type": "figures", "blocks": [b for b in blocks if b]}


def chapter_2_figures(m: MuscleAnalysis, b: Builder) -> list[dict]:
    out = [heading("Joint stiffness, torque and viscosity against angle (Section 2.3)")]
    ec = m.elbow_curves
    figs = [b.figure(fig.draw_forces, ec, size=(4.6, 3.1), figure="Fig. 2.6",
                     caption="Muscle forces of the antagonistic pair at full activation, "
                             "static case")]
    for key, fno, ylabel, what in (
            ("stiffness", "Fig. 2.7", "stiffness K [N·m/rad]", "Joint stiffness"),
            ("net_torque", "Fig. 2.8", "net torque [N·m]", "Net torque"),
            ("viscosity", "Fig. 2.9", "viscosity [N·m·s/rad]", "Joint viscosity")):
        figs.append(b.figure(fig.draw_angle_curves, AngleCurves(ec, key, ylabel),
                             size=(4.6, 3.1), figure=fno,
                             caption=f"{what} against the joint angle for perfect "
                                     "co-activation (a1 = a2; darkest: highest)"))
    out.append(_pair(figs))
    figs = [b.figure(fig.draw_regions, region_setups(m), size=(4.8, 3.2), figure="Fig. 2.10",
                     caption="Regions: active range of each muscle's force-length curve over "
                             "the joint angle, region 1 shaded, stiffness nodes dashed"),
            b.figure(fig.draw_node_errors, m.node_prediction, ncols=2, size=(5.6, 3.0),
                     figure="Fig. 2.14",
                     caption="Mean prediction error of the node positions against the "
                             "Gaussian force-length curve: (a) quadratic, (b) spline")]
    out.append(heading("Regions and stiffness nodes (Sections 2.3.3–2.3.4)"))
    out.append(_pair(figs))
    return out


def region_setups(m: MuscleAnalysis) -> tuple[RegionSetup, ...]:
    """Fig. 2.10's setups: Table 2.4's two columns (the node of the "node" column marked) and
    the first four-muscle setup of Table 3.2."""
    nodes = tuple(n.alpha for n in m.node_table_2_4.quadratic_nodes if n.exists)
    out = [RegionSetup(name.replace("_", " ").replace("table 2 4", "Table 2.4"), reg,
                       nodes if name.endswith("_node") and "no_node" not in name else ())
           for name, reg in m.regions.items()]
    for r in m.four_muscle_nodes[:1]:
        out.append(RegionSetup(f"four muscles ({r.setup})", r.regions,
                               (r.node.alpha,) if r.node.exists else ()))
    return tuple(out)


def chapter_3_muscle_figures(m: MuscleAnalysis, b: Builder) -> list[dict]:
    out = []
    ss = m.stiffness_surfaces
    found, t35 = ss.get("found"), ss.get("table_3_5")
    if found is not None:
        panels = [("(b) max stiffness, found setup", found.s_max),
                  ("(e) min stiffness, found setup", found.s_min)]
        if t35 is not None:
            panels += [("max stiffness, Table 3.5 setup", t35.s_max),
                       ("min stiffness, Table 3.5 setup", t35.s_min)]
        out.append(heading("Stiffness surfaces of the four-muscle setup (Section 3.3)"))
        out.append(b.figure(fig.draw_heatmaps,
                            Heatmaps(found.angles, found.torque_centres, tuple(panels), 2,
                                     "stiffness (normalised)"),
                            nrows=2 if t35 is not None else 1, ncols=2,
                            size=(7.4, 5.2 if t35 is not None else 2.9), figure="Fig. 3.11",
                            caption="Max and min stiffness over joint angle and torque (top "
                                    "views, blank: torque not reachable) with the optimal "
                                    "activations, for the setup found by the NLP and for "
                                    "Table 3.5's"))
    return out


def chapter_3_bio_figures(bio: BioAnalysis, b: Builder) -> list[dict]:
    out = []
    ch3 = bio.chapter_3
    if ch3 is None:
        return out
    surf = ch3.surfaces
    pieces = {"optimal": surf.optimal, **surf.strategies}
    panels = [(f"({row}{i + 1}) {n.replace('_', ' ')}: {'max' if key == 's_max' else 'min'}",
               getattr(p, key))
              for row, key in (("a", "s_max"), ("b", "s_min"))
              for i, (n, p) in enumerate(pieces.items())]
    out.append(b.figure(fig.draw_heatmaps,
                        Heatmaps(surf.angles, surf.torque_centres, tuple(panels), len(pieces),
                                 "stiffness (normalised)"),
                        nrows=2, ncols=len(pieces), size=(10.0, 4.4), figure=surf.figure,
                        caption="Max (top) and min (bottom) stiffness reached by the control "
                                "strategies (" + ", ".join(f"{k}: {v}" for k, v in
                                                           surf.panels.items())
                                + ") against the optimal surfaces"))
    if ch3.runs:
        out.append(heading("Concurrent torque/stiffness control (Sections 3.2–3.4)"))
        figs = [b.figure(fig.draw_series_panels, p, nrows=max(len(p.panels), 1), sharex=True,
                         size=(4.8, 1.4 * len(p.panels) + 0.5), figure=r.figure,
                         caption=f"{r.description}: torque and stiffness against their "
                                 "targets (dotted), activations")
                for r, p in ((r, chapter_3_panels(r)) for r in ch3.runs)]
        out.append(_pair(figs))
    return out


def _line(series: dict[str, Series], name: str, label: str | None = None, style: str = "line",
          color: str | None = None) -> Line | None:
    s = series.get(name)
    return None if s is None else Line(s.t, s.y, label or name, style, color)


def _target(series: dict[str, Series], prefix: str, value: float | None,
            label: str) -> Line | None:
    """A dotted level at ``value`` over the time span of the first series named ``prefix…``."""
    s = next((s for n, s in series.items() if n.startswith(prefix)), None)
    if s is None or not s.t or value is None:
        return None
    return Line((s.t[0], s.t[-1]), (value, value), label, "dotted", "0.4")


def _lines(*lines: Line | None) -> tuple[Line, ...]:
    return tuple(x for x in lines if x is not None)


def chapter_3_panels(run: ControlRun) -> Panels:
    s = by_name(run.series)
    tg = run.targets
    torque = _lines(*(_line(s, n, color=c) for n, c in (
        ("torque", "black"), ("torque_overflow", "black"), ("torque_inverse", "#c0392b"))),
        _target(s, "torque", tg.get("tau_des"), "τ_des"))
    stiff = _lines(*(_line(s, n, color=c) for n, c in (
        ("stiffness", "black"), ("stiffness_overflow", "black"),
        ("stiffness_inverse", "#c0392b"))), _target(s, "stiffness", tg.get("k_des"), "K_des"))
    acts = _lines(*(_line(s, n) for n in ("a1", "a2", "a3", "a4", "a_node")))
    panels = (Panel("torque", torque), Panel("stiffness", stiff), Panel("activation", acts))
    return Panels(tuple(p for p in panels if p.lines))


def chapter_4_figures(bio: BioAnalysis, b: Builder) -> list[dict]:
    out = []
    st = bio.stability
    if st.runs:
        out.append(heading("Stability of the loaded joint and bio-inspired position/stiffness "
                           "control (Chapter 4)"))
        panels = []
        for r in st.runs:
            s = by_name(r.series)
            lab = f"{r.label} activation (a1 = {fmt(r.a1, 3)}, a2 = {fmt(r.a2, 3)})"
            panels.append(Panel("α [rad]", _lines(_line(s, "alpha", "α")), lab))
            panels.append(Panel("K [N·m/rad]", _lines(_line(s, "stiffness", "stiffness (2.14)"))))
        figs = [b.figure(fig.draw_series_panels, Panels(tuple(panels)), nrows=len(panels),
                         sharex=True, size=(4.8, 1.3 * len(panels) + 0.6), figure=st.figure,
                         caption="Lever trajectory and stiffness for low and high activations; "
                                 "impulsive torque at t = 2 s (top of the thesis figure)"),
                b.figure(fig.draw_phase_portraits, st.runs, nrows=len(st.runs),
                         size=(4.2, 1.9 * len(st.runs) + 0.5), figure=f"{st.figure} (bottom)",
                         caption="Trajectories in the (α, ω) plane from (α0, ω0)")]
        out.append(_pair(figs))
    f49 = bio.fig_4_9
    if f49.series:
        s = by_name(f49.series)
        panels = (
            Panel("α [rad]", _lines(_line(s, "alpha_des", "α_des", "dashed", "0.5"),
                                    _line(s, "alpha", "α", "line", "black"))),
            Panel("torque [N·m]", _lines(_line(s, "tau_ext", "external", "line", "#c0392b"),
                                         _line(s, "tau_net", "net muscle", "line", "black"))),
            Panel("K [N·m/rad]", _lines(_line(s, "k_des", "K_des", "dashed", "0.5"),
                                        _line(s, "k_comp", "K computed", "line", "black"))),
            Panel("activation", _lines(_line(s, "a1"), _line(s, "a2"))))
        out.append(b.figure(fig.draw_series_panels, Panels(panels), nrows=4, sharex=True,
                            size=(7.4, 6.2), figure=f49.figure,
                            caption="Bio-inspired position/stiffness control of the elbow: "
                                    "free tracking, collision, hold, slow and fast loads, "
                                    "pulses"))
    return out


def drive_figures(dr: DriveExperiments | None, b: Builder) -> list[dict]:
    if dr is None or not dr.runs:
        return []
    ts, dur = dr.config.t_switch, dr.config.duration
    out = [heading("Experiments on the drive twin (Section 5.4)")]
    figs = []
    for r in dr.runs:
        s = by_name(r.series)
        panels = [
            Panel("torque [N·m]", _lines(_line(s, "tau_des", "τ_des", "dashed", "0.5"),
                                         _line(s, "tau_hat", "τ estimated", "line", "black"),
                                         _line(s, "disturbance", "disturbance", "line",
                                               "#c0392b"))),
            Panel("θ_L [rad]", _lines(_line(s, "theta_ref", "θ_des", "dashed", "0.5"),
                                      _line(s, "theta_l", "θ_L", "line", "black")))]
        if "k_comp" in s or "k_des" in s:
            panels.append(Panel("K [N·m/rad]", _lines(
                _line(s, "k_des", "K_des", "dashed", "0.5"),
                _line(s, "k_comp", "K computed", "line", "black"))))
        # numbers per joint angle (dict metrics) stay in the raw tables
        mtxt = "; ".join(f"{k.replace('_', ' ')} {fmt(v, 3)}" for k, v in r.metrics.items()
                         if isinstance(v, float))
        switched = bool(ts and dur) and any("kp_high" in k or "k25" in k for k in r.metrics)
        figs.append(b.figure(fig.draw_series_panels,
                             Panels(tuple(panels), (ts, dur) if switched else None),
                             nrows=len(panels), sharex=True,
                             size=(4.8, 1.35 * len(panels) + 0.7), figure=r.figure,
                             caption=f"{r.controller}, disturbance {r.disturbance}"
                                     + (f"; gains switched at t = {fmt(ts)} s (grey)"
                                        if switched else "")
                                     + (f" — {mtxt}" if mtxt else "")))
    out.append(_pair(figs))
    return out


# ---- the raw tables --------------------------------------------------------------------------


def generic(key: str, value) -> list[dict]:
    """A list of records → a table; a dict → scalars as a table and nested pieces recursively
    (the JSON form of the artifact's pieces, for the collapsed raw tables)."""
    caption = TABLES.get(key, key.replace("_", " "))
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
                out += generic(f"{key} › {k}", v)
        return out
    return [note(f"{caption}: {fmt(value)}")]
