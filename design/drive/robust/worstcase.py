"""Worst case over the parameter box: vertices, optimisation from the worst vertex, and
Kharitonov's theorem for the torque PI loop.

The box is each identified parameter's ``theta_0 exp(±k sigma_rel)`` (k = ``k_sigma``, the
lognormal's ±kσ) together with the bounds of the parameters that are not identifiable. Only
the parameters a verdict depends on span the box (zero sensitivity: no vertex doubling).

* **Margins**: every verdict number at every vertex, then L-BFGS-B from the worst vertex (in
  box coordinates scaled to [0, 1], forward-difference gradients in one batch). A worst value
  inside the box is found when the function is not monotone; the search is local, so the
  result is a bound *found*, not a certificate (docs/robust.md).
* **Robust stability of the continuous torque loop** (the PI on the clamped drive; the
  characteristic polynomial ``den·s + (k s + i)·num`` of eqs. 5.10/5.11): the coefficients of
  the monic closed-loop polynomial are rational, not affine, in the parameters, so the
  coefficient hull is bounded by the vertices and a per-coefficient L-BFGS-B search, and
  Kharitonov's theorem on that interval polynomial (its four vertex polynomials Hurwitz) gives
  robust stability of the hull — a sufficient condition. When it does not hold (Kharitonov on
  a hull is conservative), the edges of the box are searched (eigenvalues at points along every
  edge): a necessary condition, reported as such.

May import: numpy, scipy, :mod:`design.drive.robust`, :mod:`design.drive.robust.loops`,
:mod:`design.drive.robust.uncertainty`, :mod:`design.drive.routh` and the standard library.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import minimize

from design.drive.robust import lti
from design.drive.robust.loops import LoopSetup, evaluate, torque_loops
from design.drive.robust.uncertainty import UncertainModel
from design.drive.routh import routh_stable

MAX_VERTICES = 4096


@dataclass(frozen=True)
class WorstValue:
    key: str
    kind: str                    # "min": the smallest value is the worst; "max": the largest
    value: float
    at: dict[str, float]
    where: str                   # "vertex", "interior" or "unstable vertex"

    def to_dict(self) -> dict[str, Any]:
        return {"key": self.key, "kind": self.kind, "value": _plain(self.value),
                "at": self.at, "where": self.where}


def _plain(x: float):
    return float(x) if np.isfinite(x) else None


@dataclass(frozen=True)
class Box:
    names: tuple[str, ...]       # the active parameters (span the box)
    lower: np.ndarray
    upper: np.ndarray
    k_sigma: float
    theta0: np.ndarray           # all parameters, nominal
    index: tuple[int, ...]       # positions of the active ones in theta0

    def point(self, u: np.ndarray) -> np.ndarray:
        """Full parameter rows for box coordinates u (n, a) in [0, 1]."""
        th = np.tile(self.theta0, (len(u), 1))
        th[:, list(self.index)] = self.lower + (self.upper - self.lower) * u
        return th

    def vertices(self) -> np.ndarray:
        return np.array(list(itertools.product((0.0, 1.0), repeat=len(self.names))))

    def to_dict(self) -> dict[str, Any]:
        return {"k_sigma": self.k_sigma,
                "parameters": {n: [float(a), float(b)] for n, a, b in
                               zip(self.names, self.lower, self.upper, strict=True)}}


def make_box(model: UncertainModel, k_sigma: float,
             sensitivity: Mapping[str, np.ndarray] | None = None) -> Box:
    """The box; with ``sensitivity`` (delta-method gradients) parameters that no verdict
    depends on are left at their nominal value."""
    lo, hi = model.box(k_sigma)
    active = []
    for j in range(len(lo)):
        if not hi[j] > lo[j]:
            continue
        if sensitivity is not None:
            infl = [abs(g[j]) * (hi[j] - lo[j]) for g in sensitivity.values()
                    if np.all(np.isfinite(g))]
            if infl and max(infl) == 0.0:
                continue
        active.append(j)
    names = tuple(model.names[j] for j in active)
    return Box(names, lo[active], hi[active], k_sigma, model.nominal_values, tuple(active))


def worst_values(model: UncertainModel, setup: LoopSetup, box: Box,
                 keys: Sequence[tuple[str, str]], *, maxiter: int = 4
                 ) -> dict[str, WorstValue]:
    """The worst value over the box of each ``(key, kind)`` (kind ``"min"``: the smallest
    value is the worst; ``"max"``: the largest), keyed ``"key|kind"``; the vertices are
    evaluated once for all."""
    if len(box.names) > 12:
        raise ValueError(f"{len(box.names)} box parameters: more than {MAX_VERTICES} vertices")
    U = box.vertices()
    th = box.point(U)
    at_v = evaluate(model.models(th), setup)
    out = {}
    for key, kind in keys:
        v = np.asarray(at_v[key], float)
        sgn = 1.0 if kind == "min" else -1.0
        if np.isnan(v).any():
            j = int(np.flatnonzero(np.isnan(v))[0])
            out[f"{key}|{kind}"] = WorstValue(key, kind, float("nan"), _at(box, th[j]),
                                              "unstable vertex")
            continue
        j = int(np.argmin(sgn * v))
        best, u_best, where = float(v[j]), U[j], "vertex"
        loop = key.split(".")[0]

        def f(u, loop=loop, key=key, sgn=sgn):
            steps = np.where(u + 1e-4 <= 1.0, 1e-4, -1e-4)
            pts = np.vstack([u, u + np.diag(steps)])
            vals = np.asarray(evaluate(model.models(box.point(pts)), setup,
                                       loops=(loop,))[key], float)
            if not np.all(np.isfinite(vals)):
                return 1e30, np.zeros(len(u))
            return sgn * vals[0], sgn * (vals[1:] - vals[0]) / steps

        if np.isfinite(best) and maxiter > 0:
            res = minimize(f, U[j], jac=True, method="L-BFGS-B", bounds=[(0, 1)] * len(U[j]),
                           options={"maxiter": maxiter})
            if np.isfinite(res.fun) and sgn * res.fun < sgn * best - 1e-9 * max(1, abs(best)):
                best, u_best, where = float(sgn * res.fun), res.x, "interior"
        out[f"{key}|{kind}"] = WorstValue(key, kind, best,
                                          _at(box, box.point(u_best[None])[0]), where)
    return out


def _at(box: Box, theta: np.ndarray) -> dict[str, float]:
    return {n: float(theta[j]) for n, j in zip(box.names, box.index, strict=True)}


# ---------------------------------------------------------------------------------------------
# Kharitonov / edges for the continuous torque PI loop
# ---------------------------------------------------------------------------------------------
def torque_characteristic(model: UncertainModel, setup: LoopSetup,
                          theta: np.ndarray) -> np.ndarray:
    """Monic characteristic polynomials (n, d+1) of the continuous torque loop per row."""
    Lc, _ = torque_loops(model.models(theta), setup)
    L = Lc[0]
    for F in Lc[1:]:
        L = lti.series(L, F)
    ev = np.linalg.eigvals(lti.feedback(L)[0])
    return np.array([np.real(np.poly(e)) for e in ev])


def kharitonov_polynomials(lo: np.ndarray, hi: np.ndarray) -> list[np.ndarray]:
    """The four Kharitonov polynomials of the interval polynomial with coefficient bounds
    ``lo``/``hi`` (highest power first)."""
    n = len(lo)
    pats = ((0, 0, 1, 1), (1, 1, 0, 0), (0, 1, 1, 0), (1, 0, 0, 1))
    out = []
    for pat in pats:
        c = np.empty(n)
        for j in range(n):
            p = n - 1 - j                       # power of s
            c[j] = hi[j] if pat[p % 4] else lo[j]
        out.append(c)
    return out


def robust_stability_torque(model: UncertainModel, setup: LoopSetup, box: Box, *,
                            edge_points: int = 9, maxiter: int = 6) -> dict[str, Any]:
    """Kharitonov on the coefficient hull; the edge search when it is inconclusive."""
    U = box.vertices()
    P = torque_characteristic(model, setup, box.point(U))
    lo, hi = P.min(axis=0), P.max(axis=0)
    # each coefficient's extremes inside the box (rational, not multi-affine, dependence)
    for c in range(1, P.shape[1]):
        for sgn in (1.0, -1.0):
            j0 = int(np.argmin(sgn * P[:, c]))

            def f(u, c=c, sgn=sgn):
                return sgn * torque_characteristic(model, setup, box.point(u[None]))[0, c]

            res = minimize(f, U[j0], method="L-BFGS-B", bounds=[(0, 1)] * len(U[j0]),
                           options={"maxiter": maxiter})
            val = sgn * res.fun
            lo[c], hi[c] = min(lo[c], val), max(hi[c], val)
    kh = kharitonov_polynomials(lo, hi)
    kh_stable = [bool(routh_stable(k) and np.max(np.roots(k).real) < 0) for k in kh]
    out: dict[str, Any] = {
        "coefficients_lower": lo.tolist(), "coefficients_upper": hi.tolist(),
        "kharitonov_stable": kh_stable, "vertex_max_real_part": None, "edge_max_real_part": None}
    vmax = float(np.max([np.max(np.roots(p).real) for p in P]))
    out["vertex_max_real_part"] = vmax
    if all(kh_stable):
        out.update(verdict="robustly stable", method="kharitonov",
                   note="the four Kharitonov polynomials of the coefficient hull are Hurwitz "
                        "(sufficient)")
        return out
    # edges: every pair of vertices that differ in one coordinate
    a = len(box.names)
    t = np.linspace(0.0, 1.0, edge_points)[1:-1]
    pts = []
    for j in range(a):
        for rest in itertools.product((0.0, 1.0), repeat=a - 1):
            for s in t:
                u = list(rest)
                u.insert(j, s)
                pts.append(u)
    emax = vmax
    pts = np.array(pts)
    for k0 in range(0, len(pts), 512):
        Pe = torque_characteristic(model, setup, box.point(pts[k0:k0 + 512]))
        emax = max(emax, float(np.max([np.max(np.roots(p).real) for p in Pe])))
    out["edge_max_real_part"] = emax
    ok = emax < 0
    out.update(verdict="stable on every vertex and edge point" if ok else "unstable in the box",
               method="edge_search",
               note="Kharitonov on the coefficient hull is inconclusive; vertices and "
                    f"{len(pts)} edge points searched (necessary condition)")
    return out
