"""All virtual-muscle analyses in one run; ``MuscleAnalysis.to_dict()`` is ``muscle.json``.

Acceptance keys (computed, never copied): ``spline_knots``, ``node_table_2_4``,
``node_prediction``, ``optimal_setup``; the rest is report data (figs. 2.6-2.9, 2.10, 2.14, 3.11),
the closed-form/autodiff check and the NLP's status, iterations, time and smoothing study.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from design.muscle.config import MuscleConfig
from design.muscle.curves import TABLE_2_5, TABLE_2_6, GaussianCurve, QuadraticCurve, SplineCurve
from design.muscle.model import (
    elbow,
    evaluate_symbolic,
    four_muscle_setup,
    stiffness_eq_2_14,
    stiffness_eq_3_5,
    two_muscle_setup,
    viscosity_eq_2_15_as_printed,
)
from design.muscle.nodes import (
    all_active_node_quadratic,
    find_nodes,
    node_1_exists_eq_2_22,
    node_prediction_study,
    regions,
    two_muscle_nodes_quadratic,
)
from design.muscle.optimal import (
    TABLE_3_5,
    GridEvaluator,
    exact_surfaces,
    max_stiffness_at_torque,
    region_angles,
    solve_optimal_setup,
    split,
    torque_edges,
)
from design.muscle.spline_fit import fit_all
from sysid.serial import plain as _plain


@dataclass(frozen=True)
class MuscleAnalysis:
    """Everything ``jointlab muscle`` writes. Fields are JSON-plain already."""

    spline_knots: list
    table_2_6: dict
    node_table_2_4: dict
    regions: dict
    four_muscle_nodes: list
    node_prediction: dict
    optimal_setup: dict
    nlp: dict
    brute_force: dict
    stiffness_surfaces: dict
    elbow_curves: dict
    closed_form_check: dict
    config: dict
    timings_s: dict

    def to_dict(self) -> dict:
        return {"spline_knots": self.spline_knots, "table_2_6": self.table_2_6,
                "node_table_2_4": self.node_table_2_4, "regions": self.regions,
                "four_muscle_nodes": self.four_muscle_nodes,
                "node_prediction": self.node_prediction, "optimal_setup": self.optimal_setup,
                "nlp": self.nlp, "brute_force": self.brute_force,
                "stiffness_surfaces": self.stiffness_surfaces, "elbow_curves": self.elbow_curves,
                "closed_form_check": self.closed_form_check, "config": self.config,
                "timings_s": self.timings_s}


def elbow_curves(cfg) -> dict:
    """Figs. 2.6-2.9 for the elbow (Tables 2.2, 2.3, quadratic curve): forces at full
    activation, and stiffness, net torque and viscosity against angle for co-activation."""
    joint = elbow()
    alpha = np.linspace(cfg.alpha_min, cfg.alpha_max, cfg.n_points)
    f1, f2 = joint.muscle_forces(alpha, 0.0, [1.0, 1.0])
    out = {"alpha": alpha, "omega": cfg.omega, "force_full_activation": {"M1": f1, "M2": f2},
           "coactivation": list(cfg.coactivations), "stiffness": [], "net_torque": [],
           "viscosity": [], "viscosity_eq_2_15_as_printed": []}
    for a in cfg.coactivations:
        out["stiffness"].append(joint.stiffness(alpha, cfg.omega, [a, a]))
        out["net_torque"].append(joint.net_torque(alpha, cfg.omega, [a, a]))
        out["viscosity"].append(joint.viscosity(alpha, cfg.omega, [a, a]))
        out["viscosity_eq_2_15_as_printed"].append(
            viscosity_eq_2_15_as_printed(joint, alpha, cfg.omega, a, a))
    out["regions"] = regions(joint).to_dict()
    return out


def closed_form_check(*, seed: int = 0, n: int = 200) -> dict:
    """Max |closed form - casadi autodiff| of K and B for every curve, and of the literal
    eqs. (2.14), (2.15)·r, (3.5) against autodiff (random angles, speeds, activations)."""
    rng = np.random.default_rng(seed)
    out = {}
    joint = elbow()
    al = rng.uniform(-1.0, 1.0, n)
    om = rng.uniform(-2.0, 2.0, n)
    a = rng.uniform(0.0, 1.0, (2, n))
    for curve in (QuadraticCurve(), GaussianCurve(), SplineCurve.clamped(TABLE_2_5[6][0])):
        j = joint.with_curve(curve)
        sym = j.symbolic()
        k_ad = evaluate_symbolic(sym.stiffness, al, om, a)
        b_ad = evaluate_symbolic(sym.viscosity, al, om, a)
        out[curve.name] = {
            "stiffness_max_abs_diff": float(np.max(np.abs(j.stiffness(al, om, a) - k_ad))),
            "viscosity_max_abs_diff": float(np.max(np.abs(j.viscosity(al, om, a) - b_ad))),
            "stiffness_scale": float(np.max(np.abs(k_ad))),
            "viscosity_scale": float(np.max(np.abs(b_ad)))}
    sym = joint.symbolic()
    k_ad = evaluate_symbolic(sym.stiffness, al, om, a)
    b_ad = evaluate_symbolic(sym.viscosity, al, om, a)
    out["eq_2_14"] = float(np.max(np.abs(stiffness_eq_2_14(joint, al, om, a[0], a[1]) - k_ad)))
    out["eq_2_15_times_r"] = float(np.max(np.abs(
        joint.r * viscosity_eq_2_15_as_printed(joint, al, om, a[0], a[1]) - b_ad)))
    four = four_muscle_setup(L_off=TABLE_3_5[:4], w_L0=TABLE_3_5[4:8])
    a4 = rng.uniform(0.0, 1.0, (4, n))
    al4 = rng.uniform(-math.pi / 2, math.pi / 2, n)
    k4 = evaluate_symbolic(four.symbolic().stiffness, al4, 0.0 * al4, a4)
    out["eq_3_5"] = float(np.max(np.abs(stiffness_eq_3_5(four, al4, a4) - k4)))
    return out


def _spline_for_prediction(cfg: MuscleConfig, fits) -> tuple[SplineCurve, str]:
    kind = cfg.node_prediction.spline
    if kind == "table_2_6":
        return SplineCurve.table_2_6(), "table_2_6"
    if kind == "table_2_5":
        return SplineCurve.clamped(TABLE_2_5[6][0]), "table_2_5 m=6 knots"
    fit = next(f for f in fits if f.m == cfg.node_prediction.spline_m)
    return fit.spline, f"fitted m={fit.m}"


def run_muscle_analyses(config: MuscleConfig, *,
                        progress: Callable[[str], None] | None = None) -> MuscleAnalysis:
    """Run every analysis of the "Virtual muscles" issue with the settings in ``config``."""
    say = progress or (lambda _msg: None)
    timings = {}

    # 1. spline knots (Section 2.3.3, Table 2.5)
    t0 = time.perf_counter()
    say("muscle: spline knot optimisation (Table 2.5)")
    sc = config.spline
    fits = fit_all(sc.m, n_points=sc.n_points, n_random=sc.random_starts,
                   split_spread=sc.split_spread, seed=sc.seed)
    table_spline = SplineCurve.clamped(TABLE_2_5[6][0])
    printed = SplineCurve.table_2_6()
    x = np.linspace(0.25, 1.75, 1000)
    table_2_6 = {
        "power_coefficients_from_table_2_5_knots": table_spline.power_coefficients(),
        "printed": [list(r) for r in TABLE_2_6],
        "max_abs_value_diff_printed_vs_recomputed":
            float(np.max(np.abs(printed.value_x(x) - table_spline.value_x(x)))),
        "rms_printed": printed.rms_error(),
    }
    timings["spline_knots"] = time.perf_counter() - t0

    # 2. nodes of Table 2.4 (Section 2.3.2)
    t0 = time.perf_counter()
    say("muscle: stiffness nodes (Table 2.4)")
    nc = config.nodes
    node_setup = two_muscle_setup()                              # "Node occurrence" column
    quad = two_muscle_nodes_quadratic(node_setup, nc.ratio)
    pattern = [nc.ratio, 1.0]
    g_nodes = find_nodes(node_setup.with_curve(GaussianCurve()), pattern, n_grid=nc.n_grid)
    spl, spl_label = _spline_for_prediction(config, fits)
    s_nodes = find_nodes(node_setup.with_curve(spl), pattern, n_grid=nc.n_grid)
    no_node = two_muscle_setup(L_off=(0.0, -0.3))                # "No node occurrence" column

    def region1(nodes):
        xs = [n.alpha for n in nodes if n.region == 1]
        return xs[0] if xs else None

    node_table = {
        "ratio": nc.ratio, "alpha": quad[0].alpha, "exists": quad[0].exists,
        "alpha_gaussian": region1(g_nodes), "alpha_spline": region1(s_nodes),
        "spline": spl_label, "exists_eq_2_22_as_printed": node_1_exists_eq_2_22(node_setup,
                                                                                nc.ratio),
        "quadratic_nodes": [n.to_dict() for n in quad],
        "gaussian_nodes": [n.to_dict() for n in g_nodes],
        "spline_nodes": [n.to_dict() for n in s_nodes],
        "no_node_column": [n.to_dict() for n in two_muscle_nodes_quadratic(no_node, nc.ratio)],
    }
    four_nodes = []
    for label, loff, w in (("table_3_2_no_node", (0.0, -0.025, 0.0, 0.0), (0.5, 0.5, 0.8, 1.0)),
                           ("table_3_2_node", (0.0, 0.0, -0.025, 0.0), (0.5, 0.8, 0.5, 1.0))):
        s4 = four_muscle_setup(L_off=loff, w_L0=w, K_p=(2.0,) * 4)
        for act in ((1.0, 1.0, 1.0, 1.0), (1.0, 1.0, 0.2, 0.6)):
            four_nodes.append({"setup": label, "activations": list(act),
                               "node": all_active_node_quadratic(s4, act).to_dict(),
                               "regions": regions(s4).to_dict()})
    reg = {"table_2_4_node": regions(node_setup).to_dict(),
           "table_2_4_no_node": regions(no_node).to_dict()}
    timings["nodes"] = time.perf_counter() - t0

    # 3. node prediction (Section 2.3.4, Table 2.7)
    t0 = time.perf_counter()
    say("muscle: node prediction study (Table 2.7)")
    pc = config.node_prediction
    pred = node_prediction_study(spl, n_c1=pc.c1_values, n_w=pc.w_values,
                                 n_loff=pc.l_off_values, n_grid=pc.n_grid, spline_label=spl_label)
    timings["node_prediction"] = time.perf_counter() - t0

    # 4. the optimal four-muscle setup (Section 3.3)
    t0 = time.perf_counter()
    say("muscle: four-muscle NLP (Section 3.3)")
    oc = config.optimal_setup
    opt = solve_optimal_setup(n_angles=oc.n_angles, eps=oc.smoothing,
                              n_random=oc.random_starts, n_screen=oc.screen, seed=oc.seed,
                              include_table_3_5_start=oc.include_table_3_5_start,
                              include_table_3_4_start=oc.include_table_3_4_start,
                              max_iter=oc.max_iter, coarse_angles=oc.coarse_angles,
                              coarse_max_iter=oc.coarse_max_iter,
                              refine_best=oc.refine_best, continuation=oc.continuation,
                              smoothing_study=oc.smoothing_study,
                              unreachable_penalty=oc.unreachable_penalty, progress=say)
    timings["nlp"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    angles = region_angles(oc.n_angles)
    edges = torque_edges()
    grid = GridEvaluator(angles, edges)
    found = np.asarray(opt.params)
    ex_found = exact_surfaces(found, angles, edges)
    ex_t35 = exact_surfaces(TABLE_3_5, angles, edges)
    gr_found = grid.surfaces(found)
    gr_t35 = grid.surfaces(TABLE_3_5)
    k0 = max_stiffness_at_torque(TABLE_3_5, 0.0, 0.0)
    upen = oc.unreachable_penalty
    optimal = {**split(found), "objective": opt.objective,
               "objective_table_3_5": ex_t35.objective_with(upen),
               "max_stiffness_zero_torque_alpha0": k0,
               "max_stiffness_zero_torque_alpha0_found": max_stiffness_at_torque(found, 0.0, 0.0),
               "unreachable_penalty": upen,
               "objective_dropped_bins": ex_found.objective,
               "objective_dropped_bins_table_3_5": ex_t35.objective,
               "reachable_bins": int(ex_found.reachable.sum()),
               "reachable_bins_table_3_5": int(ex_t35.reachable.sum()),
               "n_angles": oc.n_angles, "n_bins": len(edges) - 1, "table_3_5": split(TABLE_3_5)}
    brute = {"step": grid.step, "patterns": int(grid.patterns.shape[0]),
             "objective_found": gr_found.objective_with(upen),
             "objective_table_3_5": gr_t35.objective_with(upen),
             "objective_dropped_bins_found": gr_found.objective,
             "objective_dropped_bins_table_3_5": gr_t35.objective,
             "exact_objective_found": ex_found.objective_with(upen),
             "exact_objective_table_3_5": ex_t35.objective_with(upen)}
    surf_angles = region_angles(oc.surface_angles)
    surfaces = {"found": exact_surfaces(found, surf_angles, edges).to_dict(),
                "table_3_5": exact_surfaces(TABLE_3_5, surf_angles, edges).to_dict(),
                "table_3_5_brute_force": GridEvaluator(surf_angles, edges).surfaces(
                    TABLE_3_5).to_dict()}
    nlp = {k: v for k, v in opt.to_dict().items() if k not in ("L_off", "w_L0", "K_p")}
    timings["surfaces"] = time.perf_counter() - t0

    # 5. report curves and the closed-form/autodiff check
    t0 = time.perf_counter()
    say("muscle: curves and closed-form check")
    curves = elbow_curves(config.curves)
    check = closed_form_check()
    timings["curves"] = time.perf_counter() - t0

    return MuscleAnalysis(
        spline_knots=_plain([f.to_dict() for f in fits]), table_2_6=_plain(table_2_6),
        node_table_2_4=_plain(node_table), regions=_plain(reg),
        four_muscle_nodes=_plain(four_nodes), node_prediction=_plain(pred.to_dict()),
        optimal_setup=_plain(optimal), nlp=_plain(nlp),
        brute_force=_plain(brute),
        stiffness_surfaces=_plain(surfaces), elbow_curves=_plain(curves),
        closed_form_check=_plain(check), config=_plain(config.to_dict()),
        timings_s=_plain(timings))
