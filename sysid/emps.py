"""Closed-loop direct simulation of the EMPS (the benchmark's ``Simulation_EMPS*.m`` / Simulink).

The EMPS (Janot, Gautier, Brunot 2019) is a rigid ball-screw axis with a pure integrator, so its
model can only be validated in closed loop. The benchmark's Simulink model ``Simulink_EMPS_Rigide``
is rebuilt here:

* **plant** (continuous): M q̈ = gτ·vir − F_vd q̇ − F_vs sign(q̇) − offset (the IDM of
  :mod:`sysid.idim`; asymmetric friction when the parameters are the asymmetric ones);
* **controller** (discrete, Ts = the log's mean interval, 1 ms, ZOH): P position / P velocity
  cascade ν = kp·kv·(q_ref − q) − kv·q̇_est, with q̇_est the backward difference of the position
  filtered by ``velocity_filter`` (q_f(k) = 0.5·q(k) + 0.5·q(k−1)), vir = sat(ν, ±10 V);
  an optional input disturbance (the PULSES data set's 5 V pulses) is added to ν before the
  saturation.

Integration. Between two samples the voltage is constant, so the plant is a first-order linear ODE
in q̇ as long as sign(q̇) does not change, and it is integrated **exactly** (exponential solution).
A zero crossing of q̇ inside a step is located exactly; at q̇ = 0 the Coulomb term is treated as
stiction in Filippov's sense: the axis stays at rest while |gτ·vir − offset| ≤ F_vs (no chattering)
and breaks away in the direction of the net force otherwise. Simulink's ode45 with ``ZeroCross
off`` and MaxStep Ts/10 chatters around q̇ = 0 instead, which averages to the same sliding motion
but leaves O(1e-4 m/s) velocity ripple and acceleration spikes at rest; the difference shows mostly
in the acceleration error.

Why not the simulator core. The twin, the gray-box model and the design step the exact ZOH map
of a linear plant with the non-linear friction held over a step (:mod:`sysid.discrete`). This
loop cannot: the Coulomb term switches *inside* a sample period (the zero crossing of q̇ is
located exactly and the motion continues on the other branch), and the benchmark's "sign"
variant reproduces Simulink's RK4-like chattering with sub-steps. Holding the friction over a
step, as the core does, changes the published error figures. The friction itself is the
:mod:`sysid.friction_models` class of the identified model (its per-direction branches and
stick band), so the equations are shared.

Comparison (as ``Simulation_EMPS.m``): the simulated q, q̇, q̈ and force gτ·vir_s at the samples,
from sample ``n_border`` (1-based) on, against the *processed* measurements: q_f (Butterworth
100 Hz, filtfilt), q̇_f and q̈_f (diffcent of q_f) and the measured force gτ·vir (unfiltered);
relative error = 100·‖x − x̂‖/‖x‖.

Imports :mod:`sysid.idim` (the processing), :mod:`sysid.friction_models`,
:mod:`sysid.fit_records`; never the twin.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from sysid.data import Log
from sysid.errors import DataError
from sysid.fit_records import EMPSSummary
from sysid.friction_models import AsymmetricFriction, CoulombViscousFriction
from sysid.idim import process_axis
from sysid.results import FitResult
from sysid.serial import plain

__all__ = ["EMPSSimulation", "EMPS_GTAU", "EMPS_KP", "EMPS_KV", "PUBLISHED_SIMULATION_ERRORS",
           "relative_error_percent", "simulate_emps"]

EMPS_KP = 160.18  #: position gain, 1/s
EMPS_KV = 243.45  #: velocity gain, V/(m/s)
EMPS_GTAU = 35.15065188248547  #: drive gain, N/V (``gtau`` in the .mat files)

#: EMPS_Description.pdf §4.2 (Simulink, ode45, MaxStep Ts/10), relative errors in %
PUBLISHED_SIMULATION_ERRORS: dict[str, dict[str, float]] = {
    "DATA_EMPS": {"position": 0.013752, "velocity": 0.22911, "acceleration": 8.6036,
                  "force": 5.848},
    "DATA_EMPS_PULSES": {"position": 0.0080248, "velocity": 0.47888,
                         "acceleration": 19.8152, "force": 8.9409},
}


def relative_error_percent(x, x_hat) -> float:
    """100·‖x − x̂‖/‖x‖ (the benchmark's "relative error, % of norm")."""
    x = np.asarray(x, dtype=float)
    norm = float(np.linalg.norm(x))
    if norm == 0.0:
        return float("nan")
    return 100.0 * float(np.linalg.norm(x - np.asarray(x_hat, dtype=float))) / norm


@dataclass(frozen=True)
class EMPSSimulation:
    """A closed-loop simulation of the EMPS and its comparison with the measurements.

    Arrays have the log's length, one value per controller sample ``t``: ``q``, ``dq``, ``ddq``
    (simulated position, velocity, acceleration; ``ddq`` just after the sample, with the new
    voltage), ``vir`` (saturated controller output, V), ``force`` (gτ·vir, N). ``measured`` holds
    the processed measurements the errors are computed against (``q_f``, ``dq_f``, ``ddq_f``,
    ``force``). ``relative_errors`` (%) has ``position``, ``velocity``, ``acceleration``,
    ``force`` over samples ``n_border − 1 …`` (0-based). ``settings`` and ``params`` are
    JSON-plain; ``n_saturated`` counts saturated samples, ``n_stuck`` samples ending at rest.
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    vir: np.ndarray
    force: np.ndarray
    measured: Mapping[str, np.ndarray]
    relative_errors: Mapping[str, float]
    params: Mapping[str, float]
    settings: Mapping = field(default_factory=dict)
    n_saturated: int = 0
    n_stuck: int = 0
    source: str = ""

    def summary(self) -> EMPSSummary:
        """What the artifact stores of the run (the signals stay in memory)."""
        return EMPSSummary(source=self.source,
                           relative_errors_percent=plain(dict(self.relative_errors)),
                           params=plain(dict(self.params)), settings=plain(dict(self.settings)),
                           n_samples=int(self.t.size), n_saturated=int(self.n_saturated),
                           n_stuck=int(self.n_stuck))


@dataclass(frozen=True)
class _Axis:
    """The rigid axis M q̈ = F − τ_f(q̇) − offset with a friction model of
    :mod:`sysid.friction_models` (Coulomb-viscous or its asymmetric form: per direction of
    motion a viscous coefficient and a Coulomb level, :meth:`branch`; static friction holds the
    net force within ``stick_band()``)."""

    mass: float
    friction: CoulombViscousFriction | AsymmetricFriction
    offset: float

    def accel(self, v: float, force: float) -> float:
        """q̈ just after a sample (Filippov at rest: 0 unless the net force breaks away)."""
        s = self.direction(v, force)
        if s == 0:
            return 0.0
        fv, fc = self.friction.branch(s)
        return (force - self.offset - fc * s - fv * v) / self.mass

    def direction(self, v: float, force: float) -> int:
        if v > 0:
            return 1
        if v < 0:
            return -1
        net = force - self.offset
        lo, hi = self.friction.stick_band()
        if net > hi:
            return 1
        if net < lo:
            return -1
        return 0

    def accel_sign(self, v: float, force: float) -> float:
        """q̈ with plain sign(q̇), sign(0) = 0 (no stiction logic)."""
        if v > 0:
            fv, fc = self.friction.branch(1)
            return (force - self.offset - fc - fv * v) / self.mass
        if v < 0:
            fv, fc = self.friction.branch(-1)
            return (force - self.offset + fc - fv * v) / self.mass
        return (force - self.offset) / self.mass

    def rk4(self, q: float, v: float, force: float, h: float, steps: int
            ) -> tuple[float, float]:
        """``steps`` classical RK4 steps of size ``h`` with plain sign(q̇) (chatters at rest)."""
        acc = self.accel_sign
        for _ in range(steps):
            a1 = acc(v, force)
            v2 = v + 0.5 * h * a1
            a2 = acc(v2, force)
            v3 = v + 0.5 * h * a2
            a3 = acc(v3, force)
            v4 = v + h * a3
            a4 = acc(v4, force)
            q += h / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4)
            v += h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        return q, v

    def step(self, q: float, v: float, force: float, h: float) -> tuple[float, float]:
        """Exact solution over ``h`` with constant ``force`` (at most stop + reversal)."""
        remaining = h
        for _ in range(3):
            s = self.direction(v, force)
            if s == 0:
                return q, 0.0
            fv, fc = self.friction.branch(s)
            drive = force - self.offset - fc * s  # M q̈ = drive − fv·q̇
            if fv > 0.0:
                lam = fv / self.mass
                v_inf = drive / fv
                t_stop = math.inf
                if s * v_inf < 0.0:  # decelerating towards and past zero: stop time
                    t_stop = math.log((v - v_inf) / (-v_inf)) / lam
                if t_stop >= remaining:
                    e = math.exp(-lam * remaining)
                    return (q + v_inf * remaining + (v - v_inf) * (1.0 - e) / lam,
                            v_inf + (v - v_inf) * e)
                q += v_inf * t_stop + v / lam
            else:  # no viscous term: constant acceleration
                a = drive / self.mass
                t_stop = -v / a if s * a < 0.0 else math.inf
                if t_stop >= remaining:
                    return q + v * remaining + 0.5 * a * remaining ** 2, v + a * remaining
                q += 0.5 * v * t_stop
            v = 0.0
            remaining -= t_stop
        return q, v


def _axis_from(params) -> tuple[_Axis, dict[str, float]]:
    if isinstance(params, FitResult):
        values = params.values
    elif isinstance(params, Mapping):
        values = {str(k): float(v) for k, v in params.items()}
    else:
        raise DataError("simulate_emps: params must be a FitResult from IDIMFit or a mapping of "
                        f"parameter values, got {type(params).__name__}")
    sym = ("inertia", *CoulombViscousFriction.PARAMS, "offset")
    asym = ("inertia", *AsymmetricFriction.PARAMS)
    if all(k in values for k in sym):
        cls, used = CoulombViscousFriction, {k: values[k] for k in sym}
    elif all(k in values for k in asym):
        cls, used = AsymmetricFriction, {k: values[k] for k in asym}
        used["offset"] = values.get("offset", 0.0)
    else:
        raise DataError("simulate_emps: params need inertia, F_vd, F_vs, offset (or the "
                        "asymmetric inertia, F_vd_pos, F_vs_pos, F_vd_neg, F_vs_neg); got "
                        f"{', '.join(values) or 'none'}")
    if not all(math.isfinite(v) for v in used.values()):
        raise DataError(f"simulate_emps: non-finite parameter values {used}")
    if used["inertia"] <= 0:
        raise DataError(f"simulate_emps: inertia must be positive, got {used['inertia']}")
    if min(used[k] for k in cls.PARAMS) < 0:
        raise DataError(f"simulate_emps: friction coefficients must be non-negative, got {used}")
    friction = cls(**{k: used[k] for k in cls.PARAMS})
    return _Axis(used["inertia"], friction, used["offset"]), used


def _as_signal(values, n: int, what: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.shape != (n,):
        raise DataError(f"simulate_emps: {what} must have one value per log sample ({n}), "
                        f"got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise DataError(f"simulate_emps: {what} has NaN/inf values")
    return arr


FRICTION_AT_REST = ("stiction", "sign")
SATURATION_POINTS = ("plant_input", "controller_output")


def simulate_emps(params, log: Log, *, q_ref: Sequence[float] | np.ndarray | None = None,
                  kp: float = EMPS_KP, kv: float = EMPS_KV, gtau: float = EMPS_GTAU,
                  saturation_v: float = 10.0, velocity_filter: Sequence[float] = (0.5, 0.5),
                  input_disturbance_v: Sequence[float] | np.ndarray | None = None,
                  actuation_delay_samples: int = 1, friction_at_rest: str = "stiction",
                  substeps: int = 10, saturation_point: str = "plant_input",
                  sample_time: float | None = None, n_border: int = 50,
                  cutoff_hz: float = 100.0, butter_order: int = 4) -> EMPSSimulation:
    """Simulate the EMPS position cascade with identified ``params`` along ``log``'s reference.

    ``params``: a :class:`~sysid.results.FitResult` of :class:`sysid.idim.IDIMFit` or a mapping
    with ``inertia, F_vd, F_vs, offset`` (or the asymmetric names). ``log``: the measured record
    (``t``, ``theta_m`` = measured position, ``tau_m`` = gτ·vir); ``q_ref``: the position reference,
    one value per sample (the canonical signal set has no position reference yet, so it is passed
    here).

    Loop, per sample k (time t_k): ν(k) = kp·kv·(q_ref(k) − q(t_k)) − kv·(q_f(k) − q_f(k−1))/Ts with
    q_f(k) = Σ cᵢ q(t_{k−i}) (``velocity_filter``); the plant input over [t_k, t_{k+1}) is
    vir(k) = sat(ν(k − d) + w(k), ±``saturation_v``) with d = ``actuation_delay_samples`` and w
    the ``input_disturbance_v`` (DATA_EMPS_PULSES: its 0/5 pulse column acts as 5 V; see
    docs/idim_emps.md). The logged force is gτ·vir(k). d = 1 (one sample of computation/DAC
    delay) reproduces the published DATA_EMPS errors; d = 0 is the delay-free loop.
    ``saturation_point`` "plant_input" saturates the sum ν + w (as the measured PULSES data
    show: ν alone reaches −10.8 V there while the logged vir stays within ±10 V);
    "controller_output" saturates ν before w is added (vir = sat(ν(k − d)) + w(k)).

    ``friction_at_rest``: "stiction" integrates exactly (piecewise exponential) with Filippov
    stiction at q̇ = 0; "sign" uses plain sign(q̇) (sign(0) = 0) with fixed-step RK4 of
    ``substeps`` steps per sample, which chatters around q̇ = 0 as Simulink's ode45 with
    ZeroCross off and MaxStep Ts/10 does.

    ``sample_time``: the controller period; None uses the log's mean interval. The benchmark
    scripts use ``tec = t(10) − t(9)`` and compare sample by sample; pass that value to reproduce
    their time base (the reference is then interpolated linearly at k·Ts, as Simulink's From
    Workspace block does, and the simulated samples drift against the measured ones).

    The plant starts from the processed measurement (q_f[0], q̇_f[0]); the velocity filter's past
    inputs are q_f[0] and the delay line starts at 0 V (Simulink's Unit Delay default).
    ``n_border``, ``cutoff_hz`` and ``butter_order`` define the processed measurements the errors
    are computed against.
    """
    fr, used = _axis_from(params)
    n = log.n_samples
    if q_ref is None:
        raise DataError(f"{log.source}: simulate_emps needs the position reference q_ref "
                        "(the log's reference column, e.g. q_ref_m of the EMPS CSVs)")
    ref = _as_signal(q_ref, n, "q_ref")
    dist = (np.zeros(n) if input_disturbance_v is None
            else _as_signal(input_disturbance_v, n, "input_disturbance_v"))
    coeffs = np.asarray(velocity_filter, dtype=float)
    if coeffs.ndim != 1 or coeffs.size < 1 or not np.all(np.isfinite(coeffs)):
        raise DataError(f"simulate_emps: velocity_filter must be a list of FIR coefficients, "
                        f"got {velocity_filter!r}")
    if not (saturation_v > 0):
        raise DataError(f"simulate_emps: saturation_v must be positive, got {saturation_v!r}")
    for name, value, low in (("n_border", n_border, 1), ("substeps", substeps, 1),
                             ("actuation_delay_samples", actuation_delay_samples, 0)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
            raise DataError(f"simulate_emps: {name} must be an integer >= {low}, got {value!r}")
    if n_border >= n:
        raise DataError(f"{log.source}: n_border {n_border} leaves no samples of {n} to compare")
    if friction_at_rest not in FRICTION_AT_REST:
        raise DataError(f"simulate_emps: friction_at_rest must be one of "
                        f"{', '.join(FRICTION_AT_REST)}, got {friction_at_rest!r}")

    if saturation_point not in SATURATION_POINTS:
        raise DataError(f"simulate_emps: saturation_point must be one of "
                        f"{', '.join(SATURATION_POINTS)}, got {saturation_point!r}")

    processed = process_axis(log, cutoff_hz=cutoff_hz, butter_order=butter_order)
    t_log = processed.t
    if sample_time is None:
        ts = processed.dt
        t_sim = t_log.copy()
    else:
        if not (sample_time > 0 and math.isfinite(sample_time)):
            raise DataError(f"simulate_emps: sample_time must be positive, got {sample_time!r}")
        ts = float(sample_time)
        n = min(n, int(math.floor((t_log[-1] - t_log[0]) / ts + 1e-9)) + 1)
        t_sim = t_log[0] + ts * np.arange(n)
        # Simulink "From Workspace": linear interpolation of [t, signal] at the solver's times
        ref = np.interp(t_sim, t_log, ref)
        dist = np.interp(t_sim, t_log, dist)

    exact = friction_at_rest == "stiction"
    sat_at_input = saturation_point == "plant_input"
    q_hist = [float(processed.q_f[0])] * coeffs.size  # q(k), q(k−1), …
    c = [float(x) for x in coeffs]
    qf_prev = sum(ci * qi for ci, qi in zip(c, q_hist, strict=True))
    q, v = float(processed.q_f[0]), float(processed.dq_f[0])
    out_q = np.empty(n)
    out_dq = np.empty(n)
    out_ddq = np.empty(n)
    out_vir = np.empty(n)
    n_sat = 0
    n_stuck = 0
    kpkv = kp * kv
    delay_line: list[float] = []
    h = ts / substeps
    for k in range(n):
        # sample and controller
        q_hist = [q] + q_hist[:-1]
        qf = sum(ci * qi for ci, qi in zip(c, q_hist, strict=True))
        nu = kpkv * (ref[k] - q) - kv * (qf - qf_prev) / ts
        qf_prev = qf
        if not delay_line:
            delay_line = [0.0] * actuation_delay_samples
        delay_line.append(nu)
        ctrl = delay_line.pop(0)
        if sat_at_input:
            raw = ctrl + dist[k]
            vir = min(max(raw, -saturation_v), saturation_v)
            n_sat += vir != raw
        else:
            sat = min(max(ctrl, -saturation_v), saturation_v)
            n_sat += sat != ctrl
            vir = sat + dist[k]
        force = gtau * vir
        out_q[k], out_dq[k], out_vir[k] = q, v, vir
        # plant over one sample period, input held (ZOH)
        if exact:
            out_ddq[k] = fr.accel(v, force)
            q, v = fr.step(q, v, force, ts)
        else:
            out_ddq[k] = fr.accel_sign(v, force)
            q, v = fr.rk4(q, v, force, h, substeps)
        n_stuck += v == 0.0
    force_sim = gtau * out_vir

    keep = slice(n_border - 1, None)
    measured = {"q_f": processed.q_f[:n], "dq_f": processed.dq_f[:n],
                "ddq_f": processed.ddq_f[:n], "force": processed.force[:n]}
    errors = {
        "position": relative_error_percent(measured["q_f"][keep], out_q[keep]),
        "velocity": relative_error_percent(measured["dq_f"][keep], out_dq[keep]),
        "acceleration": relative_error_percent(measured["ddq_f"][keep], out_ddq[keep]),
        "force": relative_error_percent(measured["force"][keep], force_sim[keep]),
    }
    settings = {"kp": kp, "kv": kv, "gtau": gtau, "saturation_v": saturation_v,
                "velocity_filter": coeffs.tolist(), "sample_time_s": ts,
                "time_base": "log" if sample_time is None else "fixed sample_time",
                "actuation_delay_samples": int(actuation_delay_samples),
                "friction_at_rest": friction_at_rest, "saturation_point": saturation_point,
                "integration": ("exact piecewise-exponential, ZOH input, Filippov stiction"
                                if exact else f"RK4, {substeps} substeps per sample, sign(0)=0"),
                "n_border": n_border, "cutoff_hz": cutoff_hz, "butter_order": butter_order,
                "input_disturbance": input_disturbance_v is not None}
    for arr in (out_q, out_dq, out_ddq, out_vir, force_sim):
        arr.flags.writeable = False
    return EMPSSimulation(t=t_sim, q=out_q, dq=out_dq, ddq=out_ddq, vir=out_vir,
                          force=force_sim, measured=measured, relative_errors=errors,
                          params=used, settings=plain(settings), n_saturated=int(n_sat),
                          n_stuck=int(n_stuck), source=log.source)
