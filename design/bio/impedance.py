"""Impedance range of the bio-inspired strategy against PD and the elbow model (Fig. 5.14).

Method: linearisation (the thesis estimated the impedance in Simulink; we linearise around the
operating point and use the python-control cascade of :mod:`design.drive.plant`, continuous time).

* **Bio-inspired outer law**, around the joint angle ``alpha0`` with the co-activation ``c``
  (both muscles at ``c``) as the envelope parameter. Small-signal, the controller of
  :mod:`design.bio.controller` is a PD on ``-θ_L``: ``τ_des = -(K_c + s B_c) θ_L`` with

  - ``K_c = K_int(c) + c_p,α c_p (t_1 + t_2)/2`` and ``B_c = B_int(c) + c_p,α c_d (t_1 + t_2)/2``:
    the muscles' own stiffness (eq. 2.14) and viscosity (-∂τ/∂ω, the two sides of the
    force-velocity kink averaged), plus the spindle/α-MN reflex; the reciprocal activation sends
    the reflex to M2 for one sign and to M1 for the other, ``t_i = r F_max F_La,i`` their torque
    per unit activation, so a small symmetric oscillation sees the mean of the two slopes (the
    describing function of the switch); the reflex vanishes at c = 1 (Renshaw saturation);
  - the GTO set-point offset of eq. (4.3), ``Δα = τ_L / K_des`` with the GTO signal -τ̂_L: it
    turns the reflex stiffness K_c into the rendered ``K_c K_des / (K_c + K_des) ≈ K_des`` at low
    frequency, and K_des is the muscles' own stiffness at co-activation c (what the stiffness
    PI holds: K_comp = K_des);
  - frozen: the stiffness PI's dynamics (it holds the co-activation, the envelope's parameter)
    and the adaptive term K_S (zero without a sustained position error).

  With the drive: ``Z = -T_L / Ω_L`` of the cascade (speed and torque PI of ``cascade``) with
  this outer law on the load-side inertia ``J_l + J_extra`` (the lever); without the drive
  (the elbow model, Fig. 5.14a's light-gray area): ``Z = J s + B_c + K_eff / s`` with the same
  inertia and ``K_eff = K_c K_des / (K_c + K_des)``.
* **PD** (eq. 5.12): ``k_p`` in [0.001, 200], ``d_p`` in [0.001, 10] (Table 5.8) on a log grid;
  stable grid points only.
* **Passivity bound**: the elastomer's own impedance ``|ECM(jω)/(jω)|`` (Fig. 5.14's dashed line).

Definitions (docs/bio_control.md, "Fig. 5.14"):

* ``pd_above_bio_until_rad_s``: the highest grid frequency up to which the PD maximum envelope
  stays above the bio-inspired maximum envelope at every lower grid frequency (None if it is not
  above at the lowest);
* ``bio_controllable_until_rad_s``: the highest grid frequency where the bio-inspired max/min
  envelopes differ by more than 3 dB (|Z_max| / |Z_min| > √2), the criterion of
  :mod:`design.drive.impedance` for PD.

May import: python-control, numpy, :mod:`design.bio.controller`, :mod:`design.bio.fastmuscle`,
:mod:`design.drive.impedance`, :mod:`design.drive.plant`, :mod:`design.muscle.model`, :mod:`sysid`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import control as ct
import numpy as np

from design.bio.controller import BioGains
from design.bio.fastmuscle import LinearisedJoint
from design.drive.impedance import ecm_impedance, impedance_magnitude
from design.drive.plant import (
    PDGains,
    PIGains,
    PlantOptions,
    closed_loop_impedance,
    impedance_from_loop,
    torque_closed_loop,
)
from design.muscle.model import MuscleSet, elbow
from sysid.errors import DataError
from sysid.firmware import Cascade
from sysid.models import DriveModel
from sysid.serial import Record, plain

#: The thesis's numbers (Section 5.3.4).
THESIS_PD_ABOVE_BIO_UNTIL = 60.0
THESIS_BIO_CONTROLLABLE_UNTIL = 300.0


def bio_linear_gains(setup: MuscleSet, *, alpha0: float, coactivation: float,
                     gains: BioGains | None = None, h: float = 1e-6) -> tuple[float, float]:
    """``(K_c, B_c)`` of the linearised bio-inspired law (module docstring)."""
    g = gains or BioGains()
    lin = LinearisedJoint(setup)
    c = float(coactivation)
    a = (c, c)
    co = lin.coefficients(alpha0, 0.0)
    k_int = co.stiffness(a)
    t0 = lin.torque(alpha0, 0.0, a)
    b_int = 0.5 * (-(lin.torque(alpha0, h, a) - t0) / h - (t0 - lin.torque(alpha0, -h, a)) / h)
    slope = 0.5 * (abs(co.t[0]) + abs(co.t[1])) if c < 1.0 else 0.0
    return (float(k_int + g.c_p_alpha * g.c_p * slope),
            float(b_int + g.c_p_alpha * g.c_d * slope))


def bio_closed_loop_impedance(model: DriveModel, speed: PIGains, torque: PIGains, *,
                              K_c: float, B_c: float, k_des: float,
                              options: PlantOptions) -> ct.TransferFunction:
    """``Z = -T_L/Ω_L`` of the cascade with the linearised bio-inspired law including the GTO
    set-point offset (eq. 4.3): ``τ_des = -K_c θ_L - B_c ω_L + (K_c / K_des) τ_GTO`` with the
    GTO signal ``τ_GTO = -τ̂_L`` (as on the twin, :mod:`design.bio.drive`)."""
    W = torque_closed_loop(model, speed, torque, load="free", options=options,
                           outputs=("theta_l", "omega_l"))
    law = ct.ss(np.zeros((0, 0)), np.zeros((0, 3)), np.zeros((1, 0)),
                [[-K_c, -B_c, -K_c / k_des]], inputs=["theta_l", "omega_l", "tau_hat"],
                outputs=["tau_des"], name="bio")
    try:
        L = ct.interconnect([W, law], inplist=["tau_l"], outlist=["omega_l"],
                            inputs=["tau_l"], outputs=["omega_l"], name="W_bio",
                            ignore_outputs=["omega_ref"])
    except RuntimeError as exc:  # python-control: "algebraic loop detected"
        raise DataError(f"bio-inspired impedance: closing the GTO feedback -tau_hat on the "
                        f"{model.model!r} drive model failed ({exc}); the elastomer torque "
                        "must not feed through from tau_des (use model = 'two_mass' or "
                        "'three_mass')") from exc
    return impedance_from_loop(L)


def bio_muscle_stiffness(setup: MuscleSet, *, alpha0: float, coactivation: float) -> float:
    """The muscles' own stiffness (eq. 2.14) at co-activation ``c``: the K_des that the
    stiffness PI holds at that co-activation."""
    lin = LinearisedJoint(setup)
    return float(lin.coefficients(alpha0, 0.0).stiffness((coactivation, coactivation)))


def _floats(values) -> tuple[float, ...]:
    return tuple(float(v) for v in np.asarray(values, dtype=float))


def _stable(Z: ct.TransferFunction) -> bool:
    num = np.trim_zeros(np.asarray(Z.num[0][0], float), "f")
    r = np.roots(num)
    return bool(np.all(r.real < -1e-9 * np.maximum(1.0, np.abs(r))))


def _first_band_end(mask: np.ndarray, w: np.ndarray) -> float | None:
    if not mask[0]:
        return None
    bad = np.flatnonzero(~mask)
    return float(w[-1] if bad.size == 0 else w[bad[0] - 1])


@dataclass(frozen=True)
class PDGridPoint(Record):
    """One PD gain pair of the envelope grid and whether its loop is stable."""

    k_p: float
    d_p: float
    stable: bool


@dataclass(frozen=True)
class BioGridPoint(Record):
    """One co-activation of the bio-inspired envelope: the linearised gains, K_des, stability."""

    coactivation: float
    K_c: float
    B_c: float
    K_des: float
    stable: bool


@dataclass(frozen=True)
class ImpedanceSettings(Record):
    """The settings of :func:`impedance_comparison`; ``cascade`` is
    :meth:`sysid.simulate.Cascade.to_dict` (a sysid object, in its own JSON form)."""

    alpha0: float
    lever_inertia: float
    coactivations: tuple[float, ...]
    k_p_range: tuple[float, float]
    d_p_range: tuple[float, float]
    n_kp: int
    n_dp: int
    actuation: str
    cascade: dict[str, Any]


#: How the two frequencies of Fig. 5.14 are defined (module docstring).
DEFINITIONS = {
    "pd_above_bio_until_rad_s": "highest grid frequency up to which max|Z_PD| > max|Z_bio| at "
    "every lower grid frequency",
    "bio_controllable_until_rad_s": "highest grid frequency where max|Z_bio| / min|Z_bio| over "
    "the co-activation range exceeds 3 dB (sqrt 2)"}
METHOD = ("linearised continuous-time cascade (python-control), bio-inspired law linearised "
          "around alpha0 per co-activation")


@dataclass(frozen=True)
class ImpedanceComparison(Record):
    """Fig. 5.14: envelopes (|Z| in N·m·s/rad on ``omega`` rad/s) and the two frequencies.

    ``method``, ``thesis`` (60 and 300 rad/s) and ``definitions`` are derived, read-only keys
    of the JSON form."""

    omega: tuple[float, ...]
    pd_min: tuple[float, ...]
    pd_max: tuple[float, ...]
    bio_min: tuple[float, ...]
    bio_max: tuple[float, ...]
    elbow_min: tuple[float, ...]
    elbow_max: tuple[float, ...]
    elastomer_passivity_bound: tuple[float, ...]
    pd_above_bio_until_rad_s: float | None
    bio_controllable_until_rad_s: float | None
    pd_grid: tuple[PDGridPoint, ...]
    bio_grid: tuple[BioGridPoint, ...]
    bio_below_elastomer_until_rad_s: float | None
    settings: ImpedanceSettings | None = None
    figure: str = "Fig. 5.14"

    _derived_keys = frozenset({"method", "thesis", "definitions"})

    def to_dict(self) -> dict[str, Any]:
        return {**super().to_dict(), "method": METHOD,
                "thesis": {"pd_above_bio_until_rad_s": THESIS_PD_ABOVE_BIO_UNTIL,
                           "bio_controllable_until_rad_s": THESIS_BIO_CONTROLLABLE_UNTIL},
                "definitions": dict(DEFINITIONS)}


def impedance_comparison(drive_model: DriveModel, *, cascade: Cascade | None = None,
                         setup: MuscleSet | None = None, gains: BioGains | None = None,
                         alpha0: float = -0.3, lever_inertia: float = 5e-3,
                         coactivations=(0.0, 0.2, 0.4, 0.6, 0.8, 0.95),
                         k_p_range=(0.001, 200.0), d_p_range=(0.001, 10.0), n_kp: int = 17,
                         n_dp: int = 5,
                         omega_min: float = 0.1, omega_max: float = 1.0e4, n_points: int = 120,
                         actuation: str = "torque") -> ImpedanceComparison:
    """Envelopes of Fig. 5.14 and the frequencies compared with the thesis's 60 and 300 rad/s.

    ``cascade`` gives the speed/torque PI gains (Table 5.8 by default); ``lever_inertia`` is
    added at the output (default 5e-3 kg·m², the lever of :mod:`design.bio.drive`);
    ``actuation`` as in :class:`design.drive.plant.PlantOptions` (the drive twin's default ideal
    current loop).
    """
    if not (0 < omega_min < omega_max) or n_points < 2:
        raise DataError("impedance grid needs 0 < omega_min < omega_max and n_points >= 2")
    if drive_model.model == "rigid":
        raise DataError("impedance_comparison needs an elastic drive model (two_mass or "
                        "three_mass): the rigid model has no elastomer, so the torque loop on "
                        "its torque estimate is an algebraic loop; set drive.model")
    casc = cascade or Cascade()
    setup = setup or elbow()
    speed = PIGains(casc.k_omega, casc.i_omega)
    torque = PIGains(casc.k_tau, casc.i_tau)
    opts = PlantOptions(actuation=actuation, J_extra=float(lever_inertia))
    w = np.logspace(math.log10(omega_min), math.log10(omega_max), int(n_points))
    J = drive_model.J_l + float(lever_inertia)
    s = 1j * w
    # PD envelope
    pd_mags, pd_grid = [], []
    for kp in np.logspace(math.log10(k_p_range[0]), math.log10(k_p_range[1]), n_kp):
        for dp in np.logspace(math.log10(d_p_range[0]), math.log10(d_p_range[1]), n_dp):
            Z = closed_loop_impedance(drive_model, speed, torque, PDGains(float(kp), float(dp)),
                                      options=opts)
            ok = _stable(Z)
            pd_grid.append(PDGridPoint(k_p=float(kp), d_p=float(dp), stable=ok))
            if ok:
                pd_mags.append(impedance_magnitude(Z, w))
    if not pd_mags:
        raise DataError("no stable PD gain on the grid; no PD impedance envelope")
    # bio envelope, with and without the drive
    bio_mags, elbow_mags, bio_grid = [], [], []
    for c in coactivations:
        Kc, Bc = bio_linear_gains(setup, alpha0=alpha0, coactivation=float(c), gains=gains)
        kd = max(bio_muscle_stiffness(setup, alpha0=alpha0, coactivation=float(c)), 1e-3)
        Z = bio_closed_loop_impedance(drive_model, speed, torque, K_c=Kc, B_c=Bc, k_des=kd,
                                      options=opts)
        ok = _stable(Z)
        bio_grid.append(BioGridPoint(coactivation=float(c), K_c=Kc, B_c=Bc, K_des=kd,
                                     stable=ok))
        # the elbow without the drive: J s + B_c + K_eff / s, the GTO offset in statics
        # turning K_c into K_c K_des / (K_c + K_des)
        elbow_mags.append(np.abs(J * s + Bc + Kc * kd / (Kc + kd) / s))
        if ok:
            bio_mags.append(impedance_magnitude(Z, w))
    if not bio_mags:
        raise DataError("the bio-inspired law is unstable on the drive at every co-activation")
    P, B, E = np.array(pd_mags), np.array(bio_mags), np.array(elbow_mags)
    pd_min, pd_max = P.min(axis=0), P.max(axis=0)
    bio_min, bio_max = B.min(axis=0), B.max(axis=0)
    ze = impedance_magnitude(ecm_impedance(drive_model), w)
    big = np.flatnonzero(bio_max / bio_min > math.sqrt(2))
    return ImpedanceComparison(
        omega=_floats(w), pd_min=_floats(pd_min), pd_max=_floats(pd_max),
        bio_min=_floats(bio_min), bio_max=_floats(bio_max), elbow_min=_floats(E.min(axis=0)),
        elbow_max=_floats(E.max(axis=0)), elastomer_passivity_bound=_floats(ze),
        pd_above_bio_until_rad_s=_first_band_end(pd_max > bio_max, w),
        bio_controllable_until_rad_s=float(w[big[-1]]) if big.size else None,
        pd_grid=tuple(pd_grid), bio_grid=tuple(bio_grid),
        bio_below_elastomer_until_rad_s=_first_band_end(bio_max <= ze, w),
        settings=ImpedanceSettings(
            alpha0=float(alpha0), lever_inertia=float(lever_inertia),
            coactivations=tuple(float(c) for c in coactivations),
            k_p_range=(float(k_p_range[0]), float(k_p_range[1])),
            d_p_range=(float(d_p_range[0]), float(d_p_range[1])), n_kp=int(n_kp),
            n_dp=int(n_dp), actuation=actuation, cascade=plain(casc.to_dict())))


__all__ = ["BioGridPoint", "ImpedanceComparison", "ImpedanceSettings", "PDGridPoint",
           "impedance_comparison", "bio_linear_gains",
           "THESIS_PD_ABOVE_BIO_UNTIL", "THESIS_BIO_CONTROLLABLE_UNTIL"]
