"""Loop design and verification of the cascade (thesis Sections 5.3.1-5.3.3, Table 5.8).

Speed PI (eq. 5.10), torque PI (eq. 5.11) and position PD (eq. 5.12): design from specs, and
the verdict of given gains (the firmware's) against every spec, in continuous time and in
discrete time. Derivations and the thesis ambiguities resolved here: ``docs/design.md``.

Sampled-data models (exact at the sample instants for the linear plant):

* **ZOH**: the control signal is held over one period; the plant is discretised by the matrix
  exponential of the augmented matrix (``scipy.linalg.expm``), as the drive twin does.
* **Speed measurement**: the firmware (and the twin) estimates the motor speed by the backward
  difference of the motor encoder, ``omega_hat_k = (theta_k - theta_{k-1})/T``: the *average*
  speed over the previous period, modelled exactly by augmenting the plant with the integral of
  ``omega_m`` over one period.
* **Computation delay**: ``delay_samples`` periods (default 1) between a measurement and the
  instant the new command is applied (``z^-d``).
* **Discrete PI**: backward Euler ``C(z) = k + i T z/(z - 1)``, as
  :class:`sysid.firmware.DiscretePI`.
* **Multirate**: the inner closed loop at 1 ms with its reference held for ``n = T_tau/T_omega``
  inner periods, sampled every ``n``-th instant, is the LTI system
  ``(Phi^n, sum_j Phi^j Gamma, C, D)`` (exact lifting of a held input).
* **Torque estimate**: the firmware's ECM is ``ECM(s)`` by Tustin at ``T_tau`` on the sampled
  torsion (:class:`sysid.firmware.DiscreteECM`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import control as ct
import numpy as np

from design.plant import (
    DEFAULT_OPTIONS,
    PDGains,
    PIGains,
    PlantOptions,
    drive_block,
    outer_closed_loop,
    speed_plant,
    torque_plant,
)
from design.realisation import state_space_dict
from design.routh import pi_characteristic_polynomial, routh_table, stability_region
from design.stability import (
    LoopVerdict,
    SpecCheck,
    analyse_loop,
    check_spec,
)
from sysid.errors import DataError, ProjectError
from sysid.models import ECM, DriveModel
from sysid.serial import plain
from sysid.discrete import zoh

__all__ = [
    "SpeedSpec",
    "TorqueSpec",
    "PositionSpec",
    "LoopResult",
    "PositionResult",
    "discrete_pi",
    "delay",
    "zoh_with_speed_estimate",
    "close_discrete_speed_loop",
    "lift",
    "discrete_ecm",
    "speed_loops",
    "torque_loops",
    "design_speed",
    "design_torque",
    "evaluate_speed",
    "evaluate_torque",
    "evaluate_position",
    "tf_coefficients",
    "freqresp",
]


# ---------------------------------------------------------------------------------------------
# sampled-data building blocks
# ---------------------------------------------------------------------------------------------
def discrete_pi(gains: PIGains, dt: float) -> ct.StateSpace:
    """Backward-Euler PI ``C(z) = ((k + i T) z - k)/(z - 1)`` (one state)."""
    k, i, T = gains.k, gains.i, float(dt)
    # x_{n+1} = x_n + i T e_n ; u_n = x_n + (k + i T) e_n  (x_n is I_{n-1})
    return ct.ss([[1.0]], [[i * T]], [[1.0]], [[k + i * T]], dt)


def delay(n: int, dt: float) -> ct.StateSpace:
    """``z^-n`` as a StateSpace (identity for ``n = 0``)."""
    if n < 0:
        raise DataError(f"delay_samples must be >= 0, got {n}")
    if n == 0:
        return ct.ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[1.0]], dt)
    A = np.eye(n, k=-1)
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    C = np.zeros((1, n))
    C[0, -1] = 1.0
    return ct.ss(A, B, C, [[0.0]], dt)


def zoh_with_speed_estimate(sys: ct.StateSpace, dt: float, *, omega_row: int = 0,
                            sampled_rows: tuple[int, ...] = ()) -> ct.StateSpace:
    """ZOH discretisation of a continuous plant (first input the held control) whose output
    ``omega_row`` is replaced by its average over the previous period (the backward difference
    of the integrated signal); ``sampled_rows`` are further outputs sampled at the instants.

    Outputs: ``[omega_hat, *sampled]``. Exact at the samples.
    """
    A, B, C, D = (np.asarray(sys.A), np.asarray(sys.B[:, :1]), np.asarray(sys.C),
                  np.asarray(sys.D[:, :1]))
    n = A.shape[0]
    if np.any(D[omega_row] != 0):
        raise DataError("the averaged output must have no direct feed-through")
    Aa = np.zeros((n + 1, n + 1))
    Aa[:n, :n] = A
    Aa[n, :n] = C[omega_row]
    Ba = np.vstack([B, np.zeros((1, 1))])
    Phi_a, Gam_a = zoh(Aa, Ba, dt)
    Phi, Gam = Phi_a[:n, :n], Gam_a[:n]
    r, g = Phi_a[n, :n], Gam_a[n]
    # state [x_k; w_k], w_k = (r x_{k-1} + g u_{k-1})/T = omega_hat_k
    Ad = np.zeros((n + 1, n + 1))
    Ad[:n, :n] = Phi
    Ad[n, :n] = r / dt
    Bd = np.vstack([Gam, g.reshape(1, 1) / dt])
    rows = [np.r_[np.zeros(n), 1.0]]
    drows = [np.zeros(1)]
    for j in sampled_rows:
        rows.append(np.r_[C[j], 0.0])
        drows.append(D[j])
    return ct.ss(Ad, Bd, np.array(rows), np.array(drows).reshape(len(rows), 1), dt)


def close_discrete_speed_loop(plant_d: ct.StateSpace, gains: PIGains, *, delay_samples: int
                              ) -> ct.StateSpace:
    """Inner loop closed: input ``omega_ref``, outputs those of ``plant_d`` (first: omega_hat).

    ``plant_d`` from :func:`zoh_with_speed_estimate`; PI then ``z^-d`` then the plant."""
    dt = plant_d.dt
    Cd = discrete_pi(gains, dt)
    fwd = ct.series(Cd, delay(delay_samples, dt))  # e -> u
    # closed loop with feedback on output 0 of plant_d; all outputs kept
    A_p, B_p, C_p, D_p = plant_d.A, plant_d.B, plant_d.C, plant_d.D
    A_c, B_c, C_c, D_c = fwd.A, fwd.B, fwd.C, fwd.D
    if np.any(D_p[0] != 0) or np.any(D_c != 0) and np.any(D_p[0] != 0):
        raise DataError("algebraic loop in the discrete speed loop")
    n_p, n_c = A_p.shape[0], A_c.shape[0]
    # u = C_c xc + D_c (r - C_p0 xp)
    c0 = C_p[:1]
    A = np.block([[A_p - B_p @ D_c @ c0, B_p @ C_c], [-B_c @ c0, A_c]])
    B = np.vstack([B_p @ D_c, B_c])
    C = np.hstack([C_p - D_p @ D_c @ c0, D_p @ C_c])
    D = D_p @ D_c
    del n_p, n_c
    return ct.ss(A, B, C, D, dt)


def lift(sys: ct.StateSpace, n: int) -> ct.StateSpace:
    """Outer-rate model of ``sys`` (period ``T``) with its input held for ``n`` periods:
    ``(Phi^n, sum_{j<n} Phi^j Gamma, C, D)`` at period ``n T``."""
    if n < 1:
        raise DataError(f"rate ratio must be >= 1, got {n}")
    Phi, Gam = np.asarray(sys.A), np.asarray(sys.B)
    P = np.eye(Phi.shape[0])
    G = np.zeros_like(Gam)
    for _ in range(n):
        G = G + P @ Gam
        P = Phi @ P
    return ct.ss(P, G, sys.C, sys.D, sys.dt * n)


def discrete_ecm(ecm: ECM, dt: float) -> ct.StateSpace:
    """The firmware's torque estimate: ``ECM(s)`` by Tustin at ``dt`` (as DiscreteECM)."""
    return ct.c2d(ct.ss(*ecm.matrices()), dt, method="tustin")


# ---------------------------------------------------------------------------------------------
# specs (project file [design.<loop>], docs/interface.md)
# ---------------------------------------------------------------------------------------------
def _get(table: Mapping[str, Any], key: str, default: Any) -> Any:
    v = table.get(key, default)
    return default if v is None else v


@dataclass(frozen=True)
class SpeedSpec:
    """Speed-loop specs of Section 5.3.1 (defaults: the thesis's values).

    ``speed_step_rad_s`` is the reference step of the initial-value check ``k ω_step <= u_max``
    (30 rad/s: the step of Fig. 5.12); ``max_speed_rad_s`` that of the final-value check
    ``ω_max/G_ω(0) <= u_max`` (700 rad/s, Table 5.8 footnote 8). ``delay_samples`` is the
    computation delay of the discrete loop.
    """

    phase_margin_deg: float = 45.0
    overshoot_max: float = 0.20
    settling_time_max_s: float = 0.100
    bandwidth_max_rad_s: float = 200.0
    zero_rad_s: float = 100.0
    sample_time_s: float = 1e-3
    max_speed_rad_s: float = 700.0
    speed_step_rad_s: float = 30.0
    delay_samples: int = 1

    @classmethod
    def from_table(cls, table: Mapping[str, Any]) -> SpeedSpec:
        d = cls()
        return cls(**{f: float(_get(table, f, getattr(d, f))) for f in (
            "phase_margin_deg", "overshoot_max", "settling_time_max_s", "bandwidth_max_rad_s",
            "zero_rad_s", "sample_time_s", "max_speed_rad_s", "speed_step_rad_s")})

    def to_dict(self) -> dict[str, Any]:
        return plain(self.__dict__)


@dataclass(frozen=True)
class TorqueSpec:
    """Torque-loop specs of Section 5.3.2: ``-3 dB`` bandwidth ``bandwidth_rad_s`` within
    ``±bandwidth_tolerance`` (relative), settling time, overshoot, optional phase margin, the
    load case the loop is designed on and the 4 ms sample time (4x the speed loop)."""

    bandwidth_rad_s: float = 30.0
    bandwidth_tolerance: float = 0.2
    settling_time_max_s: float = 0.5
    overshoot_max: float = 0.0
    phase_margin_deg: float | None = None
    sample_time_s: float = 4e-3
    load: str = "clamped"
    delay_samples: int = 1

    @classmethod
    def from_table(cls, table: Mapping[str, Any]) -> TorqueSpec:
        d = cls()
        kw: dict[str, Any] = {f: float(_get(table, f, getattr(d, f))) for f in (
            "bandwidth_rad_s", "bandwidth_tolerance", "settling_time_max_s", "overshoot_max",
            "sample_time_s")}
        if table.get("phase_margin_deg") is not None:
            kw["phase_margin_deg"] = float(table["phase_margin_deg"])
        kw["load"] = str(table.get("load", d.load))
        return cls(**kw)

    def to_dict(self) -> dict[str, Any]:
        return plain(self.__dict__)


@dataclass(frozen=True)
class PositionSpec:
    """Position PD ranges of Table 5.8 (``k_p`` 0.001…200 N·m/rad, ``d_p`` 0.001…10
    N·m·s/rad) that must be stable, the 6 ms sample time of Section 5.3.3 and the
    computation delay of the sampled PD (samples of its own period)."""

    k_p_range: tuple[float, float] = (0.001, 200.0)
    d_p_range: tuple[float, float] = (0.001, 10.0)
    sample_time_s: float = 6e-3
    delay_samples: int = 1

    @classmethod
    def from_table(cls, table: Mapping[str, Any]) -> PositionSpec:
        d = cls()
        return cls(k_p_range=tuple(table.get("k_p_range", d.k_p_range)),
                   d_p_range=tuple(table.get("d_p_range", d.d_p_range)),
                   sample_time_s=float(table.get("sample_time_s", d.sample_time_s)))

    def to_dict(self) -> dict[str, Any]:
        return plain(self.__dict__)


# ---------------------------------------------------------------------------------------------
# results
# ---------------------------------------------------------------------------------------------
def tf_coefficients(sys: Any) -> tuple[list[float], list[float]]:
    """``(num, den)`` of a SISO system, highest power first, monic denominator; numerator
    coefficients below 1e-12 of the largest one (round-off of the state-space conversion) are
    set to zero and leading zeros removed."""
    tf = ct.tf(sys) if isinstance(sys, ct.StateSpace) else sys
    num = np.asarray(tf.num[0][0], float)
    den = np.asarray(tf.den[0][0], float)
    den = np.trim_zeros(den, "f")
    num = num / den[0]
    den = den / den[0]
    num = np.where(np.abs(num) < 1e-12 * np.max(np.abs(num)), 0.0, num)
    num = np.trim_zeros(num, "f")
    return [float(c) for c in num], [float(c) for c in den]


@dataclass(frozen=True)
class LoopResult:
    """One loop's design or verdict: gains, the open loops, closed-loop poles, the verdicts
    (continuous and discrete), every spec and the report data (``report``: JSON-plain arrays).

    ``source`` is ``"designed"`` or ``"firmware"`` (gains from the project file).
    """

    loop: str
    source: str
    gains: Mapping[str, float]
    plant: Mapping[str, Any]
    open_loop: Mapping[str, Any]
    verdict_continuous: LoopVerdict
    verdict_discrete: LoopVerdict
    specs: tuple[SpecCheck, ...]
    report: Mapping[str, Any] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return all(s.passed for s in self.specs)

    def to_dict(self) -> dict[str, Any]:
        vc, vd = self.verdict_continuous, self.verdict_discrete
        return {
            "loop": self.loop, "source": self.source, "gains": plain(dict(self.gains)),
            "plant": plain(dict(self.plant)), "open_loop": plain(dict(self.open_loop)),
            "closed_loop_poles": {"continuous": plain(vc.closed_loop_poles),
                                  "discrete": plain(vd.closed_loop_poles)},
            "verdict": {"continuous": vc.to_dict(), "discrete": vd.to_dict()},
            "specs": [s.to_dict() for s in self.specs], "passed": self.passed,
            "report": plain(dict(self.report)),
        }


def _open_loop_dict(Lc: Any, Ld: Any, *, inp: str, out: str) -> dict[str, Any]:
    """The open loops in their artifact form: the state space as the primary form
    (:func:`design.realisation.state_space_dict`; num/den only where well conditioned)."""
    return {tag: state_space_dict(L, inputs=[inp], outputs=[out])
            for tag, L in (("continuous", Lc), ("discrete", Ld))}


def freqresp(sys: Any, w: np.ndarray) -> np.ndarray:
    """Complex SISO response at ``x = j w`` (continuous) or ``x = exp(j w dt)`` (discrete).

    A StateSpace is evaluated as ``C (xI - A)^-1 B + D`` with one batched LU solve over all
    frequencies (the per-frequency loop of ``control.frequency_response`` costs ~50 ms for
    1500 points); a TransferFunction by its polynomials. Same numbers to round-off.
    """
    w = np.asarray(w, dtype=float).reshape(-1)
    dt = sys.dt
    x = 1j * w if dt in (None, 0) else np.exp(1j * w * float(dt))
    if isinstance(sys, ct.TransferFunction):
        num, den = np.asarray(sys.num[0][0], float), np.asarray(sys.den[0][0], float)
        return np.polyval(num, x) / np.polyval(den, x)
    A, B, C, D = (np.asarray(M, dtype=float) for M in (sys.A, sys.B, sys.C, sys.D))
    n = A.shape[0]
    if n == 0:
        return np.full(w.shape, complex(D[0, 0]))
    M = x[:, None, None] * np.eye(n) - A[None, :, :]
    v = np.linalg.solve(M, np.broadcast_to(B[:, :1].astype(complex), (w.size, n, 1)))
    return (v[:, :, 0] @ C[0]) + D[0, 0]


def _bode(L: Any, w: np.ndarray) -> dict[str, Any]:
    if L.dt not in (None, 0):
        w = w[w < math.pi / L.dt]
    H = freqresp(L, w)
    return {"omega": w, "magnitude_db": 20 * np.log10(np.abs(H)),
            "phase_deg": np.degrees(np.unwrap(np.angle(H)))}


def _step(L: Any, t_end: float, n: int = 300) -> dict[str, Any]:
    T = ct.feedback(L, 1)
    if T.dt not in (None, 0):
        t = np.arange(0.0, t_end + T.dt / 2, T.dt)
        if t.size > n:
            t = t[:: int(math.ceil(t.size / n))]
            t = np.arange(0.0, t_end + T.dt / 2, T.dt)
        r = ct.step_response(T, T=t)
        y = np.asarray(r.outputs).reshape(-1)
        step = int(max(1, math.ceil(t.size / n)))
        return {"t": t[::step], "y": y[::step]}
    t = np.linspace(0.0, t_end, n)
    r = ct.step_response(T, T=t)
    return {"t": t, "y": np.asarray(r.outputs).reshape(-1)}


def _spec_both(checks: list[SpecCheck], name: str, *, vc: LoopVerdict, vd: LoopVerdict,
               get, required: Any, kind: str, unit: str) -> None:
    """Add the spec for the continuous and the discrete loop; a loop that is not stable fails
    every spec whatever its numbers say."""
    for tag, v in (("continuous", vc), ("discrete", vd)):
        ach = get(v) if v.stable else None
        c = check_spec(f"{name} ({tag})", required=required, achieved=ach, kind=kind,
                       unit=unit, note="" if v.stable else f"closed loop {v.status}")
        checks.append(c)


def _stable_checks(vc: LoopVerdict, vd: LoopVerdict) -> list[SpecCheck]:
    return [check_spec(f"stable ({tag})", required=True, achieved=v.stable, kind="equal",
                       note="" if v.stable else f"closed loop {v.status}: poles "
                       f"{v.critical_pole}")
            for tag, v in (("continuous", vc), ("discrete", vd))]


# ---------------------------------------------------------------------------------------------
# speed loop (Section 5.3.1)
# ---------------------------------------------------------------------------------------------
def speed_loops(model: DriveModel, gains: PIGains, *, spec: SpeedSpec = SpeedSpec(),
                options: PlantOptions = DEFAULT_OPTIONS) -> tuple[ct.StateSpace, ct.StateSpace]:
    """Open loops ``F_omega = C_omega G_omega``: continuous, and discrete at
    ``spec.sample_time_s`` (backward-Euler PI, ``z^-d``, ZOH plant, backward-difference speed)."""
    G = speed_plant(model, load="free", options=options)
    Cc = ct.ss([[0.0]], [[1.0]], [[gains.i]], [[gains.k]])
    Lc = ct.series(Cc, G)
    T = spec.sample_time_s
    Hd = zoh_with_speed_estimate(G, T)
    Ld = ct.series(discrete_pi(gains, T), delay(spec.delay_samples, T), Hd)
    return Lc, Ld


def _pm_and_crossover(H: np.ndarray, w: np.ndarray) -> tuple[float, float]:
    """Cheap first-crossover phase margin of the response ``H`` on the grid ``w`` (design
    iterations only; verdicts use :func:`design.stability.analyse_loop`)."""
    mag = np.abs(H)
    idx = np.flatnonzero((mag[:-1] >= 1) & (mag[1:] < 1))
    if idx.size == 0:
        return math.inf, math.nan
    j = int(idx[0])
    ph = np.unwrap(np.angle(H))
    f = (0 - np.log(mag[j])) / (np.log(mag[j + 1]) - np.log(mag[j]))
    phase = ph[j] + f * (ph[j + 1] - ph[j])
    pm = math.degrees(phase) + 180.0
    pm -= 360.0 * round(pm / 360.0)
    return pm, float(w[j] * (w[j + 1] / w[j]) ** f)


def _first_crossover(v: LoopVerdict) -> float | None:
    """The lowest gain-crossover frequency (the loop's bandwidth in the thesis's sense; the
    verdict's ``crossover_frequency_rad_s`` is the highest one, which for the free load can be a
    crossing near the elastomer resonance)."""
    return min((g.omega_rad_s for g in v.gain_crossovers), default=None)


def _u_limit(model: DriveModel, options: PlantOptions) -> tuple[float, str]:
    if options.actuation == "duty":
        return 1.0, "1"
    return model.motor.tau_max, "N·m"


def _bisect_log(holds, lo: float, hi: float) -> tuple[float, float]:
    """Geometric bisection of the gain where ``holds`` turns false (true at ``lo``, false at
    ``hi``), to a ratio hi/lo of 1 + 1e-4 or 60 halvings."""
    for _ in range(60):
        mid = math.sqrt(lo * hi)
        if holds(mid):
            lo = mid
        else:
            hi = mid
        if hi / lo < 1 + 1e-4:
            break
    return lo, hi


def design_speed(model: DriveModel, *, spec: SpeedSpec = SpeedSpec(),
                 options: PlantOptions = DEFAULT_OPTIONS) -> PIGains:
    """Speed PI from specs (Section 5.3.1): the zero ``i/k`` at ``spec.zero_rad_s`` (100 rad/s)
    and the gain ``k`` the largest one for which the *discrete* loop keeps
    ``spec.phase_margin_deg`` (≈ 45°, ζ ≈ PM/100 = 0.45 for ≤ 20 % overshoot), the crossover
    (continuous and discrete) stays below ``spec.bandwidth_max_rad_s`` and the initial control
    signal
    ``k ω_step`` stays within the actuator limit (initial-value theorem)."""
    w = np.logspace(0, 4, 1500)
    u_max, _ = _u_limit(model, options)
    z = spec.zero_rad_s
    # the plant responses do not depend on the gains: evaluate them once, and the PI
    # (k + i/s, backward Euler ((k + iT) z - k)/(z - 1)) and the delay z^-d on the grid
    T = spec.sample_time_s
    G = speed_plant(model, load="free", options=options)
    Gw = freqresp(G, w)
    wd = w[w < math.pi / T]
    zd = np.exp(1j * wd * T)
    Hdw = freqresp(zoh_with_speed_estimate(G, T), wd) * zd ** (-spec.delay_samples)

    def ok(k: float) -> bool:
        i = k * z
        Lcw = (k + i / (1j * w)) * Gw
        Ldw = ((k + i * T) * zd - k) / (zd - 1.0) * Hdw
        pm, wc = _pm_and_crossover(Ldw, wd)
        _, wcc = _pm_and_crossover(Lcw, w)
        # 0.5 % below the crossover limit: the grid interpolation error of this cheap estimate
        lim = 0.995 * spec.bandwidth_max_rad_s
        return (pm >= spec.phase_margin_deg and (math.isnan(wcc) or wcc <= lim)
                and (math.isnan(wc) or wc <= lim) and k * spec.speed_step_rad_s <= u_max)

    lo, hi = 1e-7, 1.0
    if not ok(lo):
        raise DataError("speed design: no PI gain meets the phase-margin, bandwidth and "
                        "control-limit specs with the zero at "
                        f"{z:g} rad/s; relax [design.speed]")
    lo, hi = _bisect_log(ok, lo, hi)
    k = float(f"{lo:.3g}")
    if not ok(k):
        k = lo
    return PIGains(k, k * z)


def evaluate_speed(model: DriveModel, gains: PIGains, *, spec: SpeedSpec = SpeedSpec(),
                   options: PlantOptions = DEFAULT_OPTIONS, source: str = "designed",
                   with_report: bool = True) -> LoopResult:
    """Verdicts of the speed loop with ``gains`` against every spec of :class:`SpeedSpec`;
    ``with_report`` adds the Bode and step data of the report (the specs do not need them)."""
    Lc, Ld = speed_loops(model, gains, spec=spec, options=options)
    vc = analyse_loop(Lc, name="speed (continuous)")
    vd = analyse_loop(Ld, name="speed (discrete)")
    G = speed_plant(model, load="free", options=options)
    g0 = float(np.real(ct.dcgain(G)))
    u_max, u_unit = _u_limit(model, options)
    checks = _stable_checks(vc, vd)
    _spec_both(checks, "phase_margin", vc=vc, vd=vd, get=lambda v: v.phase_margin_deg,
               required=spec.phase_margin_deg, kind="min", unit="deg")
    _spec_both(checks, "overshoot", vc=vc, vd=vd, get=lambda v: v.step.overshoot,
               required=spec.overshoot_max, kind="max", unit="1")
    _spec_both(checks, "settling_time", vc=vc, vd=vd, get=lambda v: v.step.settling_time_s,
               required=spec.settling_time_max_s, kind="max", unit="s")
    _spec_both(checks, "crossover_frequency", vc=vc, vd=vd,
               get=_first_crossover, required=spec.bandwidth_max_rad_s,
               kind="max", unit="rad/s")
    checks.append(check_spec("control_signal_initial", required=u_max,
                             achieved=gains.k * spec.speed_step_rad_s, kind="max", unit=u_unit,
                             note=f"initial-value theorem: k·ω_step, ω_step = "
                                  f"{spec.speed_step_rad_s:g} rad/s"))
    checks.append(check_spec("control_signal_final", required=u_max,
                             achieved=spec.max_speed_rad_s / g0, kind="max", unit=u_unit,
                             note=f"final-value theorem: ω_max/G_ω(0), ω_max = "
                                  f"{spec.max_speed_rad_s:g} rad/s, G_ω(0) = {g0:.6g}"))
    report: dict[str, Any] = {}
    if with_report:
        w = np.logspace(0, math.log10(math.pi / spec.sample_time_s) + 0.5, 300)
        report["bode"] = {"continuous": _bode(Lc, w), "discrete": _bode(Ld, w)}
        report["step"] = {"continuous": _step(Lc, 2 * spec.settling_time_max_s),
                          "discrete": _step(Ld, 2 * spec.settling_time_max_s),
                          "box": {"overshoot_max": spec.overshoot_max,
                                  "settling_time_max_s": spec.settling_time_max_s,
                                  "band": 0.05}}
    report |= {
        "G_omega_dc": g0, "one_over_G_omega_dc_db": -20 * math.log10(abs(g0)),
        "bandwidth_3db_rad_s": {"continuous": vc.bandwidth_rad_s,
                                "discrete": vd.bandwidth_rad_s},
        "zero_rad_s": gains.zero_rad_s, "spec": spec.to_dict(),
    }
    plant = {"name": "G_omega", "input": G.input_labels[0], "output": "omega_m",
             "load": "free", "order": int(G.nstates), **options.to_dict(),
             "dt": spec.sample_time_s, "delay_samples": spec.delay_samples,
             "state_space": state_space_dict(G, inputs=[G.input_labels[0]],
                                             outputs=["omega_m"])}
    return LoopResult(loop="speed", source=source, gains=gains.to_dict(), plant=plant,
                      open_loop=_open_loop_dict(Lc, Ld, inp="e_omega", out="omega_m"),
                      verdict_continuous=vc,
                      verdict_discrete=vd, specs=tuple(checks), report=report)


# ---------------------------------------------------------------------------------------------
# torque loop (Section 5.3.2)
# ---------------------------------------------------------------------------------------------
def torque_loops(model: DriveModel, speed: PIGains, gains: PIGains, *,
                 spec: TorqueSpec = TorqueSpec(), speed_dt: float = 1e-3,
                 speed_delay: int = 1, options: PlantOptions = DEFAULT_OPTIONS
                 ) -> tuple[ct.StateSpace, ct.StateSpace]:
    """Open loops ``F_tau = C_tau G_tau``: continuous, and discrete at ``spec.sample_time_s``
    (inner loop at ``speed_dt`` lifted to the torque rate, Tustin ECM, backward-Euler PI,
    ``z^-d``)."""
    G = torque_plant(model, speed, load=spec.load, options=options)
    Lc = ct.series(ct.ss([[0.0]], [[1.0]], [[gains.i]], [[gains.k]]), G)
    T4 = spec.sample_time_s
    n = int(round(T4 / speed_dt))
    if n < 1 or abs(n * speed_dt - T4) > 1e-9 * T4:
        raise ProjectError(f"[design.torque].sample_time_s = {T4:g} s must be a whole multiple "
                           f"of the speed loop's {speed_dt:g} s")
    key = (model, speed, spec.load, float(T4), float(speed_dt), int(speed_delay), n, options)
    try:
        A, B, C, D = _lifted_torque_plant(*key)
    except TypeError:  # pragma: no cover - unhashable model: build without the cache
        A, B, C, D = _lifted_torque_plant.__wrapped__(*key)
    P = ct.ss(A, B, C, D, T4)
    Ld = ct.series(discrete_pi(gains, T4), delay(spec.delay_samples, T4), P)
    return Lc, Ld


@functools.lru_cache(maxsize=16)
def _lifted_torque_plant(model: DriveModel, speed: PIGains, load: str, T4: float,
                         speed_dt: float, speed_delay: int, n: int, options: PlantOptions
                         ) -> tuple[np.ndarray, ...]:
    """The discrete torque plant ``omega_ref -> tau_hat`` at ``T4`` (inner loop at
    ``speed_dt`` lifted ``n`` times, Tustin ECM): read-only matrices, cached because they do
    not depend on the torque gains (Fig. 5.13 evaluates three gain sets on it)."""
    blk = drive_block(model, load=load, options=options, outputs=("omega_m", "theta_s"))
    Hd = zoh_with_speed_estimate(blk, speed_dt, sampled_rows=(1,))
    Wd = close_discrete_speed_loop(Hd, speed, delay_samples=speed_delay)
    W4 = lift(Wd, n)
    theta = ct.ss(W4.A, W4.B, W4.C[[1]], W4.D[[1]], T4)
    P = ct.series(theta, discrete_ecm(model.ecm, T4))
    mats = tuple(np.array(M, dtype=float) for M in (P.A, P.B, P.C, P.D))
    for M in mats:
        M.setflags(write=False)
    return mats


def _bandwidth_cheap(H: np.ndarray, w: np.ndarray) -> float:
    """First grid frequency where ``|T| = |H/(1+H)|`` is 3 dB below its first value (design
    iterations only)."""
    T = np.abs(H / (1 + H))
    idx = np.flatnonzero(T < T[0] / math.sqrt(2))
    return float(w[idx[0]]) if idx.size else math.inf


def design_torque(model: DriveModel, speed: PIGains, *, spec: TorqueSpec = TorqueSpec(),
                  options: PlantOptions = DEFAULT_OPTIONS) -> PIGains:
    """Torque PI from specs (Section 5.3.2): the zero ``i/k`` placed at the target bandwidth
    (Table 5.8: 300/10 = 30 rad/s) and ``k`` by bisection so that the continuous closed loop's
    -3 dB bandwidth equals ``spec.bandwidth_rad_s``. The overshoot spec is then *checked*, not
    designed for: with the clamped load the loop is of type 2 and a PI cannot avoid overshoot
    (docs/design.md)."""
    w = np.logspace(-1, 3, 800)
    z = spec.bandwidth_rad_s
    G = torque_plant(model, speed, load=spec.load, options=options)
    Gw = freqresp(G, w) * (1.0 + z / (1j * w))     # L(jw)/k: the PI k (1 + z/s) on G

    def bw(k: float) -> float:
        return _bandwidth_cheap(k * Gw, w)

    lo, hi = 1e-3, 1e3
    if bw(hi) < z:
        raise DataError(f"torque design: bandwidth {z:g} rad/s not reachable")
    lo, hi = _bisect_log(lambda k: bw(k) < z, lo, hi)
    k = float(f"{math.sqrt(lo * hi):.3g}")
    return PIGains(k, k * z)


def _routh_data(model: DriveModel, speed: PIGains, gains: PIGains, spec: TorqueSpec,
                options: PlantOptions) -> dict[str, Any]:
    G = torque_plant(model, speed, load=spec.load, options=options)
    num, den = tf_coefficients(G)
    char = pi_characteristic_polynomial(ct.tf(num, den))
    table = routh_table(char(gains.k, gains.i))
    # the whole k range, small k included; the region comes from the closed-loop state space
    # (exact crossing candidates along i, design.routh.stability_region), not the polynomial
    ks = np.unique(np.concatenate([np.logspace(-1, 2, 19), [gains.k]]))
    region = stability_region(G, ks, i_max=1e5)
    # eigenvalue cross-check at the nominal gains (closed loop from the state space)
    eig = np.linalg.eigvals(ct.feedback(ct.series(
        ct.ss([[0.0]], [[1.0]], [[gains.i]], [[gains.k]]), G), 1).A)
    j = int(np.flatnonzero(np.isclose(region.k, gains.k))[0])
    return {"characteristic_polynomial": [float(c) for c in char(gains.k, gains.i)],
            "degree": int(len(char(gains.k, gains.i)) - 1), "table": table.to_dict(),
            "region": region.to_dict(), "i_upper_at_k": plain(region.i_upper[j]),
            "eigenvalues_max_real": float(np.max(eig.real)),
            "eigenvalues_agree": bool((np.max(eig.real) < 0) == table.stable),
            "plant": state_space_dict(G, inputs=["omega_ref"], outputs=["tau_hat"])
            }, char, float(region.i_upper[j])


def fig_5_13_pair(model: DriveModel, speed: PIGains, gains: PIGains, *,
                  spec: TorqueSpec = TorqueSpec(), i_upper: float | None = None,
                  options: PlantOptions = DEFAULT_OPTIONS) -> list[dict[str, Any]]:
    """The experiment of Fig. 5.13 on this model: the gain set, the same with the integral gain
    doubled and (when the Routh bound ``i_upper`` is known) with ``2 i_upper``; each with the
    continuous and discrete verdicts (status, phase margin, crossover, bandwidth)."""
    return _fig_5_13_rows(model, speed, gains, spec=spec, i_upper=i_upper, options=options)


def _fig_5_13_rows(model: DriveModel, speed: PIGains, gains: PIGains, *, spec: TorqueSpec,
                   i_upper: float | None, options: PlantOptions,
                   nominal: tuple[LoopVerdict, LoopVerdict] | None = None,
                   speed_dt: float = 1e-3, speed_delay: int = 1) -> list[dict[str, Any]]:
    """:func:`fig_5_13_pair`; ``nominal`` are the verdicts of ``gains`` already computed
    (continuous, discrete) on the same loops, reused instead of recomputed."""
    sets = [("nominal", gains), ("doubled integral gain", PIGains(gains.k, 2 * gains.i))]
    if i_upper is not None and math.isfinite(i_upper):
        sets.append(("twice the Routh bound", PIGains(gains.k, 2 * i_upper)))
    out = []
    for label, g in sets:
        row = {"label": label, "gains": g.to_dict()}
        if label == "nominal" and nominal is not None:
            pairs = (("continuous", nominal[0]), ("discrete", nominal[1]))
        else:
            Lc, Ld = torque_loops(model, speed, g, spec=spec, speed_dt=speed_dt,
                                  speed_delay=speed_delay, options=options)
            pairs = tuple((tag, analyse_loop(L, name=f"torque {label} ({tag})"))
                          for tag, L in (("continuous", Lc), ("discrete", Ld)))
        for tag, v in pairs:
            row[tag] = {"status": v.status, "stable": v.stable,
                        "phase_margin_deg": v.phase_margin_deg,
                        "crossover_frequency_rad_s": v.crossover_frequency_rad_s,
                        "bandwidth_rad_s": v.bandwidth_rad_s,
                        "critical_pole": v.critical_pole}
        out.append(row)
    return out


def evaluate_torque(model: DriveModel, speed: PIGains, gains: PIGains, *,
                    spec: TorqueSpec = TorqueSpec(), speed_spec: SpeedSpec = SpeedSpec(),
                    options: PlantOptions = DEFAULT_OPTIONS, source: str = "designed",
                    with_report: bool = True) -> LoopResult:
    """Verdicts of the torque loop (on top of the speed loop ``speed``) against every spec of
    :class:`TorqueSpec`, the Routh-Hurwitz verdict of the continuous characteristic polynomial
    and, with ``with_report``, the Routh table, the (k, i) stability region, the root locus and
    the Fig. 5.13 pair."""
    from design.rootlocus import forbidden_real_part, root_locus

    Lc, Ld = torque_loops(model, speed, gains, spec=spec, speed_dt=speed_spec.sample_time_s,
                          speed_delay=speed_spec.delay_samples, options=options)
    vc = analyse_loop(Lc, name="torque (continuous)")
    vd = analyse_loop(Ld, name="torque (discrete)")
    checks = _stable_checks(vc, vd)
    routh, _char, i_up = _routh_data(model, speed, gains, spec, options)
    checks.append(check_spec("routh_hurwitz", required=True,
                             achieved=routh["table"]["stable"], kind="equal",
                             note=f"largest stable i at k = {gains.k:g}: {i_up:.6g}"))
    bw = spec.bandwidth_rad_s
    rng = (bw * (1 - spec.bandwidth_tolerance), bw * (1 + spec.bandwidth_tolerance))
    # the verdict's -3 dB bandwidth of T = L/(1+L) (exact, brentq-refined; for the lifted
    # discrete loop this once needed a dense-grid workaround, see docs/design.md)
    _spec_both(checks, "bandwidth", vc=vc, vd=vd, get=lambda v: v.bandwidth_rad_s,
               required=rng, kind="range", unit="rad/s")
    _spec_both(checks, "settling_time", vc=vc, vd=vd, get=lambda v: v.step.settling_time_s,
               required=spec.settling_time_max_s, kind="max", unit="s")
    _spec_both(checks, "overshoot", vc=vc, vd=vd, get=lambda v: v.step.overshoot,
               required=spec.overshoot_max, kind="max", unit="1")
    if spec.phase_margin_deg is not None:
        _spec_both(checks, "phase_margin", vc=vc, vd=vd, get=lambda v: v.phase_margin_deg,
                   required=spec.phase_margin_deg, kind="min", unit="deg")
    report: dict[str, Any] = {"routh": routh, "spec": spec.to_dict(),
                              "bandwidth_3db_rad_s": {"continuous": vc.bandwidth_rad_s,
                                                      "discrete": vd.bandwidth_rad_s}}
    if with_report:
        w = np.logspace(-1, math.log10(math.pi / spec.sample_time_s) + 0.3, 300)
        report["bode"] = {"continuous": _bode(Lc, w), "discrete": _bode(Ld, w)}
        report["step"] = {"continuous": _step(Lc, 2 * spec.settling_time_max_s),
                          "discrete": _step(Ld, 2 * spec.settling_time_max_s),
                          "box": {"overshoot_max": spec.overshoot_max,
                                  "settling_time_max_s": spec.settling_time_max_s,
                                  "band": 0.05}}
        report["root_locus"] = root_locus(Lc, gains=np.logspace(-2, 1.5, 120)).to_dict()
        report["forbidden_real_part"] = forbidden_real_part(spec.settling_time_max_s)
        report["fig_5_13"] = _fig_5_13_rows(model, speed, gains, spec=spec, i_upper=i_up,
                                            options=options, nominal=(vc, vd),
                                            speed_dt=speed_spec.sample_time_s,
                                            speed_delay=speed_spec.delay_samples)
    G = torque_plant(model, speed, load=spec.load, options=options)
    plant = {"name": "G_tau", "input": "omega_ref", "output": "tau_hat", "load": spec.load,
             "order": int(G.nstates), "closed_loop_order": int(G.nstates + 1),
             **options.to_dict(), "dt": spec.sample_time_s, "delay_samples": spec.delay_samples,
             "speed_gains": speed.to_dict(),
             "state_space": state_space_dict(G, inputs=["omega_ref"], outputs=["tau_hat"])}
    return LoopResult(loop="torque", source=source, gains=gains.to_dict(), plant=plant,
                      open_loop=_open_loop_dict(Lc, Ld, inp="e_tau", out="tau_hat"),
                      verdict_continuous=vc,
                      verdict_discrete=vd, specs=tuple(checks), report=report)


# ---------------------------------------------------------------------------------------------
# position loop (Section 5.3.3)
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PositionResult:
    """Stability of the PD position loop (eq. 5.12) over a log grid of the Table 5.8 ranges.

    ``stable[a][b]`` is the continuous closed-loop verdict (eigenvalues of the whole cascade)
    at ``k_p[a]``, ``d_p[b]``; ``max_real_part`` the right-most pole there.
    ``stable_discrete[a][b]`` is the verdict of the sampled cascade (speed, torque and position
    at their own rates with their computation delays, :func:`design.multirate.
    sampled_cascade`) and ``spectral_radius_discrete`` its monodromy matrix's spectral radius
    over the hyper-period ``period_discrete_s``. ``specs`` include ``stable_over_range`` in
    both domains and, for firmware gains, the verdicts at those gains.
    """

    source: str
    gains: Mapping[str, float] | None
    k_p: tuple[float, ...]
    d_p: tuple[float, ...]
    stable: tuple[tuple[bool, ...], ...]
    max_real_part: tuple[tuple[float, ...], ...]
    order: int
    specs: tuple[SpecCheck, ...]
    stable_discrete: tuple[tuple[bool, ...], ...] = ()
    spectral_radius_discrete: tuple[tuple[float, ...], ...] = ()
    sample_time_s: float | None = None
    delay_samples: int | None = None
    period_discrete_s: float | None = None

    @property
    def passed(self) -> bool:
        return all(s.passed for s in self.specs)

    def to_dict(self) -> dict[str, Any]:
        return {"loop": "position", "source": self.source,
                "gains": plain(dict(self.gains)) if self.gains else None,
                "k_p": list(self.k_p), "d_p": list(self.d_p), "stable": plain(self.stable),
                "max_real_part": plain(self.max_real_part), "closed_loop_order": self.order,
                "stable_discrete": plain(self.stable_discrete),
                "spectral_radius_discrete": plain(self.spectral_radius_discrete),
                "sample_time_s": self.sample_time_s, "delay_samples": self.delay_samples,
                "period_discrete_s": self.period_discrete_s,
                "specs": [s.to_dict() for s in self.specs], "passed": self.passed}


def _outer_max_re(model, speed, torque, g: PDGains, options) -> tuple[float, int]:
    W = outer_closed_loop(model, speed, torque, g, options=options)
    e = np.linalg.eigvals(W.A)
    return float(np.max(e.real)), int(W.nstates)


def evaluate_position(model: DriveModel, speed: PIGains, torque: PIGains, *,
                      spec: PositionSpec = PositionSpec(), gains: PDGains | None = None,
                      options: PlantOptions = DEFAULT_OPTIONS, n: int = 9,
                      source: str = "designed", speed_spec: SpeedSpec = SpeedSpec(),
                      torque_spec: TorqueSpec = TorqueSpec()) -> PositionResult:
    """Stable ``(k_p, d_p)`` over the ranges of ``spec`` (free load): the continuous cascade
    and the sampled one at ``spec.sample_time_s`` with ``spec.delay_samples`` (the speed and
    torque loops at the rates and delays of ``speed_spec``/``torque_spec``), gated alike."""
    from design.multirate import sampled_cascade

    def sampled(g: PDGains):
        return sampled_cascade(model, speed, torque, g, speed_dt=speed_spec.sample_time_s,
                               torque_dt=torque_spec.sample_time_s,
                               position_dt=spec.sample_time_s,
                               speed_delay=speed_spec.delay_samples,
                               torque_delay=torque_spec.delay_samples,
                               position_delay=spec.delay_samples, load="free",
                               options=options)

    kp = np.logspace(math.log10(spec.k_p_range[0]), math.log10(spec.k_p_range[1]), n)
    dp = np.logspace(math.log10(spec.d_p_range[0]), math.log10(spec.d_p_range[1]), n)
    stab, mre, stab_d, rad_d = [], [], [], []
    order = 0
    period = None
    for a in kp:
        row_s, row_m, row_sd, row_r = [], [], [], []
        for b in dp:
            g = PDGains(float(a), float(b))
            m, order = _outer_max_re(model, speed, torque, g, options)
            row_m.append(m)
            row_s.append(bool(m < -1e-9))
            c = sampled(g)
            period = c.period_s
            row_sd.append(c.stable)
            row_r.append(c.spectral_radius)
        stab.append(tuple(row_s))
        mre.append(tuple(row_m))
        stab_d.append(tuple(row_sd))
        rad_d.append(tuple(row_r))
    checks = []
    for tag, grid in (("continuous", stab), ("discrete", stab_d)):
        n_bad = sum(not x for r in grid for x in r)
        checks.append(check_spec(f"stable_over_range ({tag})", required=True,
                                 achieved=n_bad == 0, kind="equal",
                                 note=f"{n_bad} of {n * n} grid points unstable; "
                                 f"k_p {spec.k_p_range}, d_p {spec.d_p_range}"
                                 + (f"; sampled at {spec.sample_time_s:g} s with "
                                    f"{spec.delay_samples} sample(s) delay"
                                    if tag == "discrete" else "")))
    if gains is not None:
        m, _ = _outer_max_re(model, speed, torque, gains, options)
        checks.append(check_spec("stable (continuous)", required=True, achieved=bool(m < -1e-9),
                                 kind="equal", note=f"right-most pole real part {m:.4g}"))
        c = sampled(gains)
        checks.append(check_spec("stable (discrete)", required=True, achieved=c.stable,
                                 kind="equal", note=f"spectral radius {c.spectral_radius:.9g} "
                                 f"over {c.period_s:g} s"))
        for name, v, rng_ in (("k_p_in_range", gains.k_p, spec.k_p_range),
                              ("d_p_in_range", gains.d_p, spec.d_p_range)):
            checks.append(check_spec(name, required=tuple(rng_), achieved=v, kind="range",
                                     unit="N·m/rad" if name.startswith("k") else "N·m·s/rad"))
    return PositionResult(source=source, gains=gains.to_dict() if gains else None,
                          k_p=tuple(float(x) for x in kp), d_p=tuple(float(x) for x in dp),
                          stable=tuple(stab), max_real_part=tuple(mre), order=order,
                          specs=tuple(checks), stable_discrete=tuple(stab_d),
                          spectral_radius_discrete=tuple(rad_d),
                          sample_time_s=float(spec.sample_time_s),
                          delay_samples=int(spec.delay_samples), period_discrete_s=period)
