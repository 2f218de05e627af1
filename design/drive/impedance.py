"""Output impedance of the joint and passivity (thesis Section 5.3.4, eqs. 5.14-5.16).

* intrinsic impedance ``Z_L = J_L s + d_L + ECM(s)/s`` (eq. 5.16, motor at rest);
* the elastomer's own impedance ``ECM(s)/s`` (the black dashed line of Fig. 5.14) and its
  passivity (:func:`design.drive.passivity.passivity_test`);
* the closed-loop output impedance ``Z = -T_L/Omega_L`` (eq. 5.14) of the cascade with the PD law
  (eq. 5.12) over its gain ranges: min/max envelopes over the stable grid points (Fig. 5.14b), or
  with any outer torque law ``K(s)``;
* the rendered-stiffness bound: the largest ``k_p`` whose impedance stays below the elastomer's
  at every grid frequency up to the controllable frequency (above it the output inertia, not the
  controller, sets the impedance) (Vallery et al. 2007, thesis footnote 9), with the passivity
  verdict of the closed-loop impedance at that gain. It is undefined (None) when no scanned
  ``k_p`` meets the criterion, and the result says why: with imposed output motion the torque
  loop runs on the clamped-load plant, and the closed-loop impedance contains the elastomer's
  impedance multiplied by that loop's sensitivity ``S_tau = 1/(1 + C_tau G_tau)``, roughly
  ``Z ~ J_L s + d_L + S_tau ECM(s)/s + T_tau (k_p + d_p s)/s``. By Bode's sensitivity
  integral ``|S_tau| > 1`` on some band around the torque crossover, so for small ``k_p``
  ``|Z|/|Z_e|`` peaks at about ``max |S_tau|`` whatever the PD gains, and larger ``k_p`` only
  move the excess (``stiffness_bound_ratio_*``, ``torque_sensitivity_peak``; docs/design.md);
* the frequency up to which the impedance is controllable: the highest grid frequency where the
  max/min envelope ratio still exceeds 3 dB (above it the gains no longer change ``|Z|``).

May import: control, numpy, :mod:`design.drive.filters`, :mod:`design.drive.passivity`,
:mod:`design.drive.plant`, :mod:`design.drive.responses`, :mod:`sysid.errors`,
:mod:`sysid.models`, :mod:`sysid.serial` and the standard library.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import control as ct
import numpy as np

from design.drive.filters import FirmwareFilter, filter_system
from design.drive.passivity import PassivityResult, passivity_test
from design.drive.plant import (
    DEFAULT_OPTIONS,
    PDGains,
    PIGains,
    PlantOptions,
    closed_loop_impedance,
    intrinsic_impedance,
    outer_closed_loop,
)
from sysid.errors import DataError
from sysid.models import DriveModel
from sysid.serial import Record, plain

__all__ = ["ImpedanceResult", "impedance_analysis", "impedance_magnitude", "ecm_impedance"]


def ecm_impedance(model: DriveModel) -> ct.TransferFunction:
    """``ECM(s)/s``: the elastomer coupling as a one-port (velocity -> torque)."""
    return ct.tf(model.ecm.num, np.polymul(model.ecm.den, [1.0, 0.0]))


def impedance_magnitude(Z: ct.TransferFunction, omega: np.ndarray) -> np.ndarray:
    num, den = np.asarray(Z.num[0][0], float), np.asarray(Z.den[0][0], float)
    s = 1j * np.asarray(omega, float)
    return np.abs(np.polyval(num, s) / np.polyval(den, s))


@dataclass(frozen=True)
class PdGridPoint(Record):
    """One PD gain pair of the envelope grid and whether its closed loop is stable."""

    k_p: float
    d_p: float
    stable: bool


@dataclass(frozen=True)
class ImpedanceResult(Record):
    """Impedance data of Section 5.3.4 (all magnitudes in N·m·s/rad on ``omega`` rad/s)."""

    omega: tuple[float, ...]
    intrinsic: tuple[float, ...]
    elastomer: tuple[float, ...]
    output_inertia: tuple[float, ...]
    pd_min: tuple[float, ...]
    pd_max: tuple[float, ...]
    pd_grid: tuple[PdGridPoint, ...]
    controllable_up_to_rad_s: float | None
    stiffness_bound_k_p: float | None
    stiffness_bound_passive: bool | None
    elastomer_static_stiffness: float
    passivity_elastomer: PassivityResult
    passivity_intrinsic: PassivityResult
    outer_law: Mapping[str, Any] | None
    stiffness_bound_ratio_smallest_k_p: float | None = None
    stiffness_bound_ratio_omega_rad_s: float | None = None
    stiffness_bound_best_ratio: float | None = None
    stiffness_bound_best_k_p: float | None = None
    torque_sensitivity_peak: Mapping[str, float] | None = None
    stiffness_bound_note: str = ""


def _closed_loop_passivity(model: DriveModel, speed: PIGains, torque: PIGains, outer: Any,
                           options: PlantOptions, filters: dict[str, tuple]):
    """Passivity of the closed-loop impedance from its admittance ``Y = -Omega_L/T_L``, the
    state space of the closed loop (its TF has coefficients spanning 1..1e17, whose
    cancellation once made false negative bands of Re Z)."""
    W = outer_closed_loop(model, speed, torque, outer, options=options, **filters)
    i, j = W.input_labels.index("tau_l"), W.output_labels.index("omega_l")
    Y = ct.ss(W.A, W.B[:, i:i + 1], -W.C[[j]], -W.D[[j], i:i + 1])
    return passivity_test(Y, admittance=True)


def _floats(x: Any) -> tuple[float, ...]:
    return tuple(float(v) for v in np.asarray(x, float).reshape(-1))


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
                       options: PlantOptions = DEFAULT_OPTIONS,
                       speed_filters: tuple[FirmwareFilter, ...] = (),
                       torque_filters: tuple[FirmwareFilter, ...] = (),
                       position_filters: tuple[FirmwareFilter, ...] = ()) -> ImpedanceResult:
    """Intrinsic, elastomer and closed-loop (PD envelope, optional outer law) impedances; the
    loops closed with their firmware filters (``speed_filters``, ``torque_filters``; the PD's
    ``position_filters``, not the optional outer law's)."""
    filters = {"speed_filters": tuple(speed_filters), "torque_filters": tuple(torque_filters)}
    # the PD's own filters (an outer law brings its own dynamics)
    pd_filters = {**filters, "position_filters": tuple(position_filters)}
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
                                      options=options, **pd_filters)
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
    worst: list[tuple[float, float, float]] = []      # (k_p, max ratio in band, where)
    for a in np.logspace(math.log10(k_p_range[0]), math.log10(k_p_range[1]), 25):
        Z = closed_loop_impedance(model, speed, torque, PDGains(float(a), d_mid),
                                  options=options, **pd_filters)
        if not _stable_Z(Z):
            continue
        ratio = impedance_magnitude(Z, w)[band] / ze[band]
        j = int(np.argmax(ratio))
        worst.append((float(a), float(ratio[j]), float(w[band][j])))
        if ratio[j] <= 1.0:
            bound = float(a)
            passive = bool(_closed_loop_passivity(model, speed, torque,
                                                  PDGains(float(a), d_mid), options,
                                                  pd_filters).passive)
    sens = _torque_sensitivity_peak(model, speed, torque, options, omega_min, omega_max,
                                    filters)
    note = ""
    if bound is None and worst:
        note = (f"no k_p in [{k_p_range[0]:g}, {k_p_range[1]:g}] N·m/rad (d_p = {d_mid:.3g}) "
                f"keeps |Z| <= |ECM/s| up to {w[band][-1]:.4g} rad/s: at the smallest k_p "
                f"|Z|/|ECM/s| peaks at {worst[0][1]:.3g} ({worst[0][2]:.3g} rad/s), the "
                f"clamped torque loop's sensitivity peak max|S_tau| = {sens['value']:.3g} "
                f"at {sens['omega_rad_s']:.3g} rad/s amplifying the elastomer impedance; the "
                f"best k_p ({min(worst, key=lambda x: x[1])[0]:.3g}) still reaches "
                f"{min(x[1] for x in worst):.3g}")
    best = min(worst, key=lambda x: x[1]) if worst else None
    law = None
    if outer is not None:
        Zo = closed_loop_impedance(model, speed, torque, outer, options=options, **filters)
        law = {"magnitude": impedance_magnitude(Zo, w), "stable": _stable_Z(Zo),
               "passivity": _closed_loop_passivity(model, speed, torque, outer,
                                                   options, filters).to_dict()}
    return ImpedanceResult(
        omega=_floats(w), intrinsic=_floats(impedance_magnitude(Zi, w)), elastomer=_floats(ze),
        output_inertia=_floats(model.J_l * w), pd_min=_floats(zmin), pd_max=_floats(zmax),
        pd_grid=tuple(PdGridPoint(k_p=float(a), d_p=float(b), stable=bool(c))
                      for a, b, c in grid),
        controllable_up_to_rad_s=ctrl, stiffness_bound_k_p=bound,
        stiffness_bound_passive=passive, elastomer_static_stiffness=model.ecm.static_stiffness,
        passivity_elastomer=passivity_test(Ze),
        passivity_intrinsic=passivity_test(Zi), outer_law=plain(law),
        stiffness_bound_ratio_smallest_k_p=worst[0][1] if worst else None,
        stiffness_bound_ratio_omega_rad_s=worst[0][2] if worst else None,
        stiffness_bound_best_ratio=best[1] if best else None,
        stiffness_bound_best_k_p=best[0] if best else None,
        torque_sensitivity_peak=sens, stiffness_bound_note=note)


def _torque_sensitivity_peak(model: DriveModel, speed: PIGains, torque: PIGains,
                             options: PlantOptions, omega_min: float, omega_max: float,
                             filters: dict[str, tuple]) -> dict[str, float]:
    """``max |S_tau(j omega)|`` of the clamped-load torque loop ``L = C_tau G_tau`` (the PI
    and the loops' filters) on a dense log grid (40 points per decade, refined by a parabola
    through the peak's neighbours in log omega), with its frequency."""
    from design.drive.plant import torque_plant
    from design.drive.responses import freqresp

    n = int(40 * math.log10(omega_max / omega_min)) + 2
    w = np.logspace(math.log10(omega_min), math.log10(omega_max), n)
    G = torque_plant(model, speed, load="clamped", options=options,
                     speed_filters=filters["speed_filters"])
    if filters["torque_filters"]:
        G = ct.series(filter_system(filters["torque_filters"]), G)
    S = np.abs(1.0 / (1.0 + (torque.k + torque.i / (1j * w)) * freqresp(G, w)))
    j = int(np.argmax(S))
    om, val = float(w[j]), float(S[j])
    if 0 < j < n - 1:
        y0, y1, y2 = S[j - 1], S[j], S[j + 1]
        den = y0 - 2 * y1 + y2
        if den < 0:
            d = 0.5 * (y0 - y2) / den                  # vertex offset in grid steps
            step = math.log(w[j + 1] / w[j])
            om = float(w[j] * math.exp(d * step))
            val = float(y1 - 0.25 * (y0 - y2) * d)
    return {"value": val, "omega_rad_s": om}
