"""The torque/stiffness strategies on the optimal four-muscle setup (thesis Section 3.4):
basic, activation overflow and the inverse model (open and closed loop), their stiffness
surfaces against the optimal ones (Fig. 3.13) and their response times (Fig. 3.17).

May import: numpy, :mod:`design.bio.common`, :mod:`design.bio.clamped`,
:mod:`design.muscle`, :mod:`sysid.serial`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from design.bio.clamped import (
    TABLE_3_6,
    ClampedCase,
    ControlRun,
    TorqueStiffnessGains,
    euler_newton,
    optimal_setup,
    simulate_clamped_cases,
)
from design.bio.common import Claim, Integrator, Series
from design.muscle.optimal import TABLE_3_5
from design.muscle.surfaces import Grid, exact_surfaces, grid_of, torque_edges
from sysid.serial import Record

# --- strategies on the optimal setup --------------------------------------------------------------

STRATEGIES = {
    "basic": ("dedicated", "none", TABLE_3_6["basic"]),
    "overflow": ("overflow", "none", TABLE_3_6["overflow"]),
    "inverse_open_loop": ("overflow", "open_loop", TABLE_3_6["inverse"]),
    "inverse_closed_loop": ("overflow", "closed_loop", TABLE_3_6["inverse"]),
}
FIG_3_13_PANELS = {"optimal": "a1-d1", "basic": "a2-d2", "overflow": "a3-d3",
                   "inverse_open_loop": "a4-d4", "inverse_closed_loop": "a5-d5"}
#: Fig. 3.13's printed peaks of the max stiffness.
THESIS_PEAK_MAX_STIFFNESS = {"optimal": 0.8, "basic": 0.68}


@dataclass(frozen=True)
class SurfacePair(Record):
    """Max and min stiffness per (angle, torque bin); None where the torque target was missed
    by more than half a bin (or, for the optimal pair, is not reachable)."""

    s_max: Grid
    s_min: Grid


@dataclass(frozen=True)
class StrategySurfaces(Record):
    """Fig. 3.13: achieved max/min stiffness per (angle, torque bin) for each strategy against
    the optimal surfaces; the peaks, the coverage of the optimal bins and the claims."""

    angles: tuple[float, ...]
    torque_centres: tuple[float, ...]
    optimal: SurfacePair
    strategies: dict[str, SurfacePair]
    peak_max_stiffness: dict[str, float]
    coverage_of_optimal_bins: dict[str, float]
    claims: tuple[Claim, ...]
    integrator: Integrator
    figure: str = "Fig. 3.13"
    panels: dict[str, str] = field(default_factory=lambda: dict(FIG_3_13_PANELS))
    thesis_peak_max_stiffness: dict[str, float] = field(
        default_factory=lambda: dict(THESIS_PEAK_MAX_STIFFNESS))


def strategy_surfaces(*, n_angles: int = 13, torque_limit: float = 1.0, duration: float = 10.0,
                      dt: float = 0.01) -> StrategySurfaces:
    """Fig. 3.13 over region 1 (``n_angles`` angles in [-π/2, π/2]) and the torque bins of
    width 0.1 within ±``torque_limit`` (the dash-dotted working range): every reachable optimal
    (S_max, S_min) with the bin centre as τ_des is a step target, run for ``duration``."""
    cases, finish = _surface_runs(n_angles=n_angles, torque_limit=torque_limit,
                                  duration=duration, dt=dt)
    return finish(simulate_clamped_cases(cases, duration=duration, dt=dt))


def strategy_studies(*, n_angles: int = 13) -> tuple[StrategySurfaces, ControlRun]:
    """Fig. 3.13 (:func:`strategy_surfaces`) and Fig. 3.17 (:func:`response_time_comparison`)
    with their defaults, their clamped runs in one time loop (each case with its own step and
    length, :class:`ClampedCase`): the same numbers as the two calls."""
    surf_cases, surf = _surface_runs(n_angles=n_angles)
    rise_cases, rise = _response_runs()
    outs = simulate_clamped_cases(surf_cases + rise_cases, duration=10.0, dt=0.01)
    return surf(outs[:len(surf_cases)]), rise(outs[len(surf_cases):])


def _surface_runs(*, n_angles: int = 13, torque_limit: float = 1.0, duration: float = 10.0,
                  dt: float = 0.01) -> tuple[list[ClampedCase], Callable]:
    """Fig. 3.13's clamped cases (each with ``dt`` and ``duration``) and the function that
    makes :class:`StrategySurfaces` of their results."""
    setup = optimal_setup()
    angles = np.linspace(-math.pi / 2, math.pi / 2, n_angles)
    edges_all = torque_edges()
    opt = exact_surfaces(TABLE_3_5, angles, edges_all)
    centres_all = 0.5 * (edges_all[1:] + edges_all[:-1])
    keep = np.abs(centres_all) < torque_limit
    centres = centres_all[keep]
    smax = np.where(opt.reachable, opt.s_max, np.nan)[:, keep]
    smin = np.where(opt.reachable, opt.s_min, np.nan)[:, keep]
    A, C = np.meshgrid(angles, centres, indexing="ij")
    # the four strategies x (S_max, S_min) targets: one batch, one loop over the steps
    cases, keys = [], []
    for name, (dist, ff, gains) in STRATEGIES.items():
        g = TorqueStiffnessGains.of(*gains)
        for target in (smax, smin):
            m = np.isfinite(target)
            cases.append(ClampedCase(setup, A[m], C[m], target[m], g, dist, ff, dt=dt,
                                     duration=duration, record=False))
            keys.append((name, target))
    return cases, lambda outs: _surfaces(outs, keys, angles, centres, C, smax, smin, dt)


def _surfaces(outs, keys, angles, centres, C, smax, smin, dt) -> StrategySurfaces:
    """Fig. 3.13's StrategySurfaces from the results of its cases (:func:`_surface_runs`)."""
    surfaces, peaks, coverage = {}, {"optimal": float(np.nanmax(smax))}, {}
    ok_opt = np.isfinite(smax)
    res_of: dict[str, list[np.ndarray]] = {}
    for (name, target), out in zip(keys, outs, strict=True):
        m = np.isfinite(target)
        ach = np.full(target.shape, np.nan)
        good = np.abs(out["tau"] - C[m]) <= 0.05
        ach[m] = np.where(good, out["k"], np.nan)
        res_of.setdefault(name, []).append(ach)
    for name, res in res_of.items():
        surfaces[name] = tuple(res)
        peaks[name] = float(np.nanmax(res[0])) if np.any(np.isfinite(res[0])) else math.nan
        coverage[name] = float(np.isfinite(res[0])[ok_opt].mean())
    claims = (
        Claim("Fig. 3.13(a1): the optimal max stiffness peaks near 0.8 (|peak - 0.8|)",
              abs(peaks["optimal"] - 0.8), 0.02, "<"),
        Claim("Fig. 3.13(a2): the basic controller's max stiffness peaks below the optimal "
              "(peak basic / optimal; thesis 0.68/0.8 = 0.85)",
              peaks["basic"] / peaks["optimal"], 1.0, "<"),
        Claim("Fig. 3.13(a2): the basic controller's peak is near the thesis's 0.68 "
              "(|peak - 0.68|)", abs(peaks["basic"] - 0.68), 0.05, "<"),
        Claim("Fig. 3.13(a2): the basic controller misses torque bins that the optimal setup "
              "reaches (coverage of the optimal bins)", coverage["basic"], 1.0, "<"),
        Claim("Fig. 3.13(a3): overflow covers more of the working range than basic (coverage "
              "overflow - basic)", coverage["overflow"] - coverage["basic"], 0.0, ">"),
        Claim("Fig. 3.13(a5): closed loop with inverse model and overflow is close to optimal "
              "(peak / optimal)", peaks["inverse_closed_loop"] / peaks["optimal"], 0.95, ">"),
    )
    return StrategySurfaces(
        angles=tuple(float(a) for a in angles), torque_centres=tuple(float(c) for c in centres),
        optimal=SurfacePair(s_max=grid_of(smax), s_min=grid_of(smin)),
        strategies={k: SurfacePair(s_max=grid_of(v[0]), s_min=grid_of(v[1]))
                    for k, v in surfaces.items()},
        peak_max_stiffness=peaks, coverage_of_optimal_bins=coverage, claims=claims,
        integrator=euler_newton(dt))


def response_time_comparison(*, dt: float = 5e-3, duration: float = 6.0) -> ControlRun:
    """Fig. 3.17: τ_des = 0.5, K_des = 0.8 at α = 0, overflow against inverse model + overflow
    (closed loop), Table 3.6 gains. Rise time = first time within 10 % of the final value."""
    cases, finish = _response_runs(dt=dt, duration=duration)
    return finish(simulate_clamped_cases(cases, duration=duration, dt=dt))


def _response_runs(*, dt: float = 5e-3, duration: float = 6.0
                   ) -> tuple[list[ClampedCase], Callable]:
    """Fig. 3.17's two recorded clamped cases (each with ``dt`` and ``duration``) and the
    function that makes its :class:`ControlRun` of their results."""
    setup = optimal_setup()
    names = ("overflow", "inverse_closed_loop")
    cases = [ClampedCase(setup, 0.0, 0.5, 0.8, TorqueStiffnessGains.of(*STRATEGIES[n][2]),
                         STRATEGIES[n][0], STRATEGIES[n][1], dt=dt, duration=duration,
                         record=True) for n in names]
    return cases, lambda outs: _response_run(
        {n: r["series"] for n, r in zip(names, outs, strict=True)}, dt)


def _response_run(out: dict, dt: float) -> ControlRun:
    """Fig. 3.17's ControlRun from the series of its two cases (:func:`_response_runs`)."""
    def rise(t, y):
        yf = y[-1]
        idx = np.flatnonzero(np.abs(y - yf) <= 0.1 * abs(yf))
        return float(t[idx[0]])

    t = out["overflow"]["t"]
    k_o, k_i = out["overflow"]["k"][:, 0], out["inverse_closed_loop"]["k"][:, 0]
    tau_o, tau_i = out["overflow"]["tau"][:, 0], out["inverse_closed_loop"]["tau"][:, 0]
    r_o, r_i = rise(t, k_o), rise(t, k_i)
    final = {"stiffness_rise_time_overflow_s": r_o, "stiffness_rise_time_inverse_s": r_i,
             "torque_rise_time_overflow_s": rise(t, tau_o),
             "torque_rise_time_inverse_s": rise(t, tau_i),
             "final_stiffness_overflow": float(k_o[-1]),
             "final_stiffness_inverse": float(k_i[-1]),
             "final_torque_overflow": float(tau_o[-1]), "final_torque_inverse": float(tau_i[-1])}
    claims = (
        Claim("Fig. 3.17: the inverse model makes the stiffness response faster (rise-time "
              "ratio inverse/overflow)", r_i / r_o, 1.0, "<"),
        Claim("Fig. 3.17: K_des = 0.8 is not reached by either strategy (max final K)",
              max(k_o[-1], k_i[-1]), 0.8, "<"),
        Claim("Fig. 3.17: the torque target 0.5 is reached by both (max relative error)",
              max(abs(tau_o[-1] - 0.5), abs(tau_i[-1] - 0.5)) / 0.5, 0.05, "<"),
    )
    series = (Series.of("stiffness_overflow", "1", t, k_o),
              Series.of("stiffness_inverse", "1", t, k_i),
              Series.of("torque_overflow", "1", t, tau_o),
              Series.of("torque_inverse", "1", t, tau_i))
    return ControlRun(figure="Fig. 3.17", description="response time at alpha = 0",
                      targets={"alpha": 0.0, "tau_des": 0.5, "k_des": 0.8}, final=final,
                      series=series, claims=claims, integrator=euler_newton(dt))

