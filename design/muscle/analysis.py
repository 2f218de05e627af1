"""All virtual-muscle analyses in one run: :class:`MuscleAnalysis`, the muscle half of
``muscle.json`` (:class:`design.bio.artifact.MuscleArtifact`).

Acceptance fields (computed, never copied): ``spline_knots``, ``node_table_2_4``,
``node_prediction``, ``optimal_setup``; the rest is report data (figs. 2.6-2.9, 2.10, 2.14, 3.11),
the closed-form/autodiff check and the NLP's status, iterations, time and smoothing study. Every
result is a :class:`sysid.serial.Record`.

May import: numpy, the other modules of :mod:`design.muscle`, :mod:`sysid.serial`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from design.muscle.config import CurvesConfig, MuscleConfig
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
    Node,
    NodePrediction,
    Regions,
    all_active_node_quadratic,
    find_nodes,
    node_1_exists_eq_2_22,
    node_prediction_study,
    regions,
    two_muscle_nodes_quadratic,
)
from design.muscle.optimal import OptimalSetup, solve_optimal_setup
from design.muscle.spline_fit import KnotFit, fit_all
from design.muscle.surfaces import (
    TABLE_3_5,
    GridEvaluator,
    SetupParams,
    StiffnessGrid,
    exact_surfaces,
    max_stiffness_at_torque,
    region_angles,
    torque_edges,
)
from sysid.serial import Record

Curve = tuple[float, ...]


def _floats(values) -> tuple[float, ...]:
    return tuple(float(v) for v in np.asarray(values, dtype=float).ravel())


@dataclass(frozen=True)
class Table26Check(Record):
    """Table 2.6 against the spline recomputed from Table 2.5's m = 6 knots."""

    power_coefficients_from_table_2_5_knots: tuple[tuple[float, ...], ...]
    printed: tuple[tuple[float, ...], ...]
    max_abs_value_diff_printed_vs_recomputed: float
    rms_printed: float


@dataclass(frozen=True)
class NodeTable(Record):
    """Table 2.4: the node of ``a1/a2 = ratio`` (quadratic curve, eqs. 2.19-2.22), the same
    setup with the Gaussian and the spline, and every node found."""

    ratio: float
    alpha: float
    exists: bool
    alpha_gaussian: float | None
    alpha_spline: float | None
    spline: str
    exists_eq_2_22_as_printed: bool
    quadratic_nodes: tuple[Node, ...]
    gaussian_nodes: tuple[Node, ...]
    spline_nodes: tuple[Node, ...]
    no_node_column: tuple[Node, ...]


@dataclass(frozen=True)
class FourMuscleNode(Record):
    """The all-active node of a Table 3.2 setup for one activation pattern (eqs. 3.1, 3.2)."""

    setup: str
    activations: tuple[float, ...]
    node: Node
    regions: Regions


@dataclass(frozen=True)
class OptimalSummary(Record):
    """The NLP's setup against Table 3.5's (Section 3.3, fig. 3.11): parameters, E with and
    without the unreachable-bin charge, reachable bins and the max stiffness at τ = 0, α = 0."""

    L_off: tuple[float, float, float, float]
    w_L0: tuple[float, float, float, float]
    K_p: tuple[float, float, float, float]
    objective: float
    objective_table_3_5: float
    max_stiffness_zero_torque_alpha0: float
    max_stiffness_zero_torque_alpha0_found: float
    unreachable_penalty: float
    objective_dropped_bins: float
    objective_dropped_bins_table_3_5: float
    reachable_bins: int
    reachable_bins_table_3_5: int
    n_angles: int
    n_bins: int
    table_3_5: SetupParams

    @property
    def params(self) -> SetupParams:
        return SetupParams(L_off=self.L_off, w_L0=self.w_L0, K_p=self.K_p)


@dataclass(frozen=True)
class BruteForce(Record):
    """E of the found and the Table 3.5 setups on the thesis's 0.1 activation grid, next to the
    exact (continuous-activation) E."""

    step: float
    patterns: int
    objective_found: float
    objective_table_3_5: float
    objective_dropped_bins_found: float
    objective_dropped_bins_table_3_5: float
    exact_objective_found: float
    exact_objective_table_3_5: float


@dataclass(frozen=True)
class ElbowCurves(Record):
    """Figs. 2.6-2.9 of the elbow: forces at full activation and, per co-activation ``a1 = a2``,
    stiffness, net torque and viscosity (closed form and eq. 2.15 as printed) against α."""

    alpha: Curve
    omega: float
    force_full_activation: dict[str, Curve]
    coactivation: tuple[float, ...]
    stiffness: tuple[Curve, ...]
    net_torque: tuple[Curve, ...]
    viscosity: tuple[Curve, ...]
    viscosity_eq_2_15_as_printed: tuple[Curve, ...]
    regions: Regions


@dataclass(frozen=True)
class CurveCheck(Record):
    """Max |closed form - casadi autodiff| of K and B for one force-length curve, and the
    scales they compare with."""

    stiffness_max_abs_diff: float
    viscosity_max_abs_diff: float
    stiffness_scale: float
    viscosity_scale: float


@dataclass(frozen=True)
class ClosedFormCheck(Record):
    """The closed forms against autodiff: per curve, and the literal eqs. (2.14), (2.15)·r and
    (3.5)."""

    curves: dict[str, CurveCheck]
    eq_2_14: float
    eq_2_15_times_r: float
    eq_3_5: float


@dataclass(frozen=True)
class MuscleAnalysis(Record):
    """Everything the virtual-muscle analyses compute (the muscle half of ``muscle.json``)."""

    spline_knots: tuple[KnotFit, ...]
    table_2_6: Table26Check
    node_table_2_4: NodeTable
    regions: dict[str, Regions]
    four_muscle_nodes: tuple[FourMuscleNode, ...]
    node_prediction: NodePrediction
    optimal_setup: OptimalSummary
    nlp: OptimalSetup
    brute_force: BruteForce
    stiffness_surfaces: dict[str, StiffnessGrid]
    elbow_curves: ElbowCurves
    closed_form_check: ClosedFormCheck
    config: MuscleConfig
    timings_s: dict[str, float]


def elbow_curves(cfg: CurvesConfig) -> ElbowCurves:
    """Figs. 2.6-2.9 for the elbow (Tables 2.2, 2.3, quadratic curve): forces at full
    activation, and stiffness, net torque and viscosity against angle for co-activation."""
    joint = elbow()
    alpha = np.linspace(cfg.alpha_min, cfg.alpha_max, cfg.n_points)
    f1, f2 = joint.muscle_forces(alpha, 0.0, [1.0, 1.0])
    co = tuple(float(a) for a in cfg.coactivations)
    return ElbowCurves(
        alpha=_floats(alpha), omega=float(cfg.omega),
        force_full_activation={"M1": _floats(f1), "M2": _floats(f2)}, coactivation=co,
        stiffness=tuple(_floats(joint.stiffness(alpha, cfg.omega, [a, a])) for a in co),
        net_torque=tuple(_floats(joint.net_torque(alpha, cfg.omega, [a, a])) for a in co),
        viscosity=tuple(_floats(joint.viscosity(alpha, cfg.omega, [a, a])) for a in co),
        viscosity_eq_2_15_as_printed=tuple(
            _floats(viscosity_eq_2_15_as_printed(joint, alpha, cfg.omega, a, a)) for a in co),
        regions=regions(joint))


def closed_form_check(*, seed: int = 0, n: int = 200) -> ClosedFormCheck:
    """Max |closed form - casadi autodiff| of K and B for every curve, and of the literal
    eqs. (2.14), (2.15)·r, (3.5) against autodiff (random angles, speeds, activations)."""
    rng = np.random.default_rng(seed)
    curves = {}
    joint = elbow()
    al = rng.uniform(-1.0, 1.0, n)
    om = rng.uniform(-2.0, 2.0, n)
    a = rng.uniform(0.0, 1.0, (2, n))
    for curve in (QuadraticCurve(), GaussianCurve(), SplineCurve.clamped(TABLE_2_5[6][0])):
        j = joint.with_curve(curve)
        sym = j.symbolic()
        k_ad = evaluate_symbolic(sym.stiffness, al, om, a)
        b_ad = evaluate_symbolic(sym.viscosity, al, om, a)
        curves[curve.name] = CurveCheck(
            stiffness_max_abs_diff=float(np.max(np.abs(j.stiffness(al, om, a) - k_ad))),
            viscosity_max_abs_diff=float(np.max(np.abs(j.viscosity(al, om, a) - b_ad))),
            stiffness_scale=float(np.max(np.abs(k_ad))),
            viscosity_scale=float(np.max(np.abs(b_ad))))
    sym = joint.symbolic()
    k_ad = evaluate_symbolic(sym.stiffness, al, om, a)
    b_ad = evaluate_symbolic(sym.viscosity, al, om, a)
    eq_2_14 = float(np.max(np.abs(stiffness_eq_2_14(joint, al, om, a[0], a[1]) - k_ad)))
    eq_2_15 = float(np.max(np.abs(
        joint.r * viscosity_eq_2_15_as_printed(joint, al, om, a[0], a[1]) - b_ad)))
    four = four_muscle_setup(L_off=TABLE_3_5[:4], w_L0=TABLE_3_5[4:8])
    a4 = rng.uniform(0.0, 1.0, (4, n))
    al4 = rng.uniform(-math.pi / 2, math.pi / 2, n)
    k4 = evaluate_symbolic(four.symbolic().stiffness, al4, 0.0 * al4, a4)
    eq_3_5 = float(np.max(np.abs(stiffness_eq_3_5(four, al4, a4) - k4)))
    return ClosedFormCheck(curves=curves, eq_2_14=eq_2_14, eq_2_15_times_r=eq_2_15,
                           eq_3_5=eq_3_5)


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
    table_2_6 = Table26Check(
        power_coefficients_from_table_2_5_knots=tuple(
            tuple(r) for r in table_spline.power_coefficients()),
        printed=tuple(tuple(float(v) for v in r) for r in TABLE_2_6),
        max_abs_value_diff_printed_vs_recomputed=float(
            np.max(np.abs(printed.value_x(x) - table_spline.value_x(x)))),
        rms_printed=printed.rms_error())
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

    node_table = NodeTable(
        ratio=float(nc.ratio), alpha=quad[0].alpha, exists=quad[0].exists,
        alpha_gaussian=region1(g_nodes), alpha_spline=region1(s_nodes), spline=spl_label,
        exists_eq_2_22_as_printed=node_1_exists_eq_2_22(node_setup, nc.ratio),
        quadratic_nodes=quad, gaussian_nodes=g_nodes, spline_nodes=s_nodes,
        no_node_column=two_muscle_nodes_quadratic(no_node, nc.ratio))
    four_nodes = []
    for label, loff, w in (("table_3_2_no_node", (0.0, -0.025, 0.0, 0.0), (0.5, 0.5, 0.8, 1.0)),
                           ("table_3_2_node", (0.0, 0.0, -0.025, 0.0), (0.5, 0.8, 0.5, 1.0))):
        s4 = four_muscle_setup(L_off=loff, w_L0=w, K_p=(2.0,) * 4)
        for act in ((1.0, 1.0, 1.0, 1.0), (1.0, 1.0, 0.2, 0.6)):
            four_nodes.append(FourMuscleNode(setup=label, activations=act,
                                             node=all_active_node_quadratic(s4, act),
                                             regions=regions(s4)))
    reg = {"table_2_4_node": regions(node_setup), "table_2_4_no_node": regions(no_node)}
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
    found = opt.params.vector
    ex_found = exact_surfaces(found, angles, edges)
    ex_t35 = exact_surfaces(TABLE_3_5, angles, edges)
    gr_found = grid.surfaces(found)
    gr_t35 = grid.surfaces(TABLE_3_5)
    upen = oc.unreachable_penalty
    optimal = OptimalSummary(
        L_off=opt.params.L_off, w_L0=opt.params.w_L0, K_p=opt.params.K_p,
        objective=opt.objective, objective_table_3_5=ex_t35.objective_with(upen),
        max_stiffness_zero_torque_alpha0=max_stiffness_at_torque(TABLE_3_5, 0.0, 0.0),
        max_stiffness_zero_torque_alpha0_found=max_stiffness_at_torque(found, 0.0, 0.0),
        unreachable_penalty=float(upen), objective_dropped_bins=ex_found.objective,
        objective_dropped_bins_table_3_5=ex_t35.objective,
        reachable_bins=int(ex_found.reachable.sum()),
        reachable_bins_table_3_5=int(ex_t35.reachable.sum()),
        n_angles=int(oc.n_angles), n_bins=len(edges) - 1, table_3_5=SetupParams.of(TABLE_3_5))
    brute = BruteForce(
        step=float(grid.step), patterns=int(grid.patterns.shape[0]),
        objective_found=gr_found.objective_with(upen),
        objective_table_3_5=gr_t35.objective_with(upen),
        objective_dropped_bins_found=gr_found.objective,
        objective_dropped_bins_table_3_5=gr_t35.objective,
        exact_objective_found=ex_found.objective_with(upen),
        exact_objective_table_3_5=ex_t35.objective_with(upen))
    surf_angles = region_angles(oc.surface_angles)
    surfaces = {"found": exact_surfaces(found, surf_angles, edges).grid(),
                "table_3_5": exact_surfaces(TABLE_3_5, surf_angles, edges).grid(),
                "table_3_5_brute_force": GridEvaluator(surf_angles, edges).surfaces(
                    TABLE_3_5).grid()}
    timings["surfaces"] = time.perf_counter() - t0

    # 5. report curves and the closed-form/autodiff check
    t0 = time.perf_counter()
    say("muscle: curves and closed-form check")
    curves = elbow_curves(config.curves)
    check = closed_form_check()
    timings["curves"] = time.perf_counter() - t0

    return MuscleAnalysis(
        spline_knots=fits, table_2_6=table_2_6, node_table_2_4=node_table, regions=reg,
        four_muscle_nodes=tuple(four_nodes), node_prediction=pred, optimal_setup=optimal,
        nlp=opt, brute_force=brute, stiffness_surfaces=surfaces, elbow_curves=curves,
        closed_form_check=check, config=config, timings_s=timings)
