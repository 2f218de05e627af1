"""The drive's firmware: the discrete controllers of the cascade (Section 5.3, Table 5.8).

Holds the controller settings :class:`Cascade`, what an outer law sees (:class:`Measurements`),
THE discrete PI (:class:`DiscretePI`, eqs. (5.10), (5.11), backward Euler with clamping
anti-windup), THE discrete ECM torque estimator (:class:`DiscreteECM`, ``ECM(s)`` by Tustin)
and THE firmware filter (:class:`SectionCascade`, second-order sections in direct form II
transposed, the notch and low-pass filters of :mod:`design.drive.filters`), each with
``state_space()`` (the unsaturated controller / the estimator as a discrete
python-control StateSpace at its period, what the design's loop checks use), the position PD of
eq. (5.12) (:class:`PDPositionLaw`) and :class:`CascadeFirmware`, the multirate cascade that the
twin (:func:`sysid.simulate.simulate_cascade`) calls at every base step.

Imports numpy, scipy, python-control, :mod:`sysid.models` and :mod:`sysid.friction_models`;
never the twin.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any

import control
import numpy as np
import scipy.signal

from sysid.errors import ProjectError
from sysid.friction_models import CoulombViscousFriction, FrictionModel
from sysid.models import ECM, Motor

__all__ = ["Cascade", "Measurements", "DiscretePI", "DiscreteECM", "SectionCascade",
           "PDPositionLaw", "CascadeFirmware", "SPEED_OUTPUTS"]

#: what the speed PI of eq. (5.10) may output (:attr:`Cascade.speed_output`)
SPEED_OUTPUTS = ("torque", "duty")


def _table_5_6_friction() -> CoulombViscousFriction:
    return CoulombViscousFriction.table_5_6()


@dataclass(frozen=True)
class Cascade:
    """Cascade controller settings (Section 5.3, Table 5.8).

    Speed PI ``C_ω = k_omega + i_omega/s`` (eq. 5.10) outputs a motor torque (N·m per rad/s);
    torque PI ``C_τ = k_tau + i_tau/s`` (eq. 5.11) outputs the motor speed reference (rad/s per
    N·m); position PD ``tau_des = k_p e_p - d_p omega_l`` (eq. 5.12; k_p = 10, d_p = 0.1 as in
    Section 5.4.1). Loop periods 1/4/6 ms; ``tau_des_max`` = 8 N·m; ``omega_ref_max`` = the
    catalogue's 700 rad/s; ``tau_m_max`` defaults to the motor's ``k_t i_max``.
    ``friction_ff`` is the controller's friction model for the feed-forward (Section 5.3.1 uses
    the Section 5.2.2 fit, Table 5.6); ``None`` switches the feed-forward off. ``ecm`` is the
    controller's coupling model (default: the plant's).

    ``speed_output`` says what the speed PI of eq. (5.10) outputs (docs/drive_model.md,
    "What the speed PI outputs"):

    * ``"torque"`` (default, the twin's historical reading): a motor torque command in N·m,
      ``tau_cmd = C_ω(z) e_ω + S_v,ff`` saturated to ``tau_m_max``; applied by an ideal current
      loop or, with ``simulate_cascade(actuation="duty")``, converted to the back-EMF
      compensated duty ``(R tau_cmd/k_t + k_e ω̂)/V``. Table 5.8's k_omega is then N·m per rad/s.
    * ``"duty"`` (the design stage's reading, :class:`design.drive.plant.PlantOptions` default, the
      only one for which the thesis's ``1/G_ω(0) ≈ -60 dB`` holds): the PI output *is* the duty
      cycle, ``u = C_ω(z) e_ω + R S_v,ff/(k_t V)`` clipped to [-1, 1] with the PI's clamping
      anti-windup at 1; the friction feed-forward torque ``S_v,ff = F_vd ω̂ + F_vs sign ω̂`` is
      converted to the duty that produces it at standstill of the current (``R τ/(k_t V)``), no
      back-EMF compensation is added (the PI integral supplies ``k_e ω/V``). Table 5.8's
      k_omega is then duty per rad/s. The motor electrics are simulated (this implies duty
      actuation) and ``tau_m_max`` is not used: the only limit is ``|u| <= 1``, as in the
      design stage's LTI model (the current is not limited to ``i_max``).

    ``speed_filter``, ``torque_filter``: the loops' firmware filters as second-order sections
    ``(b, a)`` (scipy.signal's order, :class:`SectionCascade`; the ``sections`` of
    :class:`design.drive.filters.FirmwareFilter`), run on the PI's output at the loop's period;
    the filtered command is clipped to the same limit as the PI's (whose clamping anti-windup
    acts on its own, unfiltered output).
    """

    k_omega: float = 0.00312
    i_omega: float = 0.312
    k_tau: float = 10.0
    i_tau: float = 300.0
    k_p: float = 10.0
    d_p: float = 0.1
    dt_speed: float = 1e-3
    dt_torque: float = 4e-3
    dt_position: float = 6e-3
    tau_des_max: float = 8.0
    omega_ref_max: float = 700.0
    tau_m_max: float | None = None
    friction_ff: FrictionModel | None = field(default_factory=_table_5_6_friction)
    ecm: ECM | None = None
    speed_output: str = "torque"
    speed_filter: tuple[tuple[tuple[float, ...], tuple[float, ...]], ...] = ()
    torque_filter: tuple[tuple[tuple[float, ...], tuple[float, ...]], ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.speed_output, str) or self.speed_output not in SPEED_OUTPUTS:
            raise ProjectError(f"Cascade: speed_output must be one of {', '.join(SPEED_OUTPUTS)} "
                               f"(what the speed PI of eq. 5.10 outputs: a motor torque or the "
                               f"duty cycle), got {self.speed_output!r}")
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in ("friction_ff", "ecm", "speed_output", "speed_filter",
                          "torque_filter") or v is None:
                continue
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ProjectError(f"Cascade: {f.name!r} must be finite and >= 0, got {v!r}")
        for name in ("dt_speed", "dt_torque", "dt_position"):
            if getattr(self, name) <= 0:
                raise ProjectError(f"Cascade: {name!r} must be positive")
        for name in ("speed_filter", "torque_filter"):
            try:
                SectionCascade(getattr(self, name), dt=1.0)
            except (TypeError, ValueError):
                raise ProjectError(f"Cascade: {name!r} must be second-order sections "
                                   "((b0, b1, b2), (1, a1, a2)), got "
                                   f"{getattr(self, name)!r}"[:300]) from None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, str):
                out[f.name] = v
                continue
            if f.name in ("speed_filter", "torque_filter"):
                if v:   # no key without filters: the JSON of a cascade without them is as before
                    out[f.name] = [{"b": [float(x) for x in b], "a": [float(x) for x in a]}
                                   for b, a in v]
                continue
            out[f.name] = v.to_dict() if hasattr(v, "to_dict") else (None if v is None
                                                                     else float(v))
        return out


@dataclass(frozen=True, slots=True)
class Measurements:
    """What an outer law sees at its sample instant (all from sensors, SI units).

    ``omega_l`` is the backward difference of the output encoder over the outer-loop period;
    ``tau_hat`` the latest ECM torque estimate (torque loop).
    """

    t: float
    theta_m: float
    omega_m: float
    theta_s: float
    theta_l: float
    omega_l: float
    tau_hat: float



class DiscretePI:
    """Discrete PI with clamping anti-windup: ``C(z) = kp + ki T z/(z - 1)`` (backward Euler).

    ``u_k = kp e_k + I_k + ff_k`` with ``I_k = I_{k-1} + ki T e_k``; when ``u_k`` exceeds
    ``±limit`` the output is clipped and the integrator keeps its previous value if the error
    would drive it further into saturation (conditional integration).
    """

    def __init__(self, *, kp: float, ki: float, dt: float, limit: float = math.inf) -> None:
        self.kp, self.ki, self.dt, self.limit = float(kp), float(ki), float(dt), float(limit)
        self.integral = 0.0
        self.saturated = False

    def reset(self, integral: float = 0.0) -> None:
        self.integral = float(integral)
        self.saturated = False

    def step(self, error: float, feedforward: float = 0.0) -> float:
        i_new = self.integral + self.ki * self.dt * error
        v = self.kp * error + i_new + feedforward
        self.saturated = False
        if v > self.limit:
            v, self.saturated = self.limit, True
            if error > 0:
                i_new = self.integral
        elif v < -self.limit:
            v, self.saturated = -self.limit, True
            if error < 0:
                i_new = self.integral
        self.integral = i_new
        return v

    def tf(self) -> control.TransferFunction:
        """The unsaturated controller as a python-control discrete TransferFunction."""
        T = self.dt
        return control.tf([self.kp + self.ki * T, -self.kp], [1.0, -1.0], T)

    def state_space(self) -> control.StateSpace:
        """The unsaturated controller as a discrete StateSpace at ``dt``: the state is the
        integral ``I_{k-1}``, ``x_{k+1} = x_k + ki T e_k``, ``u_k = x_k + (kp + ki T) e_k``."""
        T = self.dt
        return control.ss([[1.0]], [[self.ki * T]], [[1.0]], [[self.kp + self.ki * T]], T)


class DiscreteECM:
    """The ECM torque estimator of the microcontroller: ``ECM(s)`` discretised (Tustin default).

    ``step(theta_s)`` returns ``tau_hat`` for the torsion sample and advances the state.
    """

    def __init__(self, ecm: ECM, *, dt: float, method: str = "bilinear") -> None:
        A, B, C, D = ecm.matrices()
        Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((A, B, C, D), dt, method=method)
        self.ecm, self.dt, self.method = ecm, float(dt), method
        self.Ad, self.Bd, self.Cd, self.Dd = Ad, Bd[:, 0], Cd[0], float(Dd[0, 0])
        self.x = np.zeros(2)

    def reset(self, theta_s: float = 0.0) -> None:
        """Start at rest under a constant torsion (the estimate then equals ECM(0)*theta_s)."""
        self.x = np.linalg.solve(np.eye(2) - self.Ad, self.Bd * theta_s)

    def step(self, theta_s: float) -> float:
        y = float(self.Cd @ self.x) + self.Dd * theta_s
        self.x = self.Ad @ self.x + self.Bd * theta_s
        return y

    def tf(self) -> control.TransferFunction:
        """``ECM(s)`` sampled by the same method, as a discrete TransferFunction."""
        return control.sample_system(self.ecm.tf(), self.dt, method="tustin"
                                     if self.method == "bilinear" else self.method)

    def state_space(self) -> control.StateSpace:
        """The estimator as a discrete StateSpace at ``dt``: exactly the matrices :meth:`step`
        runs (input theta_s, output tau_hat)."""
        return control.ss(self.Ad, self.Bd[:, None], self.Cd[None, :], [[self.Dd]], self.dt,
                          inputs=["theta_s"], outputs=["tau_hat"], states=["x1", "x2"],
                          name="ECM_d")


class SectionCascade:
    """Cascaded second-order sections, each run in direct form II transposed (the firmware's
    notch and low-pass filters, :mod:`design.drive.filters`).

    ``sections`` are ``(b, a)`` pairs of three coefficients each in scipy.signal's order
    (``b0 + b1 z^-1 + b2 z^-2`` over ``1 + a1 z^-1 + a2 z^-2``, ``a[0] = 1``); a first-order
    section has ``b2 = a2 = 0`` and then one state. Per section and sample:
    ``y = b0 x + s1``, ``s1 <- b1 x - a1 y + s2``, ``s2 <- b2 x - a2 y``.
    """

    def __init__(self, sections, *, dt: float) -> None:
        self.sections = tuple((tuple(float(v) for v in b), tuple(float(v) for v in a))
                              for b, a in sections)
        for b, a in self.sections:
            if len(b) != 3 or len(a) != 3 or a[0] != 1.0:
                raise ValueError("a section is (b0, b1, b2), (1, a1, a2)")
        self.dt = float(dt)
        self.state = np.zeros((len(self.sections), 2))

    def reset(self) -> None:
        self.state[:] = 0.0

    def step(self, x: float) -> float:
        s = self.state
        for j, ((b0, b1, b2), (_, a1, a2)) in enumerate(self.sections):
            y = b0 * x + s[j, 0]
            s[j, 0] = b1 * x - a1 * y + s[j, 1]
            s[j, 1] = b2 * x - a2 * y
            x = y
        return x

    def state_space(self) -> control.StateSpace:
        """The cascade as a discrete StateSpace at ``dt`` whose states are exactly the DF2T
        states :meth:`step` runs (``s1, s2`` per section; ``s1`` only for a first-order one);
        no sections: the identity."""
        A, B, C, D = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1))
        for (b0, b1, b2), (_, a1, a2) in self.sections:
            if a2 == 0.0 and b2 == 0.0:
                As, Bs = np.array([[-a1]]), np.array([[b1 - a1 * b0]])
                Cs = np.array([[1.0]])
            else:
                As = np.array([[-a1, 1.0], [-a2, 0.0]])
                Bs = np.array([[b1 - a1 * b0], [b2 - a2 * b0]])
                Cs = np.array([[1.0, 0.0]])
            n, m = A.shape[0], As.shape[0]
            # this section after the previous ones: its input is their output C x + D u
            A = np.block([[A, np.zeros((n, m))], [Bs @ C, As]])
            B = np.vstack([B, Bs @ D])
            C = np.hstack([b0 * C, Cs])
            D = b0 * D
        return control.ss(A, B, C, D, self.dt)


class PDPositionLaw:
    """Position PD of eq. (5.12): ``tau_des = k_p (theta_ref(t) - theta_l) - d_p omega_l``."""

    def __init__(self, *, k_p: float, d_p: float, theta_ref: Callable[[float], float]) -> None:
        self.k_p, self.d_p, self.theta_ref = float(k_p), float(d_p), theta_ref

    def __call__(self, t: float, meas: Measurements) -> float:
        return self.k_p * (self.theta_ref(t) - meas.theta_l) - self.d_p * meas.omega_l


class CascadeFirmware:
    """The multirate cascade of Section 5.3 as the twin calls it at every base step ``dt``.

    Entered at one level (``mode``): ``"omega_ref"`` (speed loop only, reference ``w_ref``),
    ``"tau_des"`` (torque + speed loops, reference ``tau_ref``), or an outer ``law`` (position PD
    or any ``tau_des = law(t, measurements)``) every ``cascade.dt_position``. ``electrics``: the
    actuation is the duty cycle (motor electrics simulated) instead of an ideal current loop.
    Calling it with the step index ``k``, time ``tk`` and the sensor readings
    ``(theta_m, omega_m, theta_s, theta_l)`` returns ``(actuation, duty, recorded signals)``.
    """

    def __init__(self, cascade: Cascade, *, ecm: ECM, motor: Motor, dt: float, mode: str,
                 electrics: bool, w_ref: np.ndarray | None = None,
                 tau_ref: np.ndarray | None = None, th_ref: np.ndarray | None = None,
                 law: Callable[[float, Measurements], float] | None = None) -> None:
        self.cascade, self.motor, self.dt, self.mode = cascade, motor, dt, mode
        self.electrics, self.w_ref, self.tau_ref, self.th_ref = electrics, w_ref, tau_ref, th_ref
        self.n_speed = _every(cascade.dt_speed, dt, "dt_speed")
        self.n_torque = _every(cascade.dt_torque, dt, "dt_torque")
        self.n_pos = _every(cascade.dt_position, dt, "dt_position")
        self.duty_pi = cascade.speed_output == "duty"
        tau_m_max = motor.tau_max if cascade.tau_m_max is None else cascade.tau_m_max
        self.speed_pi = DiscretePI(kp=cascade.k_omega, ki=cascade.i_omega, dt=cascade.dt_speed,
                                   limit=1.0 if self.duty_pi else tau_m_max)
        # speed_output="duty": the feed-forward torque S_v,ff as the duty R tau/(k_t V)
        self.ff_scale = motor.R / (motor.k_t * motor.V_supply) if self.duty_pi else 1.0
        self.torque_pi = DiscretePI(kp=cascade.k_tau, ki=cascade.i_tau, dt=cascade.dt_torque,
                                    limit=cascade.omega_ref_max)
        self.speed_filter = (SectionCascade(cascade.speed_filter, dt=cascade.dt_speed)
                             if cascade.speed_filter else None)
        self.torque_filter = (SectionCascade(cascade.torque_filter, dt=cascade.dt_torque)
                              if cascade.torque_filter else None)
        self.ecm_hat = DiscreteECM(cascade.ecm or ecm, dt=cascade.dt_torque)
        self.ff = cascade.friction_ff
        self._ff_memo: dict[float, float] = {}   # the feed-forward per speed estimate
        if th_ref is not None:
            law = PDPositionLaw(k_p=cascade.k_p, d_p=cascade.d_p,
                                theta_ref=lambda tk: float(th_ref[min(int(round(tk / dt)),
                                                                      th_ref.size - 1)]))
        self.law = law
        self.st: dict[str, Any] = {"tau_hat": 0.0, "tau_des": 0.0, "omega_ref": 0.0,
                                   "tau_cmd": 0.0, "u": 0.0, "th_l_prev": None, "om_l": 0.0,
                                   "th_m_prev": None, "om_m": 0.0}
        self.ecm_started = False

    def __call__(self, k: int, tk: float, meas: tuple[float, float, float, float],
                 x: np.ndarray) -> tuple[float, float, dict[str, float]]:
        th_m, om_m, th_s, th_l = meas
        st, cascade, dt = self.st, self.cascade, self.dt
        n_speed, n_torque, n_pos = self.n_speed, self.n_torque, self.n_pos
        law, tmax = self.law, cascade.tau_des_max
        rec: dict[str, float] = {}
        if self.mode != "omega_ref":
            if k % n_torque == 0:
                if not self.ecm_started:
                    self.ecm_hat.reset(th_s)
                    self.ecm_started = True
                st["tau_hat"] = self.ecm_hat.step(th_s)
            if law is not None and k % n_pos == 0:
                prev = st["th_l_prev"]
                st["om_l"] = 0.0 if prev is None else (th_l - prev) / (n_pos * dt)
                st["th_l_prev"] = th_l
                m = Measurements(t=float(tk), theta_m=th_m, omega_m=om_m, theta_s=th_s,
                                 theta_l=th_l, omega_l=st["om_l"], tau_hat=st["tau_hat"])
                st["tau_des"] = min(max(float(law(float(tk), m)), -tmax), tmax)
            elif self.tau_ref is not None and k % n_torque == 0:
                st["tau_des"] = min(max(float(self.tau_ref[k]), -tmax), tmax)
            if k % n_torque == 0:
                st["omega_ref"] = self.torque_pi.step(st["tau_des"] - st["tau_hat"])
                if self.torque_filter is not None:
                    st["omega_ref"] = _clip(self.torque_filter.step(st["omega_ref"]),
                                            cascade.omega_ref_max)
            rec["tau_des"] = st["tau_des"]
            rec["tau_hat"] = st["tau_hat"]
        elif k % n_speed == 0:
            st["omega_ref"] = min(max(float(self.w_ref[k]), -cascade.omega_ref_max),
                                  cascade.omega_ref_max)
        if k % n_speed == 0:
            # speed estimate: backward difference of the motor encoder over the speed period
            prev = st["th_m_prev"]
            st["om_m"] = 0.0 if prev is None else (th_m - prev) / (n_speed * dt)
            st["th_m_prev"] = th_m
            om_hat = st["om_m"]
            fff = 0.0 if self.ff is None else self._ff_memo.get(om_hat)
            if fff is None:   # the quantised speed estimate takes few values: each once
                fff = self._ff_memo[om_hat] = float(self.ff.torque(om_hat))
            if self.duty_pi:
                # the PI output is the duty itself (clipped to [-1, 1] by the PI's limit)
                st["u"] = self.speed_pi.step(st["omega_ref"] - om_hat, self.ff_scale * fff)
                if self.speed_filter is not None:
                    st["u"] = _clip(self.speed_filter.step(st["u"]), self.speed_pi.limit)
            else:
                st["tau_cmd"] = self.speed_pi.step(st["omega_ref"] - om_hat, fff)
                if self.speed_filter is not None:
                    st["tau_cmd"] = _clip(self.speed_filter.step(st["tau_cmd"]),
                                          self.speed_pi.limit)
            if self.electrics and not self.duty_pi:
                st["u"] = min(max(float(self.motor.duty_for_torque(st["tau_cmd"], om_hat)),
                                  -1.0), 1.0)
        rec["omega_m_ref"] = st["omega_ref"]
        if self.th_ref is not None:
            rec["theta_l_ref"] = self.th_ref[k]
        if self.electrics:
            return self.motor.V_supply * st["u"], st["u"], rec
        return st["tau_cmd"], math.nan, rec


def _clip(v: float, limit: float) -> float:
    return min(max(v, -limit), limit)


def _every(period: float, dt: float, name: str) -> int:
    m = period / dt
    if abs(m - round(m)) > 1e-9 * max(1.0, m) or round(m) < 1:
        raise ProjectError(f"simulate_cascade: {name} = {period} s is not an integer multiple "
                           f"of the base step dt = {dt} s")
    return int(round(m))
