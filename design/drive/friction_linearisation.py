"""The design's linear view of the selected friction model, at a stated operating point.

Holds :class:`FrictionLine` (one direction: slope and offset torque of the tangent at the
operating speed) and :class:`FrictionLinearisation` (the model, its parameters, the operating
speed with the reason it was chosen, and the line per direction), made by :func:`linearise`.
The design's feed-forward ``S_v,ff = F_vd·ω + F_vs·sign(ω)`` of Section 5.3.1 is linear in
these two coefficients; for a model that is not eq. (5.9) (Stribeck, direction-dependent) the
tangent at the operating speed gives them: ``F_vd,ff = slope`` and ``F_vs,ff = offset``, so the
feed-forward equals the model's torque (and its slope) at that speed. The same slope is the
viscous term of a plant that keeps the friction (``PlantOptions.friction_compensated=False``).

Thesis: S. Annunziata, "Bio-inspired control concepts for elastic rotatory joint drives", PhD
thesis, Bielefeld University, 2013 (eq. 5.9, Section 5.3.1, Fig. 5.12).

May import: the standard library, numpy, :mod:`sysid.serial`. Nothing else (the friction
models are duck-typed: ``kind``, ``torque``, ``slope``, ``to_dict``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sysid.serial import Record

__all__ = ["FrictionLine", "FrictionLinearisation", "linearise"]


@dataclass(frozen=True)
class FrictionLine(Record):
    """The tangent of the friction torque at one operating speed ``omega`` (rad/s, signed):
    ``tau(w) ≈ offset + slope·w`` near ``omega``; ``torque`` = tau(omega)."""

    omega: float
    torque: float
    slope: float
    offset: float


@dataclass(frozen=True)
class FrictionLinearisation(Record):
    """The selected friction model linearised at ``omega_op`` (rad/s, motor side).

    ``model`` is the friction model's kind (``viscous``, ``coulomb_viscous``,
    ``coulomb_viscous_asym``, ``stribeck``), ``params`` its parameters as the design used them,
    ``reason`` why ``omega_op`` was chosen. ``positive`` is the tangent at ``+omega_op``;
    ``negative`` the tangent at ``-omega_op`` for a direction-dependent model, None when the
    model is odd (``tau(-w) = -tau(w)``: the negative line mirrors the positive one).
    """

    model: str
    params: dict[str, float]
    omega_op: float
    reason: str
    positive: FrictionLine
    negative: FrictionLine | None = None

    def lines(self) -> tuple[FrictionLine, ...]:
        """Both directions (the mirror of ``positive`` for an odd model)."""
        neg = self.negative or FrictionLine(omega=-self.positive.omega,
                                            torque=-self.positive.torque,
                                            slope=self.positive.slope,
                                            offset=-self.positive.offset)
        return (self.positive, neg)


def _line(friction, omega: float) -> FrictionLine:
    torque = float(np.asarray(friction.torque(omega)))
    slope = float(friction.slope(omega))   # the model's own analytic dτ/dω
    return FrictionLine(omega=float(omega), torque=torque, slope=slope,
                        offset=torque - slope * float(omega))


def linearise(friction, *, omega_op: float, reason: str) -> FrictionLinearisation:
    """The tangent lines of ``friction`` at ``±omega_op`` (``omega_op`` > 0, rad/s)."""
    if not (math.isfinite(omega_op) and omega_op > 0):
        raise ValueError(f"omega_op must be a finite speed > 0, got {omega_op!r}")
    pos, neg = _line(friction, omega_op), _line(friction, -omega_op)
    odd = math.isclose(neg.torque, -pos.torque, rel_tol=1e-12, abs_tol=0.0) and \
        math.isclose(neg.slope, pos.slope, rel_tol=1e-12, abs_tol=0.0)
    params = {k: float(v) for k, v in friction.to_dict().items() if k != "type"}
    return FrictionLinearisation(model=friction.kind, params=params,
                                 omega_op=float(omega_op), reason=reason, positive=pos,
                                 negative=None if odd else neg)

