"""Root-locus data and the settling-time forbidden region (thesis Section 5.3.2, Fig. 5.13).

Compute only (figures are drawn in ``reports/``): :func:`root_locus` returns the closed-loop
poles of ``g L`` for a sweep of the loop-gain multiplier ``g`` as branches ordered by
continuity (:class:`RootLocus`, stored in design.json and drawn by the report as it is);
:func:`forbidden_real_part` the real-part bound of the forbidden area. May import numpy, scipy,
python-control and :mod:`sysid`.

Forbidden region. A closed-loop pole ``p`` contributes ``e^{Re(p) t}`` to the step response;
the 5 % settling time of footnote 6 needs the slowest such term below 5 % at ``t_s``:
``e^{σ t_s} <= 0.05``, i.e. ``σ <= ln(0.05)/t_s = -ln(20)/t_s ≈ -3.0/t_s``. Poles right of that
line (the "light gray area" of Fig. 5.13) make the settling-time spec unreachable unless their
residue is small; the bound is the classical dominant-pole estimate ``t_s ≈ 3/(ζ ω_n)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import control as ct
import numpy as np
from scipy.optimize import linear_sum_assignment

from sysid.errors import DataError
from sysid.serial import Record

__all__ = ["RootLocus", "root_locus", "forbidden_real_part"]


def forbidden_real_part(settling_time_s: float, *, band: float = 0.05) -> float:
    """``σ_max = ln(band)/t_s``: poles with ``Re p > σ_max`` are in the forbidden region."""
    if not (settling_time_s > 0 and 0 < band < 1):
        raise DataError("settling time must be > 0 and band in (0, 1)")
    return math.log(band) / settling_time_s


@dataclass(frozen=True)
class RootLocus(Record):
    """``branches[j][m]`` is the ``j``-th closed-loop pole at gain multiplier ``gains[m]``
    (branches matched by nearest continuation); ``open_loop_poles``/``zeros`` of ``L``; ``dt``
    the sample time of a discrete loop (None: continuous)."""

    gains: tuple[float, ...]
    branches: tuple[tuple[complex, ...], ...]
    open_loop_poles: tuple[complex, ...]
    open_loop_zeros: tuple[complex, ...]
    dt: float | None = None


def root_locus(L: Any, *, gains: Any) -> RootLocus:
    """Closed-loop poles of ``1 + g L = 0`` (eigenvalues of ``A - g B C/(1 + g D)``)."""
    sys = ct.ss(L)
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise DataError("root_locus needs a SISO open loop")
    g = np.asarray(gains, float).reshape(-1)
    if g.size == 0 or np.any(g <= 0):
        raise DataError("gains must be positive")
    A, B, C, D = (np.asarray(x, float) for x in (sys.A, sys.B, sys.C, sys.D))
    rows = []
    prev = None
    for gk in g:
        Acl = A - gk * B @ C / (1.0 + gk * D[0, 0])
        p = np.linalg.eigvals(Acl)
        if prev is not None:
            cost = np.abs(prev[:, None] - p[None, :])
            _, col = linear_sum_assignment(cost)
            p = p[col]
        rows.append(p)
        prev = p
    branches = np.array(rows).T
    return RootLocus(gains=tuple(float(x) for x in g),
                     branches=tuple(tuple(complex(z) for z in b) for b in branches),
                     open_loop_poles=tuple(complex(z) for z in ct.poles(sys)),
                     open_loop_zeros=tuple(complex(z) for z in ct.zeros(sys)),
                     dt=float(sys.dt) if sys.dt not in (None, 0) else None)
