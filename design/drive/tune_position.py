"""Tuning the position PD of the cascade (eq. 5.12; issue 21, ``jointlab tune --loop
position``): the gains ``k_p``, ``d_p`` that maximise the loop's stiffness ``k_p`` (the default
objective: MIGO-like, the largest proportional gain), its closed-loop -3 dB bandwidth, or that
minimise the IAE of its sampled step, under the loop's specs as ``check`` judges them
(:func:`design.drive.position.position_checks`: the continuous cascade's poles, the multirate
sampled cascade's monodromy ρ < 1, the Table 5.8 ranges).

The sampled cascade is periodic (speed, torque and position at their own rates): it has no
single frequency response, so there is no frequency-grid NLP as for the PI loops; the search is
derivative-free on check's verdict. ``stiffness``: for each ``d_p`` of a log grid over its
range, a bisection (in log ``k_p``) for the largest stable ``k_p`` in range, then the same on a
finer grid around the best ``d_p`` (ties, the range's end stable for several ``d_p``: the
smallest IAE of the sampled step). ``bandwidth``, ``iae``: scipy's Nelder–Mead in log gains with the
verdict as a barrier (a failing point is +inf), from the best point of a coarse grid. Docs:
``docs/tuning.md``.

Holds :data:`POSITION_OBJECTIVES`, :func:`position_objective` and :func:`tune_position`. May
import numpy, scipy, :mod:`design.drive.plant`, :mod:`design.drive.position`,
:mod:`design.drive.responses`, :mod:`design.drive.specs`,
:mod:`design.drive.tune` (its :class:`TuneResult`) and :mod:`sysid`.
"""

from __future__ import annotations

import math
import time

import numpy as np
import scipy.optimize

from design.drive.plant import DEFAULT_OPTIONS, PDGains, PIGains, PlantOptions, outer_closed_loop
from design.drive.position import position_cascade, position_checks
from design.drive.responses import freqresp
from design.drive.specs import PositionSpec, SpeedSpec, TorqueSpec
from design.drive.tune import TuneResult
from sysid.errors import DataError
from sysid.models import DriveModel

__all__ = ["POSITION_OBJECTIVES", "position_objective", "tune_position"]

#: the position loop's objectives and what each means
POSITION_OBJECTIVES = {
    "stiffness": "k_p, N·m/rad (max)",
    "bandwidth": "-3 dB bandwidth of the continuous closed loop theta_ref -> theta_l, rad/s "
                 "(max)",
    "iae": "IAE of the sampled cascade's unit position step over IAE_HORIZON_S, s (min)"}
#: the horizon of the position step's IAE (s): a fixed window, so that the number compares
#: gains (the free-load step of a stiff PD settles in a fraction of it)
IAE_HORIZON_S = 2.0
#: grid points per range of the coarse search, bisection steps along k_p
_N_GRID, _N_BISECT = 7, 14


class _Problem:
    """The verdicts and objectives of one position loop (the inner loops fixed)."""

    def __init__(self, model, speed, torque, spec, speed_spec, torque_spec, options):
        self.args = (model, speed, torque)
        self.spec, self.sspec, self.tspec, self.options = spec, speed_spec, torque_spec, options
        self.calls = 0

    def cascade(self, g: PDGains):
        return position_cascade(*self.args, g, self.spec, self.sspec, self.tspec, self.options)

    def failed(self, g: PDGains) -> tuple[str, ...]:
        """The names of check's position rows at ``g`` that fail (empty: g passes)."""
        self.calls += 1
        m, sp, tq = self.args
        return tuple(c.name for c in position_checks(
            m, sp, tq, g, spec=self.spec, speed_spec=self.sspec, torque_spec=self.tspec,
            options=self.options) if not c.passed)

    def value(self, objective: str, g: PDGains) -> float:
        return position_objective(objective, *self.args, g, spec=self.spec,
                                  speed_spec=self.sspec, torque_spec=self.tspec,
                                  options=self.options)


def position_objective(objective: str, model: DriveModel, speed: PIGains, torque: PIGains,
                       gains: PDGains, *, spec: PositionSpec, speed_spec: SpeedSpec,
                       torque_spec: TorqueSpec,
                       options: PlantOptions = DEFAULT_OPTIONS) -> float:
    """The position loop's ``objective`` (:data:`POSITION_OBJECTIVES`) at ``gains``."""
    if objective == "stiffness":
        return float(gains.k_p)
    if objective == "bandwidth":
        W = outer_closed_loop(model, speed, torque, gains, options=options,
                              speed_filters=speed_spec.filters,
                              torque_filters=torque_spec.filters,
                              position_filters=spec.filters)
        return _bandwidth_3db(W[0, 0])
    if objective == "iae":
        p = _Problem(model, speed, torque, spec, speed_spec, torque_spec, options)
        c = p.cascade(gains)
        if not c.stable:
            return math.inf
        n = int(round(IAE_HORIZON_S / speed_spec.sample_time_s))
        return float(speed_spec.sample_time_s * np.sum(np.abs(1.0 - c.position_step(n))))
    raise DataError(f"tune --loop position: objective = {objective!r} is not one of "
                    f"{', '.join(POSITION_OBJECTIVES)}")


def _bandwidth_3db(T) -> float:
    """The lowest frequency where ``|T(jω)| = |T(0)|/√2`` (dense log grid, then brentq)."""
    t0 = abs(complex(freqresp(T, np.array([0.0]))[0]))
    w = np.logspace(-2, 4, 1200)
    mag = np.abs(freqresp(T, w))
    below = np.nonzero(mag < t0 / math.sqrt(2))[0]
    if t0 == 0 or not below.size:
        return math.inf if t0 else 0.0
    j = int(below[0])
    if j == 0:
        return float(w[0])

    def f(x):
        return abs(complex(freqresp(T, np.array([x]))[0])) - t0 / math.sqrt(2)

    return float(scipy.optimize.brentq(f, w[j - 1], w[j], xtol=1e-10 * w[j]))


def _largest_stable_kp(p: _Problem, d_p: float) -> PDGains | None:
    """The largest ``k_p`` in range that passes at ``d_p`` (log bisection between the range's
    ends); None when the range's low end fails."""
    lo, hi = p.spec.k_p_range
    if not p.failed(PDGains(hi, d_p)):
        return PDGains(hi, d_p)
    if p.failed(PDGains(lo, d_p)):
        return None
    a, b = math.log(lo), math.log(hi)
    for _ in range(_N_BISECT):
        mid = 0.5 * (a + b)
        if p.failed(PDGains(math.exp(mid), d_p)):
            b = mid
        else:
            a = mid
    return PDGains(math.exp(a), d_p)


def _log_grid(lo: float, hi: float, n: int) -> np.ndarray:
    return np.exp(np.linspace(math.log(lo), math.log(hi), n))


def tune_position(model: DriveModel, speed: PIGains, torque: PIGains, *, spec: PositionSpec,
                  speed_spec: SpeedSpec, torque_spec: TorqueSpec, objective: str = "stiffness",
                  start: PDGains | None = None,
                  options: PlantOptions = DEFAULT_OPTIONS) -> TuneResult:
    """The PD gains optimising ``objective`` under check's position rows (continuous and
    sampled stability, the ranges), the speed and torque loops ``speed``, ``torque`` inside;
    ``start`` (the project's gains; None: the middle of the ranges in log) is where the
    objective is reported before. No passing point: a one-line DataError naming the binding
    row."""
    if objective not in POSITION_OBJECTIVES:
        raise DataError(f"tune --loop position: objective = {objective!r} is not one of "
                        f"{', '.join(POSITION_OBJECTIVES)} (integral_gain is the PI loops')")
    t0 = time.process_time()
    p = _Problem(model, speed, torque, spec, speed_spec, torque_spec, options)
    (klo, khi), (dlo, dhi) = spec.k_p_range, spec.d_p_range
    if start is None:
        start = PDGains(math.sqrt(klo * khi), math.sqrt(dlo * dhi))
    rounds = 1
    if objective == "stiffness":
        best, d_grid = None, _log_grid(dlo, dhi, _N_GRID)
        for _ in range(2):          # coarse, then between the best point's neighbours
            found = [g for d in d_grid if (g := _largest_stable_kp(p, float(d)))]
            if not found:
                break
            top = max(g.k_p for g in found)
            # equally stiff (the range's end): the best-damped step, the smallest IAE
            ties = [g for g in found if g.k_p >= top * (1 - 1e-9)]
            g = min(ties, key=lambda x: p.value("iae", x)) if len(ties) > 1 else ties[0]
            if best is None or (g.k_p, -p.value("iae", g)) > (best.k_p,
                                                               -p.value("iae", best)):
                best = g
            j = int(np.argmin(np.abs(d_grid - best.d_p)))
            d_grid = _log_grid(float(d_grid[max(j - 1, 0)]),
                               float(d_grid[min(j + 1, len(d_grid) - 1)]), _N_GRID)
            rounds += 1
        gains = best
        status = "bisection along k_p per d_p, coarse to fine"
    else:
        sign = -1.0 if objective == "bandwidth" else 1.0

        def gains_at(x) -> PDGains:     # clipped: the range's ends are exact points
            return PDGains(min(max(math.exp(x[0]), klo), khi),
                           min(max(math.exp(x[1]), dlo), dhi))

        def cost(x):
            g = gains_at(x)
            if p.failed(g):
                return math.inf
            v = p.value(objective, g)
            return sign * v if math.isfinite(v) else math.inf

        grid = [(cost(np.log([k, d])), k, d) for k in _log_grid(klo, khi, _N_GRID)
                for d in _log_grid(dlo, dhi, _N_GRID)]
        c0, k0, d0 = min(grid)
        gains = None
        if math.isfinite(c0):
            res = scipy.optimize.minimize(cost, np.log([k0, d0]), method="Nelder-Mead",
                                          options={"xatol": 1e-4, "fatol": 1e-9,
                                                   "maxiter": 200})
            x = res.x if math.isfinite(res.fun) and res.fun <= c0 else np.log([k0, d0])
            gains = gains_at(x)
            rounds += int(res.nit)
        status = "Nelder-Mead in log gains, the verdict as a barrier"
    if gains is None or p.failed(gains):
        binding = p.failed(PDGains(klo, dlo)) or p.failed(start)
        raise DataError("tune --loop position: no PD gains in k_p "
                        f"{list(spec.k_p_range)}, d_p {list(spec.d_p_range)} pass check; "
                        f"binding: {', '.join(binding) or 'stability'} (widen the ranges or "
                        "retune the inner loops)")
    before = p.value(objective, start)
    after = p.value(objective, gains)
    if (after < before) if objective != "iae" else (after > before):
        if not p.failed(start):     # the project's own gains are better: keep them
            gains, after = start, before
    active = [c for c, hit in (
        (f"k_p_in_range = {gains.k_p:.6g} (bound {khi:g})",
         math.isclose(gains.k_p, khi, rel_tol=1e-6)),
        (f"d_p_in_range = {gains.d_p:.6g} (bounds {dlo:g}, {dhi:g})",
         math.isclose(gains.d_p, dhi, rel_tol=1e-6) or math.isclose(gains.d_p, dlo,
                                                                    rel_tol=1e-6)))
              if hit]
    if objective == "stiffness" and not active:
        active.append(f"stable (discrete or continuous): k_p = {gains.k_p:.6g} is the largest "
                      f"stable stiffness at d_p = {gains.d_p:.6g}")
    return TuneResult(loop="position", objective=objective, ms_max=math.nan, start=start,
                      gains=gains, objective_start=before, objective_value=after,
                      ms_continuous=math.nan, ms_discrete=math.nan, active=tuple(active),
                      status=status, iterations=p.calls, rounds=rounds,
                      solve_time_s=time.process_time() - t0)
