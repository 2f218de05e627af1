"""Output impedance of the joint and passivity (thesis Section 5.3.4, eqs. 5.14-5.16).

* intrinsic impedance ``Z_L = J_L s + d_L + ECM(s)/s`` (eq. 5.16, motor at rest);
* the elastomer's own impedance ``ECM(s)/s`` (the black dashed line of Fig. 5.14) and its
  passivity (:func:`design.passivity.passivity_test`);
* the closed-loop output impedance ``Z = -T_L/Omega_L`` (eq. 5.14) of the cascade with the PD law
  (eq. 5.12) over its gain ranges: min/max envelopes over the stable grid points (Fig. 5.14b), or
  with any outer torque law ``K(s)``;
* the rendered-stiffness bound: the largest ``k_p`` whose impedance stays below the elastomer's
  at every grid frequency up to the controllable frequency (above it the output inertia, not the
  controller, sets the impedance) (Vallery et al. 2007, thesis footnote 9), with the passivity
  verdict of the closed-loop impedance at that gain;
* the frequency up to which the impedance is controllable: the highest grid frequency where the
  max/min envelope ratio still exceeds 3 dB (above it the gains no longer change ``|Z|``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import control as ct
import numpy as np

from design.passivity import passivity_test
from design.plant import (
    DEFAULT_OPTIONS,
    PDGains,
    PIGains,
    PlantOptions,
    closed_loop_impedance,
    intrinsic_impedance,
)
from design.stability import json_plain
from sysid.errors import DataError
from sysid.models import DriveModel

__all__ = ["ImpedanceResult", "impedance_analysis", "impedance_magnitude", "ecm_impedance"]


def ecm_impedance(model: DriveModel) -> ct.TransferFunction:
    """``ECM(s)/s``: the elastomer coupling as a one-port (velocity -> torque)."""
    return ct.tf(model.ecm.num, np.polymul(model.ecm.den, [1.0, 0.0]))


def impedance_magnitude(Z: ct.TransferFunction, omega: np.ndarray) -> np.ndarray:
    num, den = np.asarray(Z.num[0][0], float), np.asarray(Z.den[0][0], float)
    s = 1j * np.asarray(omega, float)
    return np.abs(np.polyval(num, s) / np.polyval(den, s))


@dataclass(frozen=True)
class ImpedanceResult:
    """Impedance data of Section 5.3.4 (all magnitudes in N·m·s/rad on ``omega`` rad/s)."""

    omega: np.ndarray
    intrinsic: np.ndarray
    elastomer: np.ndarray
    output_inertia: np.ndarray
    pd_min: np.ndarray
    pd_max: np.ndarray
    pd_grid: tuple[tuple[float, float, bool], ...]
    controllable_up_to_rad_s: float | None
    stiffness_bound_k_p: float | None
    stiffness_bound_passive: bool | None
    elastomer_static_stiffness: float
    passivity_elastomer: dict[str, Any]
    passivity_intrinsic: dict[str, Any]
    outer_law: dict[str, Any] | None

    def to_dict(self) -> dict[str, Any]:
        return json_plain({
            "omega": self.omega, "intrinsic": self.intrinsic, "elastomer": self.elastomer,
            "output_inertia": self.output_inertia, "pd_min": self.pd_min, "pd_max": self.pd_max,
            "pd_grid": [{"k_p": a, "d_p": b, "stable": c} for a, b, c in self.pd_grid],
            "controllable_up_to_rad_s": self.controllable_up_to_rad_s,
            "stiffness_bound_k_p": self.stiffness_bound_k_p,
            "stiffness_bound_passive": self.stiffness_bound_passive,
            "elastomer_static_stiffness": self.elastomer_static_stiffness,
            "passivity_elastomer": self.passivity_elastomer,
            "passivity_intrinsic": self.passivity_intrinsic, "outer_law": self.outer_law})


def _stable_Z(Z: ct.TransferFunction) -> bool:
    # the closed loop's poles are the zeros of Z = -1/H
    num = np.trim_zeros(np.asarray(Z.num[0][0], float), "f")
    r = np.roots(num)
    return bool(np.all(r.real < -1e-9 * np.maximum(1.0, np.abs(r))))


def impedance_analysis(model: DriveModel, speed: PIGains, torque: PIGains, *,
                       k_p_range: Sequence[float] = (0.001, 200.0),
                       d_p_range: Sequence[float] = (0.001, 10.0),
                       omega_min: float = 0.1, omega_max: float = 1e4, n_points: int = 200,
                       n_gains: int = 5, outer: Any = None,
                       options: PlantOptions = DEFAULT_OPTIONS) -> ImpedanceResult:
    """Intrinsic, elastomer and closed-loop (PD envelope, optional outer law) impedances."""
    if not (0 < omega_min < omega_max) or n_points < 2:
        raise DataError("impedance grid needs 0 < omega_min < omega_max and n_points >= 2")
    w = np.logspace(math.log10(omega_min), math.log10(omega_max), int(n_points))
    Zi = intrinsic_impedance(model)
    Ze = ecm_impedance(model)
    kp = np.logspace(math.log10(k_p_range[0]), math.log10(k_p_range[1]), n_gains)
    dp = np.logspace(math.log10(d_p_range[0]), math.log10(d_p_range[1]), n_gains)
    mags, grid = [], []
    for a in kp:
        for b in dp:
            Z = closed_loop_impedance(model, speed, torque, PDGains(float(a), float(b)),
                                      options=options)
            ok = _stable_Z(Z)
            grid.append((float(a), float(b), ok))
            if ok:
                mags.append(impedance_magnitude(Z, w))
    if not mags:
        raise DataError("no stable PD gain on the grid; no impedance envelope")
    M = np.array(mags)
    zmin, zmax = M.min(axis=0), M.max(axis=0)
    ratio = zmax / zmin
    big = np.flatnonzero(ratio > math.sqrt(2))
    ctrl = float(w[big[-1]]) if big.size else None
    # rendered-stiffness bound against the elastomer, at the middle damping of the range
    ze = impedance_magnitude(Ze, w)
    d_mid = float(math.sqrt(d_p_range[0] * d_p_range[1]))
    bound, passive = None, None
    band = w <= (ctrl if ctrl is not None else w[-1])
    for a in np.logspace(math.log10(k_p_range[0]), math.log10(k_p_range[1]), 25):
        Z = closed_loop_impedance(model, speed, torque, PDGains(float(a), d_mid),
                                  options=options)
        if _stable_Z(Z) and np.all(impedance_magnitude(Z, w)[band] <= ze[band]):
            bound = float(a)
            passive = bool(passivity_test(Z).passive)
    law = None
    if outer is not None:
        Zo = closed_loop_impedance(model, speed, torque, outer, options=options)
        law = {"magnitude": impedance_magnitude(Zo, w), "stable": _stable_Z(Zo),
               "passivity": passivity_test(Zo).to_dict()}
    return ImpedanceResult(
        omega=w, intrinsic=impedance_magnitude(Zi, w), elastomer=ze,
        output_inertia=model.J_l * w, pd_min=zmin, pd_max=zmax, pd_grid=tuple(grid),
        controllable_up_to_rad_s=ctrl, stiffness_bound_k_p=bound,
        stiffness_bound_passive=passive, elastomer_static_stiffness=model.ecm.static_stiffness,
        passivity_elastomer=passivity_test(Ze).to_dict(),
        passivity_intrinsic=passivity_test(Zi).to_dict(), outer_law=law)
