"""The position loop of the cascade (thesis Section 5.3.3, eq. 5.12, Table 5.8): stability of
the PD over a log grid of its gain ranges, continuous and sampled, and the firmware gains'
verdicts.

Holds :class:`PositionResult`, :func:`evaluate_position`, :func:`position_checks` and
:func:`position_cascade`. May import :mod:`design.drive.plant`,
:mod:`design.drive.multirate`, :mod:`design.drive.specs`, :mod:`design.drive.speccheck` and
:mod:`sysid`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from design.drive.multirate import sampled_cascade
from design.drive.plant import DEFAULT_OPTIONS, PDGains, PIGains, PlantOptions, outer_closed_loop
from design.drive.speccheck import SpecCheck, check_spec
from design.drive.specs import PositionSpec, SpeedSpec, TorqueSpec
from sysid.models import DriveModel
from sysid.serial import Record

__all__ = ["PositionResult", "evaluate_position", "position_checks",
           "position_cascade"]


@dataclass(frozen=True)
class PositionResult(Record):
    """Stability of the PD position loop (eq. 5.12) over a log grid of the Table 5.8 ranges.

    ``stable[a][b]`` is the continuous closed-loop verdict (eigenvalues of the whole cascade)
    at ``k_p[a]``, ``d_p[b]``; ``max_real_part`` the right-most pole there.
    ``stable_discrete[a][b]`` is the verdict of the sampled cascade (speed, torque and position
    at their own rates with their computation delays, :func:`design.drive.multirate.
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

    _derived_keys: ClassVar[frozenset[str]] = frozenset({"loop", "passed"})

    @property
    def passed(self) -> bool:
        return all(s.passed for s in self.specs)

    def to_dict(self) -> dict[str, Any]:
        return {"loop": "position", **super().to_dict(), "passed": self.passed}


def _outer_max_re(model, speed, torque, g: PDGains, options, filters) -> tuple[float, int]:
    W = outer_closed_loop(model, speed, torque, g, options=options, speed_filters=filters[0],
                          torque_filters=filters[1], position_filters=filters[2])
    e = np.linalg.eigvals(W.A)
    return float(np.max(e.real)), int(W.nstates)


def position_checks(model: DriveModel, speed: PIGains, torque: PIGains, gains: PDGains, *,
                    spec: PositionSpec = PositionSpec(), speed_spec: SpeedSpec = SpeedSpec(),
                    torque_spec: TorqueSpec = TorqueSpec(),
                    options: PlantOptions = DEFAULT_OPTIONS) -> list[SpecCheck]:
    """check's rows at the firmware gains ``gains``: continuous stability (the cascade's
    right-most pole), discrete stability (the sampled cascade's monodromy, ρ < 1), and the
    gains within the ranges of ``spec`` (also what ``jointlab tune --loop position`` is
    verified by)."""
    filters = (speed_spec.filters, torque_spec.filters, spec.filters)
    m, _ = _outer_max_re(model, speed, torque, gains, options, filters)
    checks = [check_spec("stable (continuous)", required=True, achieved=bool(m < -1e-9),
                         kind="equal", note=f"right-most pole real part {m:.4g}")]
    c = position_cascade(model, speed, torque, gains, spec, speed_spec, torque_spec, options)
    checks.append(check_spec("stable (discrete)", required=True, achieved=c.stable,
                             kind="equal", note=f"spectral radius {c.spectral_radius:.9g} "
                             f"over {c.period_s:g} s"))
    for name, v, rng_ in (("k_p_in_range", gains.k_p, spec.k_p_range),
                          ("d_p_in_range", gains.d_p, spec.d_p_range)):
        checks.append(check_spec(name, required=tuple(rng_), achieved=v, kind="range",
                                 unit="N·m/rad" if name.startswith("k") else "N·m·s/rad"))
    return checks


def position_cascade(model: DriveModel, speed: PIGains, torque: PIGains, g: PDGains,
                     spec: PositionSpec, speed_spec: SpeedSpec, torque_spec: TorqueSpec,
                     options: PlantOptions = DEFAULT_OPTIONS):
    """The sampled cascade at ``g`` with the three loops' rates, delays and filters."""
    return sampled_cascade(model, speed, torque, g, speed_dt=speed_spec.sample_time_s,
                           torque_dt=torque_spec.sample_time_s,
                           position_dt=spec.sample_time_s,
                           speed_delay=speed_spec.delay_samples,
                           torque_delay=torque_spec.delay_samples,
                           position_delay=spec.delay_samples, load="free",
                           options=options, speed_filters=speed_spec.filters,
                           torque_filters=torque_spec.filters, position_filters=spec.filters)


def evaluate_position(model: DriveModel, speed: PIGains, torque: PIGains, *,
                      spec: PositionSpec = PositionSpec(), gains: PDGains | None = None,
                      options: PlantOptions = DEFAULT_OPTIONS, n: int = 9,
                      source: str = "designed", speed_spec: SpeedSpec = SpeedSpec(),
                      torque_spec: TorqueSpec = TorqueSpec()) -> PositionResult:
    """Stable ``(k_p, d_p)`` over the ranges of ``spec`` (free load): the continuous cascade
    and the sampled one at ``spec.sample_time_s`` with ``spec.delay_samples`` (the speed and
    torque loops at the rates, delays and firmware filters of ``speed_spec``/``torque_spec``,
    the PD's own filters ``spec.filters`` on its output), gated alike."""
    filters = (speed_spec.filters, torque_spec.filters, spec.filters)

    def sampled(g: PDGains):
        return position_cascade(model, speed, torque, g, spec, speed_spec, torque_spec, options)

    kp = np.logspace(math.log10(spec.k_p_range[0]), math.log10(spec.k_p_range[1]), n)
    dp = np.logspace(math.log10(spec.d_p_range[0]), math.log10(spec.d_p_range[1]), n)
    stab, mre, stab_d, rad_d = [], [], [], []
    order = 0
    period = None
    for a in kp:
        row_s, row_m, row_sd, row_r = [], [], [], []
        for b in dp:
            g = PDGains(float(a), float(b))
            m, order = _outer_max_re(model, speed, torque, g, options, filters)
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
        checks += position_checks(model, speed, torque, gains, spec=spec, options=options,
                                  speed_spec=speed_spec, torque_spec=torque_spec)
    return PositionResult(source=source, gains=gains.to_dict() if gains else None,
                          k_p=tuple(float(x) for x in kp), d_p=tuple(float(x) for x in dp),
                          stable=tuple(stab), max_real_part=tuple(mre), order=order,
                          specs=tuple(checks), stable_discrete=tuple(stab_d),
                          spectral_radius_discrete=tuple(rad_d),
                          sample_time_s=float(spec.sample_time_s),
                          delay_samples=int(spec.delay_samples), period_discrete_s=period)
