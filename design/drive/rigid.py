"""Loops of a rigid axis: a speed PI and a position P on top of it (docs/design_rigid.md).

The plant is one inertia with viscous friction, force or torque ``u`` to speed ``omega``::

    G(s) = 1 / (J s + F_v),        theta = omega / s

(an EMPS-like linear axis: ``J`` in kg, ``F_v`` in N·s/m; a rotary one: kg·m², N·m·s/rad).
Coulomb friction ``F_c sign(omega)`` is linearised at a non-zero operating speed: there its
slope is zero, so it is a constant disturbance of size ``F_c`` that the speed PI's integrator
rejects; it does not enter the loop dynamics (stated in the result as ``friction_linearised``).

The firmware model is the one of :mod:`design.drive.loops` for the cascade: a ZOH plant at the
sample time ``T`` of the log, the speed estimated by the backward difference of the position
(:func:`design.drive.sampled.zoh_with_speed_estimate`), a backward-Euler PI and a computation delay
of
``delay_samples`` periods (default one). Position P: ``omega_ref = k_p (theta_ref - theta)``
computed at the same instant as the speed PI, so it adds no delay of its own.

Design: the speed PI places its zero ``speed_zero_ratio`` (4) below the crossover and takes the
highest crossover at which the *discrete* loop keeps ``speed_phase_margin_deg``; the position P
takes the highest gain at which the discrete position loop keeps ``position_phase_margin_deg``.
Both are then judged by :func:`design.drive.stability.analyse_loop` in continuous and discrete time.

May import: control, numpy, :mod:`design.drive.loopresult`, :mod:`design.drive.plant`,
:mod:`design.drive.responses`, :mod:`design.drive.rootlocus`, :mod:`design.drive.sampled`,
:mod:`design.drive.speccheck`, :mod:`design.drive.stability`, :mod:`sysid.errors`,
:mod:`sysid.serial` and the standard library.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import control as ct
import numpy as np

from design.drive.loopresult import CurvesReport, LoopResult, TransferData, VerdictPair
from design.drive.plant import PIGains
from design.drive.responses import (
    BodePair,
    StepCurve,
    StepPair,
    bode_curve,
    freqresp,
    tf_coefficients,
)
from design.drive.rootlocus import root_locus
from design.drive.sampled import delay, discrete_pi, zoh_with_speed_estimate
from design.drive.speccheck import SpecCheck, check_spec
from design.drive.stability import LoopVerdict, analyse_loop
from sysid.errors import DataError
from sysid.serial import Record

__all__ = ["RigidAxis", "RigidSpec", "RigidDesign", "speed_loops", "position_loops",
           "design_speed_pi", "design_position_p", "evaluate_speed", "evaluate_position",
           "design_rigid", "crossover_for_phase_margin"]

UNITS = {"rotary": {"inertia": "kg·m²", "viscous": "N·m·s/rad", "coulomb": "N·m",
                    "u": "N·m", "speed": "rad/s", "position": "rad"},
         "linear": {"inertia": "kg", "viscous": "N·s/m", "coulomb": "N",
                    "u": "N", "speed": "m/s", "position": "m"}}


@dataclass(frozen=True)
class RigidAxis(Record):
    """A rigid axis: inertia ``J`` (> 0), viscous friction ``F_v`` (>= 0) and Coulomb friction
    ``F_c`` (>= 0; reported, a constant disturbance in the linearised loop)."""

    inertia: float
    viscous: float = 0.0
    coulomb: float = 0.0
    motion: str = "rotary"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.inertia) and self.inertia > 0):
            raise DataError(f"rigid axis: the inertia must be a finite number > 0, got "
                            f"{self.inertia!r}")
        for name in ("viscous", "coulomb"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise DataError(f"rigid axis: {name} friction must be finite and >= 0, got {v!r}")
        if self.motion not in UNITS:
            raise DataError(f"rigid axis: motion must be 'rotary' or 'linear', got "
                            f"{self.motion!r}")

    @property
    def pole_rad_s(self) -> float:
        """The plant's pole ``-F_v/J`` (its magnitude)."""
        return self.viscous / self.inertia

    def block(self) -> ct.StateSpace:
        """``u -> [omega, theta]``, states ``[omega, theta]``."""
        J, F = self.inertia, self.viscous
        return ct.ss([[-F / J, 0.0], [1.0, 0.0]], [[1.0 / J], [0.0]], np.eye(2), np.zeros((2, 1)))

    def speed_plant(self) -> ct.StateSpace:
        blk = self.block()
        return ct.ss(blk.A[:1, :1], blk.B[:1], [[1.0]], [[0.0]])

    _derived_keys: ClassVar[frozenset[str]] = frozenset({"type", "units", "pole_rad_s"})

    def to_dict(self) -> dict[str, Any]:
        return {"type": "rigid", **super().to_dict(), "units": UNITS[self.motion],
                "pole_rad_s": self.pole_rad_s}


@dataclass(frozen=True)
class RigidSpec(Record):
    """Design targets and checks of the rigid loops (``[design.speed]``/``[design.position]``)."""

    sample_time_s: float
    delay_samples: int = 1
    speed_phase_margin_deg: float = 60.0
    speed_zero_ratio: float = 4.0
    speed_crossover_max_rad_s: float | None = None
    position_phase_margin_deg: float = 60.0
    gain_margin_min_db: float = 6.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.sample_time_s) and self.sample_time_s > 0):
            raise DataError(f"rigid design: the sample time must be > 0 s, got "
                            f"{self.sample_time_s!r}")
        for name in ("speed_phase_margin_deg", "position_phase_margin_deg"):
            if not 0 < getattr(self, name) < 90:
                raise DataError(f"rigid design: {name} must lie in (0, 90) degrees, got "
                                f"{getattr(self, name)!r}")
        if self.speed_zero_ratio <= 1:
            raise DataError("rigid design: the PI zero must lie below the crossover "
                            f"(speed_zero_ratio > 1), got {self.speed_zero_ratio!r}")


# ---------------------------------------------------------------------------------------------
# loops
# ---------------------------------------------------------------------------------------------
def _pi_ss(g: PIGains, dt: float | None = None) -> ct.StateSpace:
    """``k + i/s`` (continuous) or the backward-Euler PI at ``dt``; a pure gain when ``i = 0``
    (no integrator state that the loop could neither reach nor see)."""
    if g.i == 0:
        return ct.ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[g.k]],
                     0 if dt is None else dt)
    return ct.ss([[0.0]], [[1.0]], [[g.i]], [[g.k]]) if dt is None else discrete_pi(g, dt)


def speed_loops(axis: RigidAxis, gains: PIGains, spec: RigidSpec
                ) -> tuple[ct.StateSpace, ct.StateSpace]:
    """Open speed loops: ``(k + i/s) G(s)`` and the discrete firmware loop at ``T``."""
    G = axis.speed_plant()
    T = spec.sample_time_s
    Lc = ct.series(_pi_ss(gains), G)
    Ld = ct.series(_pi_ss(gains, T), delay(spec.delay_samples, T),
                   zoh_with_speed_estimate(G, T))
    return Lc, Ld


def _speed_closed(axis: RigidAxis, gains: PIGains, spec: RigidSpec
                  ) -> tuple[ct.StateSpace, ct.StateSpace]:
    """``omega_ref -> theta`` with the speed loop closed: continuous and discrete."""
    T = spec.sample_time_s
    Hd = zoh_with_speed_estimate(axis.block(), T, sampled_rows=(1,))  # [omega_hat, theta]
    out = []
    for fwd, dt in ((ct.series(_pi_ss(gains), axis.block()), 0),
                    (ct.series(_pi_ss(gains, T), delay(spec.delay_samples, T), Hd), T)):
        W = ct.feedback(fwd, ct.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)),
                                   [[1.0, 0.0]], dt))
        out.append(ct.ss(W.A, W.B, W.C[[1]], W.D[[1]], dt))
    return out[0], out[1]


def position_loops(axis: RigidAxis, speed: PIGains, k_p: float, spec: RigidSpec
                   ) -> tuple[ct.StateSpace, ct.StateSpace]:
    """Open position loops ``k_p W(s)``, ``W = omega_ref -> theta`` (speed loop closed)."""
    Wc, Wd = _speed_closed(axis, speed, spec)
    return ct.series(ct.ss([], [], [], [[k_p]]), Wc), ct.series(
        ct.ss([], [], [], [[k_p]], Wd.dt), Wd)


# ---------------------------------------------------------------------------------------------
# design
# ---------------------------------------------------------------------------------------------
def crossover_for_phase_margin(w: np.ndarray, pm_deg: np.ndarray, target_deg: float) -> int:
    """Index of the highest grid frequency below the first one where the phase margin
    ``pm_deg`` (on the increasing grid ``w``) falls below ``target_deg``; raises when even the
    lowest frequency misses it."""
    bad = np.flatnonzero(pm_deg < target_deg)
    j = (int(bad[0]) if bad.size else w.size) - 1
    if j < 0:
        raise DataError(f"rigid design: no crossover keeps a {target_deg:g}° phase margin at "
                        "this sample time and delay")
    return j


def _grid(spec: RigidSpec, lo: float) -> np.ndarray:
    nyq = math.pi / spec.sample_time_s
    return np.logspace(math.log10(lo), math.log10(0.999 * nyq), 4000)


def design_speed_pi(axis: RigidAxis, spec: RigidSpec) -> PIGains:
    """The speed PI of the rigid axis (module docstring): zero at ``omega_c/ratio``, the
    highest ``omega_c`` whose discrete loop keeps the phase margin, ``k`` from
    ``|L(omega_c)| = 1``."""
    T, r = spec.sample_time_s, spec.speed_zero_ratio
    w = _grid(spec, 1e-4 * math.pi / T)
    x = np.exp(1j * w * T)
    H = freqresp(zoh_with_speed_estimate(axis.speed_plant(), T), w) * x ** (-spec.delay_samples)
    z = w / r
    # backward-Euler PI per unit k with its zero at w/r, evaluated at its own crossover w
    shape = ((1.0 + z * T) * x - 1.0) / (x - 1.0) * H
    pm = 180.0 + np.degrees(np.unwrap(np.angle(shape)))
    pm -= 360.0 * np.round((pm[0] - 90.0) / 360.0)  # low-frequency end near +90°
    j = crossover_for_phase_margin(w, pm, spec.speed_phase_margin_deg + 0.01)
    if spec.speed_crossover_max_rad_s is not None:
        j = min(j, int(np.searchsorted(w, spec.speed_crossover_max_rad_s, side="right")) - 1)
    k = 1.0 / float(np.abs(shape[j]))
    return PIGains(k, k * float(z[j]))


def design_position_p(axis: RigidAxis, speed: PIGains, spec: RigidSpec) -> float:
    """The highest position gain ``k_p`` (1/s) whose discrete loop keeps the phase margin."""
    _, Wd = _speed_closed(axis, speed, spec)
    w = _grid(spec, 1e-6 * math.pi / spec.sample_time_s)
    F = freqresp(Wd, w)
    pm = 180.0 + np.degrees(np.unwrap(np.angle(F)))
    pm -= 360.0 * np.round((pm[0] - 90.0) / 360.0)
    j = crossover_for_phase_margin(w, pm, spec.position_phase_margin_deg + 0.01)
    return 1.0 / float(np.abs(F[j]))


# ---------------------------------------------------------------------------------------------
# verdicts
# ---------------------------------------------------------------------------------------------
def _checks(vc: LoopVerdict, vd: LoopVerdict, pm_min: float, gm_min_db: float
            ) -> list[SpecCheck]:
    out = []
    for tag, v in (("continuous", vc), ("discrete", vd)):
        out.append(check_spec(f"stable ({tag})", required=True, achieved=v.stable,
                              kind="equal", note="" if v.stable else
                              f"closed loop {v.status}: critical pole {v.critical_pole}"))
    for tag, v in (("continuous", vc), ("discrete", vd)):
        bad = "" if v.stable else f"closed loop {v.status}"
        out.append(check_spec(f"phase_margin ({tag})", required=pm_min,
                              achieved=v.phase_margin_deg if v.stable else None, kind="min",
                              unit="deg", note=bad))
    gm = min(vd.gain_margin_upper_db, vd.gain_margin_lower_db) if vd.stable else None
    out.append(check_spec("gain_margin (discrete)", required=gm_min_db, achieved=gm, kind="min",
                          unit="dB", note="" if vd.stable else f"closed loop {vd.status}"))
    return out


def _report(Lc, Ld, vc: LoopVerdict, vd: LoopVerdict, T: float) -> CurvesReport:
    lo = 0.01 * min((g.omega_rad_s for g in vc.gain_crossovers), default=1.0)
    w = np.logspace(math.log10(lo), math.log10(math.pi / T) + 0.3, 300)
    step: dict[str, StepCurve | None] = {"continuous": None, "discrete": None}
    for tag, L, v in (("continuous", Lc, vc), ("discrete", Ld, vd)):
        if v.stable and v.step is not None:
            t_end = 2.0 * max(v.step.settling_time_s, 10 * T)
            Tcl = ct.feedback(L, 1)
            t = (np.arange(0.0, t_end, T) if Tcl.dt not in (None, 0)
                 else np.linspace(0.0, t_end, 300))
            y = np.asarray(ct.step_response(Tcl, T=t).outputs).reshape(-1)
            s = max(1, t.size // 300)
            step[tag] = StepCurve(t=tuple(float(x) for x in t[::s]),
                                  y=tuple(float(x) for x in y[::s]))
    return CurvesReport(bode=BodePair(continuous=bode_curve(Lc, w), discrete=bode_curve(Ld, w)),
                        step=StepPair(**step) if any(step.values()) else None,
                        root_locus=root_locus(Lc, gains=np.logspace(-2, 2, 120)))


def _open_loop(Lc, Ld) -> dict[str, TransferData]:
    nc, dc = tf_coefficients(Lc)
    nd, dd = tf_coefficients(Ld)
    return {"continuous": TransferData(num=tuple(nc), den=tuple(dc), dt=0.0),
            "discrete": TransferData(num=tuple(nd), den=tuple(dd), dt=float(Ld.dt))}


def evaluate_speed(axis: RigidAxis, gains: PIGains, spec: RigidSpec, *,
                   source: str = "designed") -> LoopResult:
    """Verdicts of the rigid speed loop: stable, phase margin, gain margin (discrete)."""
    Lc, Ld = speed_loops(axis, gains, spec)
    vc = analyse_loop(Lc, name="rigid speed (continuous)")
    vd = analyse_loop(Ld, name="rigid speed (discrete)")
    plant = {"name": "G = 1/(J s + F_v)", "input": "u", "output": "omega",
             "num": (1.0,), "den": (axis.inertia, axis.viscous), "dt": spec.sample_time_s,
             "delay_samples": spec.delay_samples, "speed_estimate": "backward difference",
             "friction_linearised": "Coulomb friction at a non-zero operating speed: slope 0, "
             f"a constant disturbance of {axis.coulomb:.4g} rejected by the integrator"}
    return LoopResult(loop="rigid_speed", source=source, gains=gains.to_dict(), plant=plant,
                      open_loop=_open_loop(Lc, Ld), verdict=VerdictPair(continuous=vc, discrete=vd),
                      specs=tuple(_checks(vc, vd, spec.speed_phase_margin_deg,
                                          spec.gain_margin_min_db)),
                      report=_report(Lc, Ld, vc, vd, spec.sample_time_s))


def evaluate_position(axis: RigidAxis, speed: PIGains, k_p: float, spec: RigidSpec, *,
                      source: str = "designed") -> LoopResult:
    """Verdicts of the position P loop on the closed speed loop ``speed``."""
    if not (math.isfinite(k_p) and k_p > 0):
        raise DataError(f"position gain k_p must be a finite number > 0, got {k_p!r}")
    Lc, Ld = position_loops(axis, speed, k_p, spec)
    vc = analyse_loop(Lc, name="rigid position (continuous)")
    vd = analyse_loop(Ld, name="rigid position (discrete)")
    plant = {"name": "W = omega_ref -> theta (speed loop closed)", "input": "omega_ref",
             "output": "theta", "speed_gains": speed.to_dict(), "dt": spec.sample_time_s,
             "delay_samples": spec.delay_samples}
    return LoopResult(loop="rigid_position", source=source, gains={"k_p": float(k_p)},
                      plant=plant, open_loop=_open_loop(Lc, Ld),
                      verdict=VerdictPair(continuous=vc, discrete=vd),
                      specs=tuple(_checks(vc, vd, spec.position_phase_margin_deg,
                                          spec.gain_margin_min_db)),
                      report=_report(Lc, Ld, vc, vd, spec.sample_time_s))


@dataclass(frozen=True)
class RigidDesign(Record):
    """The rigid axis, the specs, and the speed and position verdicts (designed gains or the
    firmware's given ones)."""

    axis: RigidAxis
    spec: RigidSpec
    speed: LoopResult
    position: LoopResult

    def to_dict(self) -> dict[str, Any]:
        d = super().to_dict()
        # the loops under the names the report and design.json use for them
        return {"axis": d["axis"], "spec": d["spec"], "rigid_speed": d["speed"],
                "rigid_position": d["position"]}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RigidDesign:
        return super().from_dict({"axis": data.get("axis"), "spec": data.get("spec"),
                                  "speed": data.get("rigid_speed"),
                                  "position": data.get("rigid_position")})


def design_rigid(axis: RigidAxis, spec: RigidSpec, *,
                 speed_gains: Mapping[str, float] | None = None,
                 k_p: float | None = None) -> RigidDesign:
    """Design (or, for given firmware gains, evaluate) both loops. The position loop is
    designed on the speed loop that is actually run (the firmware's when given)."""
    sp = (PIGains(float(speed_gains["k"]), float(speed_gains.get("i", 0.0)))
          if speed_gains else design_speed_pi(axis, spec))
    speed = evaluate_speed(axis, sp, spec, source="firmware" if speed_gains else "designed")
    kp = float(k_p) if k_p is not None else design_position_p(axis, sp, spec)
    pos = evaluate_position(axis, sp, kp, spec, source="firmware" if k_p is not None
                            else "designed")
    return RigidDesign(axis=axis, spec=spec, speed=speed, position=pos)
