"""Fixed-structure tuning of a cascade PI (the speed or the torque loop) on the model (issue 21,
the core of ``jointlab tune``): an objective (the integral gain, MIGO (Åström and Hägglund); the
gain crossover; the IAE of the discrete loop's step) optimised under a bound on the sensitivity
peak and the margins, with the loop's firmware filters in the loop, continuous and discrete at
once.

The NLP (casadi, IPOPT) on a frequency grid: decision variables the PI gains scaled by the start
(the thesis-style design of :func:`design.drive.loops.design_speed` / ``design_torque``),
constraints ``|1 + L(jω_k)|² >= 1/Ms²`` for every grid frequency of both loops (L is linear in
``k`` and ``i``), the margin lenses and the initial-value control limit ``k ω_step <= u_max``
(speed). The grid is refined by exchange: after each solve the sensitivity is evaluated densely,
the frequencies where it exceeds the bound are added, and the NLP is solved again from the last
gains. The result is then verified with the verdict code of ``check``
(:func:`design.drive.loops.evaluate_speed` / ``evaluate_torque``): stability from the
closed-loop poles, never from the grid, and every spec; on the nominal model and on every
*verdict scenario* (the worst-case points a robust gate returned: an exchange in the parameter
space, as the grid's in frequency). Docs: ``docs/tuning.md``.

Holds :class:`TuneResult`, :class:`MeasuredLines`, :data:`OBJECTIVES`, :func:`tune_speed`,
:func:`tune_torque`, :func:`objective_of` and :func:`grid_sensitivity_peaks`. May import
numpy, casadi, python-control, :mod:`design.drive.loops`, :mod:`design.drive.plant`,
:mod:`design.drive.responses`, :mod:`design.drive.sampled`, :mod:`design.drive.filters`,
:mod:`design.drive.specs`, :mod:`design.drive.stepmetrics`, :mod:`design.drive.loopresult`
and :mod:`sysid`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import casadi as ca
import control as ct
import numpy as np

from design.drive.filters import filter_system, firmware_controller
from design.drive.loopresult import LoopResult
from design.drive.loops import (
    _filtered_torque_plant,
    _first_crossover,
    design_speed,
    design_torque,
    evaluate_speed,
    evaluate_torque,
    speed_plant_discrete,
    torque_plant_discrete,
)
from design.drive.plant import DEFAULT_OPTIONS, PDGains, PIGains, PlantOptions, speed_plant
from design.drive.responses import freqresp
from design.drive.sampled import zoh_with_speed_estimate
from design.drive.specs import SpeedSpec, TorqueSpec
from design.drive.stepmetrics import step_iae
from sysid.errors import DataError
from sysid.models import DriveModel
from sysid.serial import Record

__all__ = ["MeasuredLines", "OBJECTIVES", "TuneResult", "tune_speed", "tune_torque",
           "objective_of", "grid_sensitivity_peaks"]

#: the objectives (``[design.<loop>.tune] objective``) and what each maximises/minimises
OBJECTIVES = {"integral_gain": "i (max)", "bandwidth": "first gain crossover of the discrete "
              "loop, rad/s (max)", "iae": "IAE of the discrete loop's unit step, s (min)"}
#: points per decade of the dense verification grid
_DENSE = 2000
#: the half-width of the margin lenses across their arc/segment (ln|L| for the phase margin,
#: radians for the gain margin)
_LENS = 0.1
#: degrees the NLP's phase margin is asked above the spec's (check's crossing is exact)
_PM_PAD = 0.1
#: relative slack of the dense check against the bound (the exchange stops below it)
_SLACK = 1e-4
#: extra rounds the scenario-row exchange may take beyond the grid exchange's
_ROW_ROUNDS = 20
#: rounds of the parameter-space exchange (a robust gate's worst-case points)
_GATE_ROUNDS = 4


@dataclass(frozen=True)
class TuneResult(Record):
    """A tuned PI: the start and tuned ``gains``, the ``objective`` (:data:`OBJECTIVES`) at
    both (``objective_start``, ``objective_value``: verified numbers), the verified sensitivity
    peaks max|S| (continuous, discrete; dense grid) against ``ms_max``, the ``active``
    constraints at the optimum, and the solver's ``status``, ``iterations`` (summed over the
    exchange rounds), ``rounds`` and ``solve_time_s``. ``gate_rounds`` counts the rounds of the
    robust gate and ``verdict_scenarios`` the worst-case drives it added (0 without one)."""

    loop: str
    objective: str
    ms_max: float
    #: PIGains; PDGains for the position loop (design.drive.tune_position)
    start: PIGains | PDGains
    gains: PIGains | PDGains
    objective_start: float
    objective_value: float
    ms_continuous: float
    ms_discrete: float
    active: tuple[str, ...]
    status: str
    iterations: int
    rounds: int
    solve_time_s: float
    gate_rounds: int = 0
    verdict_scenarios: int = 0


@dataclass(frozen=True)
class MeasuredLines:
    """A measured frequency response of the loop's plant as the tuner's scenario: the lines
    ``omega`` (rad/s), ``G`` (complex, command → feedback with the computation delay, as
    :class:`sysid.frequency.response.MeasuredFRF` holds it) and the disc radius ``radius`` of
    ``Ĝ`` per line (κ·std at the confidence of the measured check). The constraint on line k is
    ``|1 + C Ĝ| >= 1/Ms + |C| radius_k``: the bound holds for every plant in the disc."""

    name: str
    omega: np.ndarray
    G: np.ndarray
    radius: np.ndarray


@dataclass(frozen=True)
class _Block:
    """Constraint rows ``|1 + k a + i b| - |k c + i d| >= 1/Ms`` (``c``, ``d``: the disc
    radius of L per unit gain; zero for a model)."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray | None = None
    d: np.ndarray | None = None


def _measured_block(m: MeasuredLines, spec: SpeedSpec | TorqueSpec) -> _Block:
    T = spec.sample_time_s
    z = np.exp(1j * m.omega * T)
    F = np.ones_like(z) if not spec.filters else freqresp(
        filter_system(spec.filters, dt=T), m.omega)
    beta = T * z / (z - 1.0)
    r = np.abs(F) * np.asarray(m.radius, float)
    return _Block(a=F * m.G, b=F * beta * m.G, c=r + 0j, d=r * beta)


@dataclass(frozen=True)
class _Responses:
    """The PI's plant on a grid, both domains: ``L = k a + i b``."""

    w_c: np.ndarray
    a_c: np.ndarray
    b_c: np.ndarray
    w_d: np.ndarray
    a_d: np.ndarray
    b_d: np.ndarray


def _pi_responses(Pc: np.ndarray, Pd: np.ndarray, w_c: np.ndarray, w_d: np.ndarray,
                  T: float) -> _Responses:
    """``L = k a + i b`` from the plant (filters inside) on both grids: the continuous PI
    ``k + i/s`` and the backward-Euler ``k + i T z/(z - 1)`` (design.drive.sampled.discrete_pi)."""
    z = np.exp(1j * w_d * T)
    return _Responses(w_c=w_c, a_c=Pc, b_c=Pc / (1j * w_c), w_d=w_d, a_d=Pd,
                      b_d=Pd * T * z / (z - 1.0))


def _responses(model: DriveModel, spec: SpeedSpec, options: PlantOptions, w_c: np.ndarray,
               w_d: np.ndarray) -> _Responses:
    """The speed PI's plant on both grids (the loops of :func:`design.drive.loops.speed_loops`)."""
    T = spec.sample_time_s
    G = speed_plant(model, load="free", options=options)
    Pc = freqresp(G, w_c)
    z = np.exp(1j * w_d * T)
    Pd = freqresp(zoh_with_speed_estimate(G, T), w_d) * z ** (-spec.delay_samples)
    if spec.filters:
        Pc = Pc * freqresp(filter_system(spec.filters), w_c)
        Pd = Pd * freqresp(filter_system(spec.filters, dt=T), w_d)
    return _pi_responses(Pc, Pd, w_c, w_d, T)


def _torque_responses(model: DriveModel, speed: PIGains, spec: TorqueSpec,
                      speed_spec: SpeedSpec, options: PlantOptions, w_c: np.ndarray,
                      w_d: np.ndarray) -> _Responses:
    """The torque PI's plant on both grids (the loops of :func:`design.drive.loops.
    torque_loops`: the speed loop with its filters inside, the torque loop's filters)."""
    T = spec.sample_time_s
    Pc = freqresp(_filtered_torque_plant(model, speed, spec, options, speed_spec.filters), w_c)
    Pd = freqresp(torque_plant_discrete(model, speed, spec=spec,
                                        speed_dt=speed_spec.sample_time_s,
                                        speed_delay=speed_spec.delay_samples, options=options,
                                        speed_filters=speed_spec.filters), w_d)
    if spec.filters:
        Pd = Pd * freqresp(filter_system(spec.filters, dt=T), w_d)
    return _pi_responses(Pc, Pd, w_c, w_d, T)


def _grids(T: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    w_c = np.logspace(-1, math.log10(10 * math.pi / T), n)
    w_d = np.logspace(-1, math.log10(math.pi / T) - 1e-6, n)
    return w_c, w_d


def _dense_grids(T: float) -> tuple[np.ndarray, np.ndarray]:
    return (np.logspace(-1, math.log10(10 * math.pi / T), int(_DENSE * 4.5)),
            np.logspace(-1, math.log10(math.pi / T) - 1e-6, int(_DENSE * 3.5)))


def grid_sensitivity_peaks(r: _Responses, gains: PIGains) -> tuple[float, float, float, float]:
    """max|S| = max 1/|1 + L| on the grids of ``r`` and where: (continuous, its ω, discrete,
    its ω)."""
    out = []
    for a, b, w in ((r.a_c, r.b_c, r.w_c), (r.a_d, r.b_d, r.w_d)):
        s = 1.0 / np.abs(1.0 + gains.k * a + gains.i * b)
        j = int(np.argmax(s))
        out += [float(s[j]), float(w[j])]
    return out[0], out[1], out[2], out[3]


def _first_grid_crossover(r: _Responses, gains: PIGains) -> float:
    """The first gain crossover of the discrete loop on the dense grid (log-interpolated; the
    Nyquist frequency when |L| stays above 1): the ``bandwidth`` objective's smooth number,
    verified afterwards by check's exact crossing."""
    lm = np.log(np.abs(gains.k * r.a_d + gains.i * r.b_d))
    j = np.flatnonzero((lm[:-1] >= 0) & (lm[1:] < 0))
    if not j.size:
        return float(r.w_d[-1]) if lm[-1] >= 0 else float(r.w_d[0])
    j0 = int(j[0])
    f = lm[j0] / (lm[j0] - lm[j0 + 1])
    return float(r.w_d[j0] * (r.w_d[j0 + 1] / r.w_d[j0]) ** f)


def _pm_shortfall(r: _Responses, gains: PIGains, pm: float | None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The dense grid's frequencies (both loops) next to a gain crossover whose phase margin
    is short of ``pm`` by more than 0.01°: the exchange adds them to the NLP's grid."""
    out = []
    for a, b, w in ((r.a_c, r.b_c, r.w_c), (r.a_d, r.b_d, r.w_d)):
        if pm is None:
            out.append(np.empty(0))
            continue
        L = gains.k * a + gains.i * b
        lm = np.log(np.abs(L))
        j = np.flatnonzero((lm[:-1] > 0) != (lm[1:] > 0))
        short = j[180.0 - np.degrees(np.abs(np.angle(L[j]))) < pm - 0.01]
        out.append(np.concatenate([w[short], w[np.minimum(short + 1, w.size - 1)]]))
    return out[0], out[1]




class _Objective(ca.Callback):
    """A black-box objective of the scaled gains ``x`` (a number of the verdict code: the IAE
    of the discrete loop's step, the dense grid's crossover), differentiated by central finite
    differences: IPOPT then runs with a limited-memory Hessian."""

    def __init__(self, f: Callable[[np.ndarray], float]):
        ca.Callback.__init__(self)
        self._f = f
        self.construct("tune_objective", {"enable_fd": True, "fd_method": "central",
                                          "fd_options": {"h": 1e-5}})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(2, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(1, 1)

    def eval(self, arg):
        return [float(self._f(np.asarray(arg[0], float).ravel()))]


def _lenses(margins: tuple[float | None, float | None], ms_max: float
            ) -> list[tuple[float, float]]:
    """The phase and gain margins as exclusion lenses ``(ln|L| / sr)² + (arg(-L) / st)² >= 1``
    around the critical point: ``(sr, st)`` per margin (:func:`_solve`)."""
    pm, gm = margins
    out = []
    if pm is not None and pm > 0:
        out.append((_LENS, math.radians(pm)))
    if gm is not None and ms_max > 1 and gm > 20 * math.log10(ms_max / (ms_max - 1)):
        out.append((gm * math.log(10) / 20, _LENS))    # beyond what max|S| implies
    return out


def _slack(blk: _Block, gains: PIGains, ms_max: float,
           lenses: list[tuple[float, float]]) -> np.ndarray:
    """Each row of ``blk`` at ``gains``, as :func:`_solve` states it, relative to its bound
    (``< 0``: violated): the scenario-row exchange's dense check."""
    L = gains.k * blk.a + gains.i * blk.b
    if blk.c is None:
        s = np.abs(1.0 + L) ** 2 * ms_max ** 2 - 1.0
    else:
        s = (np.abs(1.0 + L) - np.abs(gains.k * blk.c + gains.i * blk.d)) * ms_max - 1.0
    for sr, st in lenses:
        s = np.minimum(s, (np.log(np.abs(L) + 1e-300) / sr) ** 2 + (np.angle(-L) / st) ** 2
                       - 1.0)
    return s


def _rows(blk: _Block, idx: np.ndarray) -> _Block:
    """The rows ``idx`` of ``blk``."""
    return _Block(a=blk.a[idx], b=blk.b[idx], c=None if blk.c is None else blk.c[idx],
                  d=None if blk.d is None else blk.d[idx])


def _watch(s: np.ndarray) -> np.ndarray:
    """The rows an exchange starts with: the local minima of a block's slack over frequency
    (the resonances, the crossover region) and its three smallest."""
    n = s.size
    if n <= 8:
        return np.arange(n)
    interior = np.flatnonzero((s[1:-1] <= s[:-2]) & (s[1:-1] <= s[2:])) + 1
    return np.unique(np.concatenate([interior, np.argsort(s)[:3]]))


def _solve(r: _Responses, start: PIGains, x0: np.ndarray, ms_max: float, k_max: float,
           extra: tuple[_Block, ...] = (),
           margins: tuple[float | None, float | None] = (None, None),
           objective: Callable[[np.ndarray], float] | None = None,
           band: tuple[tuple[_Block, float, float, float], ...] = ()):
    """One IPOPT solve on the grid of ``r`` and the ``extra`` scenario rows (other models,
    measured lines with their discs): gains scaled by ``start``. ``objective``: a function of
    the scaled gains to minimise (None: ``-i/i0``, MIGO). ``band``: rows ``(block, ρ, lo, hi)``
    at single frequencies, ``lo <= |L|² - ρ|1 + L|² <= hi`` (:attr:`_Loop.band`)."""
    # decision variables: x = (k/k0, i/i0)
    x = ca.MX.sym("x", 2)
    k0, i0 = start.k, start.i
    # objective: the integral gain (MIGO), maximised; or the black box, minimised
    cb = None if objective is None else _Objective(objective)
    f = -x[1] if cb is None else cb(x)
    # constraints, as matrix products (thousands of rows for the scenarios): L = A x is linear
    # in x; the model rows |1 + L|^2 >= 1/Ms^2, the measured rows |1 + L| - |D x| >= 1/Ms
    # (the disc |ΔL| <= |C| κ std, smooth away from 1 + L = 0)
    blocks = (_Block(a=r.a_c, b=r.b_c), _Block(a=r.a_d, b=r.b_d), *extra)

    def lin(a, b):
        A = np.column_stack([k0 * a, i0 * b])
        return (ca.DM(A.real) @ x, ca.DM(A.imag) @ x)

    g, lbg = [], []
    model = [blk for blk in blocks if blk.c is None]
    if model:
        re, im = lin(np.concatenate([b.a for b in model]), np.concatenate([b.b for b in model]))
        g.append((1.0 + re) ** 2 + im ** 2)
        lbg.append(np.full(re.shape[0], 1.0 / ms_max ** 2))
    disc = [blk for blk in blocks if blk.c is not None]
    if disc:
        re, im = lin(np.concatenate([b.a for b in disc]), np.concatenate([b.b for b in disc]))
        rr, ri = lin(np.concatenate([b.c for b in disc]), np.concatenate([b.d for b in disc]))
        g.append(ca.sqrt((1.0 + re) ** 2 + im ** 2 + 1e-12) - ca.sqrt(rr ** 2 + ri ** 2 + 1e-24))
        lbg.append(np.full(re.shape[0], 1.0 / ms_max))
    # the phase and gain margins as exclusion regions around the critical point, in
    # (ln|L|, arg(-L)): a lens on the unit circle |arg(-L)| < PM and a lens on the negative
    # real axis |ln|L|| < GM (smooth, a little larger than the arc and the segment they stand
    # for; check's verdict decides afterwards)
    lenses = _lenses(margins, ms_max)
    if lenses:
        re, im = lin(np.concatenate([b.a for b in blocks]), np.concatenate([b.b for b in blocks]))
        lnr = 0.5 * ca.log(re ** 2 + im ** 2 + 1e-30)
        th = ca.atan2(-im, -re)
        for sr, st in lenses:
            g.append((lnr / sr) ** 2 + (th / st) ** 2)
            lbg.append(np.ones(re.shape[0]))
    ubg = [np.full(v.size, np.inf) for v in lbg]
    for blk, rho, lo, hi in band:
        re, im = lin(blk.a, blk.b)
        g.append(re ** 2 + im ** 2 - rho * ((1.0 + re) ** 2 + im ** 2))
        lbg.append(np.full(re.shape[0], lo))
        ubg.append(np.full(re.shape[0], hi))
    g = ca.vertcat(*g)
    lbg = np.concatenate(lbg)
    ubg = np.concatenate(ubg)
    # initial guess: the last gains (the start on the first round); bounds keep both gains > 0
    # and the initial control signal k ω_step within the actuator limit
    lbx = [1e-3, 1e-3]
    ubx = [min(1e3, k_max / k0), 1e3]
    # solve
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
            "ipopt.tol": 1e-10, "ipopt.max_iter": 500}
    if cb is not None:   # no second derivatives of a black box; its FD noise is ~1e-9
        opts.update({"ipopt.hessian_approximation": "limited-memory", "ipopt.tol": 1e-6,
                     "ipopt.acceptable_tol": 1e-4, "ipopt.max_iter": 60})
    solver = ca.nlpsol("tune", "ipopt", {"x": x, "f": f, "g": g}, opts)
    t0 = time.process_time()
    sol = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    stats = solver.stats()
    status = str(stats.get("return_status", ""))
    ok = bool(stats.get("success", False)) or status == "Solved_To_Acceptable_Level"
    return (np.asarray(sol["x"]).ravel(), status, ok, int(stats.get("iter_count", 0)),
            time.process_time() - t0)


@dataclass(frozen=True)
class _Loop:
    """What the generic tuner needs of one loop: its ``name``, sample time ``T``, the bound on
    ``k`` (the control limit; inf: none), the responses ``L = k a + i b`` of a drive on two
    grids, check's verdict of a drive and gains (:class:`design.drive.loopresult.LoopResult`)
    and the discrete open loop of a drive and gains (the IAE objective's step)."""

    name: str
    T: float
    k_max: float
    margins: tuple[float | None, float | None]
    responses: Callable[[DriveModel, np.ndarray, np.ndarray], _Responses]
    verdict: Callable[[DriveModel, PIGains], LoopResult]
    discrete_loop: Callable[[DriveModel, PIGains], ct.StateSpace]
    control_step: float | None = None     # ω_step of the initial-value check (speed)
    #: the frequency specs as rows at their bound, 1 % inside: (ω, ρ, lo, hi) for ``lo <=
    #: |L(jω)|² - ρ |1 + L(jω)|² <= hi`` in both loops. Speed: |L| <= 1 at the crossover
    #: limit (ρ = 0, hi = 1); torque: the -3 dB bandwidth window, |T| >= 1/√2 at its low end
    #: (ρ = 1/2, lo = 0) and <= 1/√2 at its high end (hi = 0). Exact where |L| (|T|) falls
    #: through the band once; check's verdict decides.
    band: tuple[tuple[float, float, float, float], ...] = ()


def _speed_loop(spec: SpeedSpec, options: PlantOptions, model: DriveModel) -> _Loop:
    u_max = 1.0 if options.actuation == "duty" else model.motor.tau_max
    plants: dict[int, ct.StateSpace] = {}

    def discrete_loop(m: DriveModel, g: PIGains) -> ct.StateSpace:
        P = plants.get(id(m))
        if P is None:
            P = plants[id(m)] = speed_plant_discrete(m, spec=spec, options=options)
        return ct.series(firmware_controller(g, spec.filters, dt=spec.sample_time_s), P)

    return _Loop(name="speed", T=spec.sample_time_s, k_max=u_max / spec.speed_step_rad_s,
                 margins=_margins(spec),
                 responses=lambda m, wc, wd: _responses(m, spec, options, wc, wd),
                 verdict=lambda m, g: evaluate_speed(m, g, spec=spec, options=options,
                                                     with_report=False),
                 discrete_loop=discrete_loop, control_step=spec.speed_step_rad_s,
                 # no row for an unbounded crossover (a response at ω = inf is not a number)
                 band=((0.99 * spec.bandwidth_max_rad_s, 0.0, -np.inf, 1.0),)
                 if math.isfinite(spec.bandwidth_max_rad_s) else ())


def _torque_loop(spec: TorqueSpec, speed: PIGains, speed_spec: SpeedSpec,
                 options: PlantOptions) -> _Loop:
    bw, tol = spec.bandwidth_rad_s, spec.bandwidth_tolerance

    def discrete_loop(m: DriveModel, g: PIGains) -> ct.StateSpace:
        P = torque_plant_discrete(m, speed, spec=spec, speed_dt=speed_spec.sample_time_s,
                                  speed_delay=speed_spec.delay_samples, options=options,
                                  speed_filters=speed_spec.filters)
        return ct.series(firmware_controller(g, spec.filters, dt=spec.sample_time_s), P)

    return _Loop(name="torque", T=spec.sample_time_s, k_max=math.inf, margins=_margins(spec),
                 responses=lambda m, wc, wd: _torque_responses(m, speed, spec, speed_spec,
                                                               options, wc, wd),
                 verdict=lambda m, g: evaluate_torque(m, speed, g, spec=spec,
                                                      speed_spec=speed_spec, options=options,
                                                      with_report=False),
                 discrete_loop=discrete_loop,
                 band=((bw * (1 - tol) * 1.01, 0.5, 0.0, np.inf),
                       (bw * (1 + tol) * 0.99, 0.5, -np.inf, 0.0)))


def _margins(spec: SpeedSpec | TorqueSpec) -> tuple[float | None, float | None]:
    # a hair above the specs: the grid's margins are not check's exact crossings
    return (None if spec.phase_margin_deg is None else spec.phase_margin_deg + _PM_PAD,
            None if spec.gain_margin_min_db is None else spec.gain_margin_min_db + 0.05)


def _iae(loop: _Loop, model: DriveModel, gains: PIGains) -> float:
    """The IAE of the discrete loop's unit step (:func:`design.drive.stepmetrics.step_iae`, the
    response check's step metrics use); inf when the closed loop is not stable."""
    T = ct.feedback(loop.discrete_loop(model, gains), 1)
    if np.max(np.abs(np.linalg.eigvals(T.A)), initial=0.0) >= 1.0 - 1e-12:
        return math.inf
    return step_iae(T)


def _objective_fn(objective: str, loop: _Loop, model: DriveModel, dense: _Responses,
                  start: PIGains) -> Callable[[np.ndarray], float] | None:
    """The NLP's objective of the scaled gains, normalised to about 1 at the start (None: the
    integral gain, linear in the gains)."""
    if objective == "integral_gain":
        return None

    def gains(x):
        return PIGains(max(float(start.k * x[0]), 0.0), max(float(start.i * x[1]), 0.0))

    if objective == "bandwidth":
        w0 = _first_grid_crossover(dense, start)
        return lambda x: -_first_grid_crossover(dense, gains(x)) / w0
    e0 = _iae(loop, model, start)
    # an unstable candidate (IPOPT may step there between feasible points) scores 10 x start
    return lambda x: min(_iae(loop, model, gains(x)) / e0, 10.0)


def _verified_objective(objective: str, loop: _Loop, model: DriveModel, gains: PIGains,
                        result: LoopResult | None = None) -> float:
    """The objective as check's own numbers give it: ``i``; the first gain crossover of the
    discrete loop's verdict; the IAE of its step."""
    if objective == "integral_gain":
        return gains.i
    if objective == "bandwidth":
        result = result or loop.verdict(model, gains)
        wc = _first_crossover(result.verdict.discrete)
        return math.nan if wc is None else float(wc)
    return _iae(loop, model, gains)


def _better(objective: str, a: float, b: float) -> bool:
    """``a`` better than ``b`` for ``objective``."""
    if math.isnan(b):
        return not math.isnan(a)
    return a < b if objective == "iae" else a > b


def _tune_loop_at(loop: _Loop, model: DriveModel, start: PIGains, ms: float, n_grid: int,
                  max_rounds: int, dense: _Responses, extra: tuple[_Block, ...] = (),
                  objective: Callable[[np.ndarray], float] | None = None,
                  x0: np.ndarray | None = None):
    """The NLP at the sensitivity bound ``ms`` with grid exchange: (gains, peaks, status, ok,
    iterations, seconds, rounds)."""
    w_c, w_d = _grids(loop.T, n_grid)
    x0 = np.array([1.0, 1.0]) if x0 is None else x0
    iters, secs, rounds = 0, 0.0, 0
    # the scenario rows (other drives, measured lines: thousands) by exchange too: the NLP
    # holds the rows near their bound, every row is checked densely after each solve and the
    # violated ones join. An optimum of the subset that satisfies every row is a KKT point of
    # the whole problem (the rows left out are inactive there), at a fraction of the
    # NLP-building and IPOPT cost (docs/tuning.md).
    lenses = _lenses(loop.margins, ms)
    g0 = PIGains(float(start.k * x0[0]), float(start.i * x0[1]))
    held = [_watch(_slack(blk, g0, ms, lenses)) for blk in extra]
    band = []
    for w, rho, lo, hi in loop.band:
        rb = loop.responses(model, np.array([w]), np.array([min(w, w_d[-1])]))
        band.append((_Block(a=rb.a_c, b=rb.b_c), rho, lo, hi))
        if w < w_d[-1]:     # above Nyquist the discrete loop has no such frequency
            band.append((_Block(a=rb.a_d, b=rb.b_d), rho, lo, hi))
    while True:
        rounds += 1
        r = loop.responses(model, w_c, w_d)
        subset = tuple(_rows(blk, idx) for blk, idx in zip(extra, held, strict=True) if idx.size)
        x, status, ok, it, dt = _solve(r, start, x0, ms, loop.k_max, subset, loop.margins,
                                       objective, tuple(band))
        iters, secs = iters + it, secs + dt
        gains = PIGains(float(start.k * x[0]), float(start.i * x[1]))
        joined = False
        for j, blk in enumerate(extra):
            s = _slack(blk, gains, ms, lenses)
            bad = np.setdiff1d(np.flatnonzero(s < -_SLACK), held[j])
            if bad.size:
                held[j] = np.union1d(held[j], np.concatenate([bad, _watch(s)]))
                joined = True
        peaks = grid_sensitivity_peaks(dense, gains)
        short_c, short_d = _pm_shortfall(dense, gains, loop.margins[0])
        if not joined and ((max(peaks[0], peaks[2]) <= ms * (1 + _SLACK) and not short_c.size
                            and not short_d.size) or rounds >= max_rounds):
            return gains, peaks, status, ok, iters, secs, rounds
        if joined and rounds >= max_rounds + _ROW_ROUNDS:   # never return a violated row
            return gains, peaks, "scenario rows not converged", False, iters, secs, rounds
        if joined:
            x0 = x
            continue
        # exchange: add the dense grid's violating peaks and gain crossovers and solve again
        w_c = np.unique(np.concatenate([w_c, [peaks[1]], short_c]))
        w_d = np.unique(np.concatenate([w_d, [peaks[3]], short_d]))
        x0 = x


def _tune_at(model: DriveModel, spec: SpeedSpec, options: PlantOptions, start: PIGains,
             ms: float, k_max: float, n_grid: int, max_rounds: int, dense: _Responses,
             extra: tuple[_Block, ...] = (),
             margins: tuple[float | None, float | None] = (None, None)):
    """The speed PI's MIGO NLP at the bound ``ms`` with grid exchange (bench/tune.py's entry,
    whose brute-force grid has the same constraints: max|S|, the ``margins``, ``k_max``; not
    the crossover row): (gains, peaks, status, ok, iterations, seconds, rounds)."""
    loop = _speed_loop(spec, options, model)
    loop = _Loop(**{**loop.__dict__, "k_max": k_max, "margins": margins, "band": ()})
    return _tune_loop_at(loop, model, start, ms, n_grid, max_rounds, dense, extra)


def _scenario_blocks(loop: _Loop, models: Sequence[DriveModel]) -> tuple[_Block, ...]:
    """Each drive of ``models`` as constraint rows on a coarse grid (120 points) of both loops."""
    w_c, w_d = _grids(loop.T, 120)
    out: tuple[_Block, ...] = ()
    for m in models:
        r = loop.responses(m, w_c, w_d)
        out += (_Block(a=r.a_c, b=r.b_c), _Block(a=r.a_d, b=r.b_d))
    return out


def _tune(loop: _Loop, model: DriveModel, *, ms_max: float, start: PIGains, objective: str,
          n_grid: int, max_rounds: int, bisections: int,
          measured: Sequence[MeasuredLines], scenarios: Sequence[DriveModel],
          verify: Callable[[PIGains], tuple[str, ...]] | None,
          gate: Callable[[PIGains], tuple[tuple[str, ...], tuple[DriveModel, ...]]] | None,
          measured_spec) -> TuneResult:
    """The generic tuner of :func:`tune_speed` and :func:`tune_torque`."""
    if not (math.isfinite(ms_max) and ms_max > 1.0):
        raise DataError(f"tune: modulus_margin_max = {ms_max!r} must be > 1 (max|S|; 1.4-2 "
                        "is usual)")
    if objective not in OBJECTIVES:
        raise DataError(f"tune: objective = {objective!r} is not one of "
                        f"{', '.join(OBJECTIVES)}")
    dense = loop.responses(model, *_dense_grids(loop.T))
    extra = tuple(_measured_block(m, measured_spec) for m in measured)
    extra += _scenario_blocks(loop, scenarios)
    tally = {"iters": 0, "secs": 0.0, "rounds": 0}
    cuts: list[DriveModel] = []     # the verdict scenarios (worst-case drives of the gate)

    def failures(gains: PIGains) -> tuple[str, ...]:
        """check's verdict on the nominal drive, every verdict scenario and ``verify``."""
        for tag, m in (("", model), *((f" (worst-case drive {j + 1})", c)
                                      for j, c in enumerate(cuts))):
            r = loop.verdict(m, gains)
            failed = tuple(c.name + tag for c in r.specs if not c.passed)
            if failed:
                return failed
        return tuple(verify(gains)) if verify is not None else ()

    def attempt(ms: float, blocks, fn=None, x0=None):
        out = _tune_loop_at(loop, model, start, ms, n_grid, max_rounds, dense, blocks, fn, x0)
        tally["iters"] += out[4]
        tally["secs"] += out[5]
        tally["rounds"] += out[6]
        gains, peaks, status, ok = out[:4]
        failed: tuple[str, ...] = ()
        if not ok and fn is None:   # name what check says of IPOPT's last point: the binding
            # specs (a black-box objective's last point is a candidate like any other: the
            # verdict decides)
            r = loop.verdict(model, gains)
            failed = (*(c.name for c in r.specs if not c.passed), f"IPOPT: {status}")
        elif max(peaks[0], peaks[2]) > ms * (1 + 1e-3):
            failed = (f"max|S| = {max(peaks[0], peaks[2]):.4g} above {ms:.4g}",)
        else:
            failed = failures(gains)
        return gains, peaks, status, failed

    def best_bound(blocks, fn=None, x0_of=None, n_bis=bisections, hi=ms_max, guess=None):
        """The candidate at the largest bound in (1, ``hi``] whose optimum passes (bisection
        when the one at ``hi`` fails; first at ``guess`` when given, the MIGO point's bound):
        (candidate, bound, (the failures at the tightest failing bound, that bound)), or (first
        failure, None, ...)."""
        first = attempt(hi, blocks, fn, x0_of)
        if not first[3]:
            return first, hi, ((), hi)
        if "Infeasible" in first[2]:
            return first, None, (first[3], hi)   # a smaller bound only adds constraints
        lo_ms, hi_ms, found, bound, above = 1.0, hi, None, None, first[3]
        if guess is not None and guess < hi:
            trial = attempt(guess, blocks, fn, x0_of)
            if trial[3]:
                hi_ms, above = guess, trial[3]
            else:
                lo_ms, found, bound = guess, trial, guess
        for _ in range(n_bis):
            mid = 0.5 * (lo_ms + hi_ms)
            trial = attempt(mid, blocks, fn, x0_of)
            if trial[3]:
                hi_ms, above = mid, trial[3]
            else:
                lo_ms, found, bound = mid, trial, mid
        return (found, bound, (above, hi_ms)) if found is not None else (first, None,
                                                                         (above, hi_ms))

    gate_rounds = 0
    while True:
        blocks = extra + _scenario_blocks(loop, cuts)
        best, bound, above = best_bound(blocks)
        if bound is None:
            tail = "" if "Infeasible" in best[2] else " (bisection)"
            raise DataError(f"tune: no {loop.name} PI passes check with max|S| <= "
                            f"{ms_max:.4g}{tail}; binding: {', '.join(best[3])}; relax "
                            f"[design.{loop.name}] or modulus_margin_max")
        value = _verified_objective(objective, loop, model, best[0])
        if objective != "integral_gain":
            # the objective's NLP from the MIGO optimum (a verified point), with its own
            # bisection; the best verified of it, the MIGO point and the start is the answer
            fn = _objective_fn(objective, loop, model, dense, best[0])
            x0 = np.array([best[0].k / start.k, best[0].i / start.i])
            pool = [best_bound(blocks, fn, x0, n_bis=min(bisections, 3), guess=bound)]
            peaks = grid_sensitivity_peaks(dense, start)
            if max(peaks[0], peaks[2]) <= ms_max and not failures(start):
                pool.append(((start, peaks, "start (the thesis-style design)", ()), ms_max,
                             ((), ms_max)))
            for cand, b2, ab2 in pool:
                if b2 is None:
                    continue
                v2 = _verified_objective(objective, loop, model, cand[0])
                if _better(objective, v2, value):
                    best, bound, value, above = cand, b2, v2, ab2
        if gate is None:
            break
        gate_rounds += 1
        failed, worst = gate(best[0])
        if not failed:
            break
        if gate_rounds >= _GATE_ROUNDS or not worst:
            raise DataError(f"tune: no {loop.name} PI passes the robust gate with max|S| <= "
                            f"{ms_max:.4g} after {gate_rounds} rounds of worst-case drives; "
                            f"binding: {', '.join(failed)}; relax [design.{loop.name}] or "
                            "modulus_margin_max")
        cuts += list(worst)
    gains, (mc, wc, md, wd), status, _ = best
    active = []
    for tag, m, w in (("continuous", mc, wc), ("discrete", md, wd)):
        if m >= bound * (1 - 1e-3):
            why = "modulus_margin_max" if bound == ms_max else "check's specs (bisection)"
            active.append(f"max|S| ({tag}) = {m:.4g} at {w:.4g} rad/s ({why})")
    if math.isfinite(loop.k_max) and gains.k >= loop.k_max * (1 - 1e-6):
        active.append(f"k·ω_step = {gains.k * loop.control_step:.4g} (control limit)")
    if bound < ms_max and above[0]:   # what the bisection's next bound up fails on
        active.append(f"{', '.join(above[0])} (fails at max|S| <= {above[1]:.4g}, just above "
                      f"the bisection's {bound:.4g})")
    if cuts:
        active.append(f"{len(cuts)} worst-case drive(s) of the robust gate")
    return TuneResult(loop=loop.name, objective=objective, ms_max=float(ms_max),
                      start=start, gains=gains,
                      objective_start=_verified_objective(objective, loop, model, start),
                      objective_value=value, ms_continuous=mc, ms_discrete=md,
                      active=tuple(active), status=status, iterations=tally["iters"],
                      rounds=tally["rounds"], solve_time_s=float(tally["secs"]),
                      gate_rounds=gate_rounds, verdict_scenarios=len(cuts))


def objective_of(objective: str, model: DriveModel, gains: PIGains, *,
                 spec: SpeedSpec | TorqueSpec, speed: PIGains | None = None,
                 speed_spec: SpeedSpec = SpeedSpec(),
                 options: PlantOptions = DEFAULT_OPTIONS) -> float:
    """The ``objective`` (:data:`OBJECTIVES`) of ``gains`` as the tuner verifies it: the speed
    loop of ``spec`` (a :class:`SpeedSpec`), or the torque loop of ``spec`` (a
    :class:`TorqueSpec`) on the speed loop ``speed`` of ``speed_spec``."""
    if isinstance(spec, SpeedSpec):
        loop = _speed_loop(spec, options, model)
    else:
        if speed is None:
            raise DataError("objective_of: the torque loop needs the speed gains (speed=)")
        loop = _torque_loop(spec, speed, speed_spec, options)
    return _verified_objective(objective, loop, model, gains)


def tune_speed(model: DriveModel, *, spec: SpeedSpec = SpeedSpec(), ms_max: float = 1.7,
               options: PlantOptions = DEFAULT_OPTIONS, start: PIGains | None = None,
               n_grid: int = 300, max_rounds: int = 6, bisections: int = 10,
               measured: Sequence[MeasuredLines] = (), scenarios: Sequence[DriveModel] = (),
               verify: Callable[[PIGains], tuple[str, ...]] | None = None,
               objective: str = "integral_gain",
               gate: Callable[[PIGains], tuple[tuple[str, ...], tuple[DriveModel, ...]]]
               | None = None) -> TuneResult:
    """The speed PI with the best ``objective`` (:data:`OBJECTIVES`; default the largest
    integral gain) whose sensitivity peak max|S| stays at or below ``ms_max`` in the continuous
    and the discrete loop (with the loop's filters), the initial control signal within the
    actuator limit, both closed loops stable (poles) and every spec of ``check``
    (:func:`design.drive.loops.evaluate_speed`) passed.

    The specs the NLP does not model (phase margin, overshoot, settling time, crossover) are
    enforced by tightening the bound (bisection below ``ms_max``) until ``check``'s verdict
    passes (the sufficient ``max|S| <= 1/(2 sin(PM/2))`` alone costs a third of the integral
    gain on the thesis drive). Infeasible: a :class:`sysid.errors.DataError` naming the
    binding constraint.

    ``measured``: measured FRFs of the loop (:class:`MeasuredLines`), each line a constraint
    with its disc. ``scenarios``: further drive models (the robust gate's draws), each on a
    coarse grid of both loops. ``verify``: more of ``check``'s verdicts on a candidate (the
    measured checks): the names of those that fail; a candidate passes only when it and
    ``evaluate_speed`` pass. ``gate``: a robust gate run on the result (``check
    --worst-case``): the names of the rows it fails and the worst-case drives where they fail;
    each such drive becomes a scenario (its grid rows and its verdict: every spec must pass on
    it) and the tuning is repeated, for up to 4 rounds."""
    start = start or design_speed(model, spec=spec, options=options)
    return _tune(_speed_loop(spec, options, model), model, ms_max=ms_max, start=start,
                 objective=objective, n_grid=n_grid, max_rounds=max_rounds,
                 bisections=bisections, measured=measured, scenarios=scenarios, verify=verify,
                 gate=gate, measured_spec=spec)


def tune_torque(model: DriveModel, speed: PIGains, *, spec: TorqueSpec = TorqueSpec(),
                speed_spec: SpeedSpec = SpeedSpec(), ms_max: float = 2.0,
                options: PlantOptions = DEFAULT_OPTIONS, start: PIGains | None = None,
                n_grid: int = 300, max_rounds: int = 6, bisections: int = 8,
                measured: Sequence[MeasuredLines] = (), scenarios: Sequence[DriveModel] = (),
                verify: Callable[[PIGains], tuple[str, ...]] | None = None,
                objective: str = "integral_gain",
                gate: Callable[[PIGains], tuple[tuple[str, ...], tuple[DriveModel, ...]]]
                | None = None) -> TuneResult:
    """The torque PI (on the speed loop ``speed`` of ``speed_spec``, its filters inside) by
    the same machinery as :func:`tune_speed`: ``objective`` under max|S| <= ``ms_max`` and the
    margins on both loops, verified by :func:`design.drive.loops.evaluate_torque` (the
    bandwidth range, overshoot, settling time and Routh rows included); started from the
    Section 5.3.2 design (:func:`design.drive.loops.design_torque`). No control limit (the
    torque PI commands a speed reference)."""
    start = start or design_torque(model, speed, spec=spec, options=options,
                                   speed_filters=speed_spec.filters)
    return _tune(_torque_loop(spec, speed, speed_spec, options), model, ms_max=ms_max,
                 start=start, objective=objective, n_grid=n_grid, max_rounds=max_rounds,
                 bisections=bisections, measured=measured, scenarios=scenarios, verify=verify,
                 gate=gate, measured_spec=spec)
