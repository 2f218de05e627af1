"""The stiffness surfaces of the four-muscle setup (thesis Section 3.3, Tables 3.4, 3.5, fig. 3.11).

Setup: four muscles on a pulley of radius r = 1, sides +1, -1, +1, -1 (eqs. 3.1, 3.4), F_max = 1,
the quadratic curve (eq. 3.4/3.5), ω = 0; the 12 parameters (:class:`SetupParams`) are ``L_off``,
``w_L0`` and ``K_p`` per muscle within Table 3.4's bounds. For every joint angle α_j of region 1
and every torque bin k of width 0.1 in [-2, 2], ``S_max,jk`` / ``S_min,jk`` are the largest /
smallest stiffness of any activation pattern a ∈ [0, 1]^4 whose net torque lies in bin k, and
``E = Σ_jk over reachable bins [ |clip(S_max) - 1| + clip(S_min) ]`` (clip to [0, 1]).

At ω = 0 torque and stiffness are *linear* in the activations, so for fixed parameters S_max and
S_min are small linear programs whose optimum is a vertex of the box cut by the bin's two
hyperplanes: :func:`exact_surfaces` enumerates those vertices (16 corners and the edge points
where torque equals a bin edge), the exact E for continuous activations. :class:`GridEvaluator`
is the thesis's brute force (activations in steps of 0.1, 11^4 patterns). The NLP that searches
the parameters is :mod:`design.muscle.optimal`.

May import: numpy, :mod:`sysid.errors`, :mod:`sysid.serial`.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from sysid.errors import WorkbenchError
from sysid.serial import Record

SIDES = np.array([1.0, -1.0, 1.0, -1.0])
#: Table 3.4: bounds (low, upp) and the starting value of each parameter kind.
TABLE_3_4 = {"L_off": (-math.pi, math.pi, 0.0), "w_L0": (0.5, 2 * math.pi, 1.0),
             "K_p": (0.0, 2.0, 1.0)}
LOWER = np.array([TABLE_3_4["L_off"][0]] * 4 + [TABLE_3_4["w_L0"][0]] * 4
                 + [TABLE_3_4["K_p"][0]] * 4)
UPPER = np.array([TABLE_3_4["L_off"][1]] * 4 + [TABLE_3_4["w_L0"][1]] * 4
                 + [TABLE_3_4["K_p"][1]] * 4)
START_TABLE_3_4 = np.array([TABLE_3_4["L_off"][2]] * 4 + [TABLE_3_4["w_L0"][2]] * 4
                           + [TABLE_3_4["K_p"][2]] * 4)
#: Table 3.5: the thesis's optimal setup.
TABLE_3_5 = np.array([-math.pi / 2] * 4 + [math.pi, math.pi, 2 * math.pi, 2 * math.pi]
                     + [0.0] * 4)
REGION_1 = (-math.pi / 2, math.pi / 2)


def torque_edges(*, width: float = 0.1, lo: float = -2.0, hi: float = 2.0) -> np.ndarray:
    """Bin edges of the Section 3.3 torque bins (40 bins of 0.1 in [-2, 2])."""
    n = int(round((hi - lo) / width))
    return lo + width * np.arange(n + 1)


def region_angles(n: int) -> np.ndarray:
    """``n`` joint angles spanning region 1 = [-π/2, π/2] (end points included)."""
    return np.linspace(*REGION_1, n)


@dataclass(frozen=True)
class SetupParams(Record):
    """The 12 parameters of a four-muscle setup: ``L_off``, ``w_L0``, ``K_p`` of M1..M4."""

    L_off: tuple[float, float, float, float]
    w_L0: tuple[float, float, float, float]
    K_p: tuple[float, float, float, float]

    @classmethod
    def of(cls, x) -> SetupParams:
        """From the parameter vector ``(L_off (4), w_L0 (4), K_p (4))``."""
        v = [float(a) for a in np.asarray(x, dtype=float)]
        return cls(L_off=tuple(v[0:4]), w_L0=tuple(v[4:8]), K_p=tuple(v[8:12]))

    @property
    def vector(self) -> np.ndarray:
        return np.array([*self.L_off, *self.w_L0, *self.K_p])


#: A grid of values per (angle, torque bin); None where the bin is not reachable.
Grid = tuple[tuple[float | None, ...], ...]


def grid_of(values, mask=None) -> Grid:
    """``values[j][b]`` as a :data:`Grid`: None where ``mask`` is false or the value is not
    finite."""
    v = np.asarray(values, dtype=float)
    ok = np.isfinite(v) if mask is None else (np.asarray(mask, bool) & np.isfinite(v))
    return tuple(tuple(float(v[j, b]) if ok[j, b] else None for b in range(v.shape[1]))
                 for j in range(v.shape[0]))


@dataclass(frozen=True)
class StiffnessGrid(Record):
    """Max/min stiffness per (angle, torque bin centre) as stored in ``muscle.json`` (Fig. 3.11),
    with the reachable bin count and the objective E."""

    angles: tuple[float, ...]
    torque_centres: tuple[float, ...]
    s_max: Grid
    s_min: Grid
    reachable_bins: int
    objective: float


# --- per-muscle tables (exact model, numpy) --------------------------------------------------

def muscle_tables(x, angles):
    """Per angle (rows) and muscle (columns) the full-activation active torque ``t`` and
    stiffness ``k``, plus the passive torque ``tp`` and stiffness ``kp`` (r = 1, F_max = 1).
    A stack of setups ``x`` (N, 12) gives a stack of tables ((N, J, 4) and (N, J)), each the
    one-setup call's bit for bit."""
    x = np.asarray(x, dtype=float)
    loff, w, kp = x[..., None, 0:4], x[..., None, 4:8], x[..., None, 8:12]
    dl = SIDES * np.asarray(angles)[:, None] + loff
    u = dl / w
    inside = np.abs(u) < 1.0
    t = -SIDES * np.where(inside, 1.0 - u * u, 0.0)
    k = np.where(inside, -2.0 * u / w, 0.0)
    pos = np.maximum(dl, 0.0)
    tp = np.sum(-SIDES * kp * pos**2, axis=-1)
    kpas = np.sum(2.0 * kp * pos, axis=-1)
    return t, k, tp, kpas


_CORNERS = np.array(list(itertools.product((0.0, 1.0), repeat=4)))


@dataclass(frozen=True)
class Surfaces:
    """Max/min stiffness per (angle, torque bin); ``reachable`` marks bins some pattern reaches.
    ``a_max``/``a_min`` (angles x bins x 4) are the activation patterns attaining them.

    A working object of the evaluators (numpy arrays); :meth:`grid` is its stored form."""

    angles: np.ndarray
    edges: np.ndarray
    s_max: np.ndarray
    s_min: np.ndarray
    reachable: np.ndarray
    a_max: np.ndarray | None = None
    a_min: np.ndarray | None = None

    @property
    def objective(self) -> float:
        return objective_value(self.s_max, self.s_min, self.reachable)

    def objective_with(self, unreachable_penalty: float = 0.0) -> float:
        """E with every unreachable bin charged ``unreachable_penalty`` (0: the thesis's E)."""
        return self.objective + unreachable_penalty * float(np.sum(~self.reachable))

    def grid(self) -> StiffnessGrid:
        """The surfaces as a record (unreachable bins None)."""
        centres = (0.5 * (self.edges[1:] + self.edges[:-1])).round(10)
        return StiffnessGrid(angles=tuple(float(a) for a in self.angles),
                             torque_centres=tuple(float(c) for c in centres),
                             s_max=grid_of(self.s_max, self.reachable),
                             s_min=grid_of(self.s_min, self.reachable),
                             reachable_bins=int(self.reachable.sum()), objective=self.objective)


def objective_value(s_max, s_min, reachable) -> float:
    """E of Section 3.3 over reachable bins, S clipped to [0, 1]."""
    smax = np.clip(s_max, 0.0, 1.0)
    smin = np.clip(s_min, 0.0, 1.0)
    return float(np.sum(np.where(reachable, (1.0 - smax) + smin, 0.0)))


def exact_surfaces(x, angles, edges, *, patterns: bool = False) -> Surfaces:
    """Exact S_max/S_min for continuous activations by LP-vertex enumeration."""
    edges = np.asarray(edges, dtype=float)
    s_max, s_min, reach, a_max, a_min = _vertex_surfaces(*muscle_tables(x, angles), edges,
                                                          patterns=patterns)
    return Surfaces(angles=np.asarray(angles), edges=edges, s_max=s_max, s_min=s_min,
                    reachable=reach, a_max=a_max, a_min=a_min)


def exact_objectives(xs, angles, edges, *, unreachable_penalty: float = 0.0,
                     chunk: int = 32) -> np.ndarray:
    """``exact_surfaces(x, angles, edges).objective_with(unreachable_penalty)`` of every setup
    of the stack ``xs`` (N, 12), bit for bit, ``chunk`` setups per pass (the screening of the
    NLP's starts: one setup at a time costs ≈ 4× more in numpy's per-call overhead)."""
    xs = np.asarray(xs, dtype=float)
    angles, edges = np.asarray(angles), np.asarray(edges, dtype=float)
    out = np.empty(len(xs))
    for i0 in range(0, len(xs), chunk):
        s_max, s_min, reach, _, _ = _vertex_surfaces(*muscle_tables(xs[i0:i0 + chunk], angles),
                                                     edges, patterns=False)
        for i in range(len(reach)):  # each setup's E as its Surfaces states it
            out[i0 + i] = Surfaces(angles=angles, edges=edges, s_max=s_max[i], s_min=s_min[i],
                                   reachable=reach[i]).objective_with(unreachable_penalty)
    return out


def _vertex_surfaces(t, k, tp, kp, edges, *, patterns: bool):
    """S_max, S_min, reachability (``(..., J, B)``) and, with ``patterns``, the attaining
    activation patterns of stacked tables (:func:`muscle_tables`). The LP optimum of a bin is
    a vertex of the box cut by the bin's two torque hyperplanes: the 16 corners inside the bin
    and, per free coordinate i and bin edge, the 8 box edges (the others at a corner) where the
    torque equals that edge. The candidates are taken group by group in that order, keeping the
    running max/min and the first candidate attaining it: the same values and patterns as the
    max/argmax over all candidates at once."""
    lo_e, hi_e = edges[:-1], edges[1:]
    lead = (*tp.shape, len(lo_e))                                             # (..., J, B)
    s_max, s_min = np.full(lead, -np.inf), np.full(lead, np.inf)
    reach = np.zeros(lead, dtype=bool)
    a_max = np.zeros((*lead, 4)) if patterns else None
    a_min = np.zeros((*lead, 4)) if patterns else None

    def take(ok, kk, axis, pattern):
        """One candidate group (its axis ``axis``); ``pattern(g)``: the patterns of the
        group's candidates ``g`` (..., J, B) -> (..., J, B, 4)."""
        hi, lo = np.where(ok, kk, -np.inf), np.where(ok, kk, np.inf)
        reach[...] |= ok.any(axis=axis)
        if not patterns:
            np.maximum(s_max, hi.max(axis=axis), out=s_max)
            np.minimum(s_min, lo.min(axis=axis), out=s_min)
            return
        for vals, best, found, arg, better in ((hi, s_max, a_max, np.argmax, np.greater),
                                               (lo, s_min, a_min, np.argmin, np.less)):
            g = np.expand_dims(arg(vals, axis=axis), axis)
            v = np.take_along_axis(vals, g, axis=axis).squeeze(axis)
            win = better(v, best)            # strictly: an earlier candidate keeps a tie
            best[win] = v[win]
            found[win] = pattern(g.squeeze(axis))[win]

    # corners: (..., J, 16) torques and stiffnesses, (..., J, 16, B) inside a bin
    tau_c = t @ _CORNERS.T + tp[..., None]
    k_c = k @ _CORNERS.T + kp[..., None]
    ok = (tau_c[..., None] >= lo_e) & (tau_c[..., None] <= hi_e)
    take(ok, np.broadcast_to(k_c[..., None], ok.shape), -2, lambda g: _CORNERS[g])
    # edges of the box: coordinate i free, the others at a corner, torque at a bin edge
    swap = np.swapaxes
    for i in range(4):
        others = _CORNERS[_CORNERS[:, i] == 0]                               # (8, 4)
        base_tau = (others @ swap(t, -1, -2) + tp[..., None, :])[..., None]  # (..., 8, J, 1)
        base_k = (others @ swap(k, -1, -2) + kp[..., None, :])[..., None]
        ti = t[..., None, :, i, None]                                        # (..., 1, J, 1)
        for bound in (lo_e, hi_e):
            with np.errstate(divide="ignore", invalid="ignore"):
                ai = (bound - base_tau) / ti
            ok = (ai >= 0.0) & (ai <= 1.0) & (ti != 0.0)                     # (..., 8, J, B)
            ai = np.where(ok, ai, 0.0)
            kk = base_k + ai * k[..., None, :, i, None]

            def pattern(g, ai=ai, others=others, i=i):
                a = others[g]
                a[..., i] = np.take_along_axis(ai, g[..., None, :, :], axis=-3)[..., 0, :, :]
                return a

            take(ok, kk, -3, pattern)
    s_max = np.where(reach, s_max, 0.0)
    s_min = np.where(reach, s_min, 0.0)
    return s_max, s_min, reach, a_max, a_min


def max_stiffness_at_torque(x, alpha: float, torque: float) -> float:
    """Largest stiffness of any a ∈ [0, 1]^4 with net torque exactly ``torque`` at ``alpha``
    (for Table 3.5 at α = 0, τ = 0 this is 2/π + 2/(4π) = 2.5/π, fig. 3.11)."""
    s = exact_surfaces(x, np.array([alpha]), np.array([torque, torque]))
    if not s.reachable[0, 0]:
        raise WorkbenchError(f"torque {torque} is not reachable at alpha = {alpha}")
    return float(s.s_max[0, 0])


class GridEvaluator:
    """The thesis's brute force: all 11^4 activation patterns (step 0.1) at every angle."""

    def __init__(self, angles, edges, *, step: float = 0.1):
        levels = np.round(np.arange(0.0, 1.0 + 1e-9, step), 12)
        self.patterns = np.array(list(itertools.product(levels, repeat=4)))
        self.angles = np.asarray(angles, dtype=float)
        self.edges = np.asarray(edges, dtype=float)
        self.step = step

    def surfaces(self, x) -> Surfaces:
        t, k, tp, kp = muscle_tables(x, self.angles)
        tau = self.patterns @ t.T + tp[None, :]                # (N, J)
        kk = self.patterns @ k.T + kp[None, :]
        nb = len(self.edges) - 1
        width = self.edges[1] - self.edges[0]
        b = np.floor((tau - self.edges[0]) / width + 1e-9).astype(int)
        inside = (b >= 0) & (b < nb)
        j = np.broadcast_to(np.arange(len(self.angles))[None, :], tau.shape)
        idx = (j * nb + b)[inside]
        kv = kk[inside]
        s_max = np.full(len(self.angles) * nb, -np.inf)
        s_min = np.full(len(self.angles) * nb, np.inf)
        np.maximum.at(s_max, idx, kv)
        np.minimum.at(s_min, idx, kv)
        reach = np.isfinite(s_max)
        shape = (len(self.angles), nb)
        return Surfaces(angles=self.angles, edges=self.edges,
                        s_max=np.where(reach, s_max, 0.0).reshape(shape),
                        s_min=np.where(reach, s_min, 0.0).reshape(shape),
                        reachable=reach.reshape(shape))

    def objective(self, x, *, unreachable_penalty: float = 0.0) -> float:
        return self.surfaces(x).objective_with(unreachable_penalty)
