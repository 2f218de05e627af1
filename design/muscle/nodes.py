"""Regions and stiffness nodes (thesis Sections 2.3.1, 2.3.2, 2.3.4 and 3.2.1).

A stiffness node is a joint angle where scaling an activation pattern does not change the
stiffness, ``dK = Σ ∂K/∂a_i da_i = 0`` with ``da_i ∝ a_i`` (eq. 2.17 with ``da1/da2 = a1/a2``).
At ω = 0 the stiffness is linear in the activations, so the nodes of the pattern ``p`` are the roots
of ``g(α) = Σ p_i ∂K/∂a_i(α)`` (the passive stiffness does not depend on activation).

Regions (fig. 2.10, 3.4(b)) are taken from the quadratic curve for every curve (footnote 4 of
Section 2.3.1): muscle i is *active* where ``|ΔL_eff,i| < w_L0,i``. For two muscles region 1 is
where both are active, region 2 where only muscle 1 is, region 3 where only muscle 2 is.

May import: numpy, :mod:`design.muscle.curves`, :mod:`design.muscle.model`, :mod:`sysid.errors`,
:mod:`sysid.serial`.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from design.muscle.curves import GaussianCurve, QuadraticCurve, SplineCurve
from design.muscle.model import MuscleSet
from sysid.errors import WorkbenchError
from sysid.serial import Record

# --- regions -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Segment(Record):
    """An angular interval and the muscles (0-based indices) active in it."""

    lo: float
    hi: float
    active: tuple[int, ...]


@dataclass(frozen=True)
class Regions(Record):
    """Region borders of fig. 2.10 / 3.4(b): every muscle's active range, the segments between
    consecutive borders labelled by their active muscles, and region 1 (all muscles active)."""

    active_ranges: tuple[tuple[float, float], ...]
    segments: tuple[Segment, ...]
    region_1: tuple[float, float] | None


def regions(setup: MuscleSet) -> Regions:
    """Borders ``α = (±w_L0 - L_off) / (side r)`` of every active range and the segments."""
    ranges = tuple(setup.active_ranges())
    r1 = setup.region_1()
    borders = sorted({b for rng in ranges for b in rng})
    segs = []
    for lo, hi in itertools.pairwise(borders):
        mid = 0.5 * (lo + hi)
        act = tuple(i for i, (a, b) in enumerate(ranges) if a < mid < b)
        if act:
            segs.append(Segment(lo=float(lo), hi=float(hi), active=act))
    return Regions(active_ranges=tuple((float(a), float(b)) for a, b in ranges),
                   segments=tuple(segs),
                   region_1=None if r1 is None else (float(r1[0]), float(r1[1])))


# --- analytic nodes, quadratic curve -------------------------------------------------------


@dataclass(frozen=True)
class Node(Record):
    """A stiffness node: region number (1, 2, 3 as in Section 2.3.2), angle, existence."""

    region: int
    alpha: float
    exists: bool


def _two(setup: MuscleSet):
    if setup.n != 2 or tuple(m.side for m in setup.muscles) != (1, -1):
        raise WorkbenchError("two-muscle node formulas need muscles with sides (+1, -1)")
    return setup.muscles


def two_muscle_nodes_quadratic(setup: MuscleSet, ratio: float) -> tuple[Node, Node, Node]:
    """Nodes of eqs. (2.19), (2.20), (2.21) for ``a1/a2 = ratio`` and their existence.

    Existence is checked by inserting each angle into its region condition (what eqs. 2.22-2.24
    express); see :func:`node_1_exists_eq_2_22` for the printed condition.
    """
    m1, m2 = _two(setup)
    r = setup.r
    q = ratio * m1.F_max * m2.w_L0**2 / (m2.F_max * m1.w_L0**2)
    if q == 1.0:
        a_1, ok1 = math.nan, False
    else:
        a_1 = (m2.L_off + m1.L_off * q) / (r * (1.0 - q))       # eq. (2.21)
        ok1 = m1.w_L0 > abs(m1.L_off + r * a_1) and m2.w_L0 > abs(m2.L_off - r * a_1)
    a_2 = -m1.L_off / r                                          # eq. (2.19)
    ok2 = m1.w_L0 > 0 and m2.w_L0 <= abs(m1.L_off + m2.L_off)    # eq. (2.23)
    a_3 = m2.L_off / r                                           # eq. (2.20)
    ok3 = m2.w_L0 > 0 and m1.w_L0 <= abs(m1.L_off + m2.L_off)    # eq. (2.24)
    return (Node(1, float(a_1), bool(ok1)), Node(2, float(a_2), bool(ok2)),
            Node(3, float(a_3), bool(ok3)))


def node_1_exists_eq_2_22(setup: MuscleSet, ratio: float) -> bool:
    """Eq. (2.22) as printed, with its "∧" between the two mutually exclusive brackets read as
    "∨". It states only one of the two region inequalities per case, so it is necessary but not
    sufficient; :func:`two_muscle_nodes_quadratic` checks both (docs/muscles.md)."""
    m1, m2 = _two(setup)
    rho = ratio * m1.F_max / m2.F_max
    s = abs(m1.L_off + m2.L_off)
    w1, w2 = m1.w_L0, m2.w_L0
    c_a = rho < w1**2 / w2**2 and s < abs((w1**2 / rho - w2**2) / w2)
    c_b = rho > w1**2 / w2**2 and s < abs((rho * w2**2 - w1**2) / w1)
    return bool(c_a or c_b)


def all_active_node_quadratic(setup: MuscleSet, activations) -> Node:
    """The node where every muscle is active, eq. (3.1) (four muscles; eq. 2.21 for two):
    ``α = -Σ a_i F_i L_off,i / w_i^2 / (r Σ side_i a_i F_i / w_i^2)``, existence eq. (3.2)."""
    a = np.asarray(activations, dtype=float)
    num = sum(ai * m.F_max * m.L_off / m.w_L0**2 for ai, m in zip(a, setup.muscles, strict=True))
    den = setup.r * sum(m.side * ai * m.F_max / m.w_L0**2
                        for ai, m in zip(a, setup.muscles, strict=True))
    if den == 0:
        return Node(1, math.nan, False)
    alpha = -num / den
    ok = all(m.w_L0 > abs(m.L_off + m.side * setup.r * alpha) for m in setup.muscles)
    return Node(1, float(alpha), bool(ok))


def node_eq_3_1(setup: MuscleSet, a1, a2, a3, a4) -> float:
    """Eq. (3.1) transcribed as printed (four muscles, sides +, -, +, -)."""
    r = setup.r
    m = setup.muscles
    a = (a1, a2, a3, a4)
    num = sum(a[i] * m[i].F_max * m[i].L_off * r**2 / m[i].w_L0**2 for i in range(4))
    den = (-a1 * m[0].F_max * r**3 / m[0].w_L0**2 + a2 * m[1].F_max * r**3 / m[1].w_L0**2
           - a3 * m[2].F_max * r**3 / m[2].w_L0**2 + a4 * m[3].F_max * r**3 / m[3].w_L0**2)
    return num / den


# --- numeric node finder -------------------------------------------------------------------


def _g_two(curve, alpha, c1, w1, w2, l1, l2):
    """g(α) = c1 F_La'(L_off1 + α; w1) + F_La'(L_off2 - α; w2) for r = 1, F_max = 1."""
    return c1 * curve.slope(alpha + l1, w1) + curve.slope(l2 - alpha, w2)


def find_roots(fun, lo, hi, *, n_grid: int = 4001, n_bisect: int = 50, rel_tol: float = 1e-6,
               scan=None):
    """All sign changes of a vectorised ``fun(alpha)`` on ``[lo, hi]``, refined by bisection.

    ``lo``/``hi`` may be arrays (one problem per row); returns a list (per row) of root arrays.
    A sign change across a jump (the quadratic curve at a region border) is rejected when
    ``|fun|`` at the refined point exceeds ``rel_tol`` times the function's scale.
    ``scan(t)``, if given, returns ``fun`` on the whole scan grid ``lo + (hi - lo) t`` (rows x
    ``t``), the same values computed in a cheaper way (:func:`node_prediction_study`).
    """
    lo = np.atleast_1d(np.asarray(lo, dtype=float))
    hi = np.atleast_1d(np.asarray(hi, dtype=float))
    t = np.linspace(0.0, 1.0, n_grid)
    span = hi - lo

    def at(rows, cols):          # grid points, the same values as the full grid's
        return lo[rows] + span[rows] * t[cols]

    if scan is None:
        g = fun(lo[:, None] + span[:, None] * t[None, :], np.arange(lo.size)[:, None])
    else:
        g = scan(t)
    scale = np.max(np.abs(g), axis=1) + 1e-300
    # strict sign changes between neighbours (sign(a) * sign(b) < 0; NaN and exact zeros not).
    # A grid point where g is exactly 0 is not taken as a root: the check for one that stood
    # here tested the left neighbour for 0 and so never held. (Admitting them would add the
    # 220 Gaussian nodes of Table 2.7's study that fall exactly on a grid point, where both
    # slopes vanish, and change its numbers: an open question for docs/muscles.md.)
    neg, pos = g < 0, g > 0
    rows, cols = np.nonzero((neg[:, :-1] & pos[:, 1:]) | (pos[:, :-1] & neg[:, 1:]))
    a = at(rows, cols)
    b = at(rows, cols + 1)
    ga = g[rows, cols]
    for _ in range(n_bisect):
        mid = 0.5 * (a + b)
        gm = fun(mid, rows)
        left = np.sign(gm) == np.sign(ga)
        a = np.where(left, mid, a)
        ga = np.where(left, gm, ga)
        b = np.where(left, b, mid)
    root = 0.5 * (a + b)
    ok = np.abs(fun(root, rows)) <= rel_tol * scale[rows]
    out = [[] for _ in range(lo.size)]
    for rr, x in zip(rows[ok], root[ok], strict=True):
        out[rr].append(float(x))
    return [np.array(sorted(x)) for x in out]


def find_nodes(setup: MuscleSet, pattern, *, n_grid: int = 4001) -> tuple[Node, ...]:
    """Numeric node finder for any curve (Gaussian, spline, quadratic) at ω = 0.

    Roots of ``g(α) = Σ p_i ∂K/∂a_i`` inside the union of the (quadratic) active ranges, each
    labelled by its region: for two muscles 1 (both active), 2 (muscle 1 only), 3 (muscle 2
    only); for more muscles 1 when all are active and 0 otherwise.
    """
    p = np.asarray(pattern, dtype=float)
    if p.size != setup.n:
        raise WorkbenchError(f"pattern needs {setup.n} activations, found {p.size}")
    ranges = setup.active_ranges()
    lo, hi = min(a for a, _ in ranges), max(b for _, b in ranges)

    def fun(alpha, _rows):
        return np.tensordot(p, setup.stiffness_gradient(alpha), axes=1)

    roots = find_roots(fun, lo, hi, n_grid=n_grid)[0]
    nodes = []
    for x in roots:
        act = tuple(i for i, (a, b) in enumerate(ranges) if a < x < b)
        nodes.append(Node(_region_label(act, setup.n), float(x), True))
    return tuple(nodes)


def _region_label(active: tuple[int, ...], n: int) -> int:
    if len(active) == n:
        return 1
    if n == 2 and active == (0,):
        return 2
    if n == 2 and active == (1,):
        return 3
    return 0


# --- node prediction study (Section 2.3.4, Table 2.7, fig. 2.14) ------------------------------

#: Table 2.7 ranges: c1 = a1/a2, w_L0,1, w_L0,2, L_off,1, L_off,2.
TABLE_2_7 = {"c1": (0.1, 1.5), "w1": (0.3, 1.0), "w2": (0.3, 1.0), "l1": (-1.5, 1.5),
             "l2": (-1.5, 1.5)}


@dataclass(frozen=True)
class NodeError(Record):
    """Mean |α_pred - α_Gauss| (rad) of one node (region 1, 2 or 3) over ``pairs`` pairs; None
    when no pair exists."""

    node: int
    pairs: int
    mean_error: float | None


@dataclass(frozen=True)
class OwnPairs(Record):
    """The node prediction errors over every node each predictor has (not only the common
    cells)."""

    mean_error_quadratic: float
    mean_error_spline: float
    pairs_quadratic: int
    pairs_spline: int
    per_node_quadratic: tuple[NodeError, ...]
    per_node_spline: tuple[NodeError, ...]


@dataclass(frozen=True)
class NodePrediction(Record):
    """Node prediction errors of the quadratic and spline curves against the Gaussian nodes.

    ``mean_error_*`` is the mean |α_pred - α_Gauss| (rad) over the ``pairs_common`` (combination,
    region) cells where the Gaussian, the quadratic and the spline all have a node (nearest
    pair when a region holds several), so both predictors are judged on the same Gaussian nodes;
    ``per_node_*`` splits it by region (node 1, 2, 3). ``own_pairs`` repeats the means over every
    node each predictor has (so the spline is also judged on nodes the quadratic misses).
    """

    combinations: int
    grid_sizes: dict[str, int]
    mean_error_quadratic: float
    mean_error_spline: float
    ratio: float
    pairs_common: int
    per_node_quadratic: tuple[NodeError, ...]
    per_node_spline: tuple[NodeError, ...]
    own_pairs: OwnPairs
    fraction_spline_below_0_1: float
    spline: str


def _label_two(x, w1, w2, l1, l2):
    """Region label (1, 2, 3; 0 outside) of angles x for r = 1 (quadratic borders)."""
    act1 = np.abs(l1 + x) < w1
    act2 = np.abs(l2 - x) < w2
    return np.where(act1 & act2, 1, np.where(act1, 2, np.where(act2, 3, 0)))


@dataclass(frozen=True)
class _FlatRoots:
    """The roots of every combination in one array, in combination order: ``key = 4 *
    combination + region label`` (label 0 outside every region). Replaces per-combination
    loops over tiny arrays (1.8 s of the study's 2.5 s CPU)."""

    key: np.ndarray
    value: np.ndarray
    label: np.ndarray

    @classmethod
    def of(cls, roots, w1, w2, l1, l2) -> _FlatRoots:
        rows = np.repeat(np.arange(len(roots)), [r.size for r in roots])
        value = np.concatenate([np.asarray(r, dtype=float) for r in roots] or [np.empty(0)])
        label = _label_two(value, w1[rows], w2[rows], l1[rows], l2[rows])
        return cls(key=4 * rows + label, value=value, label=label)

    def nearest(self, key, value) -> np.ndarray:
        """min |root - value| over the roots with the same key (inf when there is none): the
        same abs differences as the pairwise form, so the same minimum bit for bit."""
        order = np.lexsort((self.value, self.key))
        k, v = self.key[order], self.value[order]
        lo = np.searchsorted(k, key, side="left")
        hi = np.searchsorted(k, key, side="right")
        out = np.full(np.shape(value), np.inf)
        for off in range(int(np.max(hi - lo, initial=0))):  # groups hold a few roots
            at = lo + off
            inside = at < hi
            d = np.abs(v[np.minimum(at, max(v.size - 1, 0))] - value) if v.size else out
            out = np.where(inside, np.minimum(out, d), out)
        return out


def node_prediction_study(spline: SplineCurve, *, n_c1: int = 4, n_w: int = 3, n_loff: int = 11,
                          n_grid: int = 3001, spline_label: str = "spline") -> NodePrediction:
    """Section 2.3.4 over Table 2.7's ranges: ``n_c1 * n_w^2 * n_loff^2`` combinations
    (4 * 3^2 * 11^2 = 4356, the thesis's count), r = 1 and F_max = 1 (Table 2.4 units).

    Quadratic nodes from eqs. (2.19)-(2.21) with their existence; spline and Gaussian nodes from
    the numeric root finder; each predicted node is paired with the Gaussian node(s) of the same
    region (nearest when several).
    """
    c1v = np.linspace(*TABLE_2_7["c1"], n_c1)
    wv = np.linspace(*TABLE_2_7["w1"], n_w)
    lv = np.linspace(*TABLE_2_7["l1"], n_loff)
    grid = np.array(list(itertools.product(c1v, wv, wv, lv, lv)))
    c1, w1, w2, l1, l2 = (grid[:, i] for i in range(5))
    n = grid.shape[0]
    lo = np.minimum(-w1 - l1, l2 - w2)
    hi = np.maximum(w1 - l1, l2 + w2)
    # c1 is the slowest axis and enters neither the interval nor the curve terms: the n_c1
    # blocks of rows share their scan grid and both slopes, evaluated once (same values)
    nb = n // n_c1

    def numeric(curve):
        def fun(alpha, rows):
            return _g_two(curve, alpha, c1[rows], w1[rows], w2[rows], l1[rows], l2[rows])

        def scan(t):
            r = slice(0, nb)
            a = lo[r, None] + (hi - lo)[r, None] * t[None, :]
            s1 = curve.slope(a + l1[r, None], w1[r, None])
            s2 = curve.slope(l2[r, None] - a, w2[r, None])
            return (c1v[:, None, None] * s1 + s2).reshape(n, t.size)
        return find_roots(fun, lo, hi, n_grid=n_grid, scan=scan)

    gauss = numeric(GaussianCurve())
    spl = numeric(spline)

    # quadratic, analytic (eqs. 2.19-2.21, q = c1 w2^2 / w1^2 for F_max = 1)
    q = c1 * w2**2 / w1**2
    with np.errstate(divide="ignore", invalid="ignore"):
        a1 = np.where(q != 1, (l2 + l1 * q) / (1 - q), np.nan)
    ok1 = (w1 > np.abs(l1 + a1)) & (w2 > np.abs(l2 - a1))
    ok2 = w2 <= np.abs(l1 + l2)
    ok3 = w1 <= np.abs(l1 + l2)
    quad = [np.array([x for x, ok in ((a1[i], ok1[i]), (-l1[i], ok2[i]), (l2[i], ok3[i])) if ok])
            for i in range(n)]

    gauss_roots = _FlatRoots.of(gauss, w1, w2, l1, l2)

    def errors(pred):
        """Per region, every predicted node's distance to the nearest Gaussian node of its
        combination and region (in combination order)."""
        p = _FlatRoots.of(pred, w1, w2, l1, l2)
        d = gauss_roots.nearest(p.key, p.value)
        keep = (p.label > 0) & np.isfinite(d)
        return {lab: d[keep & (p.label == lab)] for lab in (1, 2, 3)}

    def common():
        """Errors over the (combination, region) cells where the Gaussian, the quadratic and
        the spline all have a node: both predictors judged on the same Gaussian nodes."""
        q, s = _FlatRoots.of(quad, w1, w2, l1, l2), _FlatRoots.of(spl, w1, w2, l1, l2)
        cells = 4 * n
        dq, ds = np.full(cells, np.inf), np.full(cells, np.inf)
        np.minimum.at(dq, q.key, gauss_roots.nearest(q.key, q.value))
        np.minimum.at(ds, s.key, gauss_roots.nearest(s.key, s.value))
        both = np.isfinite(dq) & np.isfinite(ds)      # a Gaussian node and both predictors
        lab = np.arange(cells) % 4
        return ({k: dq[both & (lab == k)] for k in (1, 2, 3)},
                {k: ds[both & (lab == k)] for k in (1, 2, 3)})

    cq, cs = common()
    allcq = np.concatenate([np.asarray(v) for v in cq.values()])
    allcs = np.concatenate([np.asarray(v) for v in cs.values()])
    eq, es = errors(quad), errors(spl)
    allq = np.concatenate([np.asarray(v) for v in eq.values()])
    alls = np.concatenate([np.asarray(v) for v in es.values()])
    mq, ms = float(np.mean(allcq)), float(np.mean(allcs))

    def per_node(per):
        return tuple(NodeError(node=k, pairs=len(v),
                                   mean_error=float(np.mean(v)) if len(v) else None)
                     for k, v in per.items())

    return NodePrediction(
        combinations=int(n), grid_sizes={"c1": n_c1, "w_L0": n_w, "L_off": n_loff},
        mean_error_quadratic=mq, mean_error_spline=ms, ratio=mq / ms,
        pairs_common=int(allcq.size),
        per_node_quadratic=per_node(cq), per_node_spline=per_node(cs),
        own_pairs=OwnPairs(mean_error_quadratic=float(np.mean(allq)),
                           mean_error_spline=float(np.mean(alls)),
                           pairs_quadratic=int(allq.size), pairs_spline=int(alls.size),
                           per_node_quadratic=per_node(eq), per_node_spline=per_node(es)),
        fraction_spline_below_0_1=float(np.mean(alls < 0.1)), spline=spline_label)


__all__ = ["Node", "NodeError", "NodePrediction", "OwnPairs", "Regions", "Segment",
           "all_active_node_quadratic",
           "find_nodes", "find_roots", "node_1_exists_eq_2_22", "node_eq_3_1",
           "node_prediction_study", "regions", "two_muscle_nodes_quadratic", "QuadraticCurve"]
