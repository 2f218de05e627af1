"""Result pieces shared by the bio-inspired studies: decimated time series, numeric claims,
the integrator record and the one fixed-step RK4 step of the lever simulations.

Every simulation result carries a :class:`Series` per plotted signal (decimated to a few hundred
points), the thesis figure it reproduces (``figure``), the integrator and its step, and a list of
:class:`Claim` objects: the figure's statement as a number against a threshold; a thesis result
this model does not reproduce is a :class:`NotReproduced` (the claim and the reason).

May import: numpy, :mod:`sysid.serial`. Every other module of :mod:`design.bio` imports it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from sysid.serial import Record

#: Points kept per time series in the JSON artifacts.
MAX_POINTS = 400


def decimate(t: np.ndarray, y: np.ndarray, *, max_points: int = MAX_POINTS
             ) -> tuple[np.ndarray, np.ndarray]:
    """Keep every k-th sample (k chosen so that at most ``max_points`` remain; the last sample
    is always kept). Plain striding, not filtering: the points are exact simulation samples."""
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    n = t.size
    if n <= max_points:
        return t, y
    k = int(math.ceil(n / (max_points - 1)))
    idx = np.unique(np.append(np.arange(0, n, k), n - 1))
    return t[idx], y[idx]


@dataclass(frozen=True)
class Series(Record):
    """One plotted signal: ``name``, ``unit``, decimated ``t`` and ``y``."""

    name: str
    unit: str
    t: tuple[float, ...]
    y: tuple[float, ...]

    @classmethod
    def of(cls, name: str, unit: str, t, y, *, max_points: int = MAX_POINTS) -> Series:
        td, yd = decimate(t, y, max_points=max_points)
        return cls(name=name, unit=unit, t=tuple(float(v) for v in td),
                   y=tuple(float(v) for v in yd))


def by_name(series: tuple[Series, ...]) -> dict[str, Series]:
    """The series of a run by their names."""
    return {s.name: s for s in series}


Relation = Literal["<", ">", "<=", ">="]


@dataclass(frozen=True)
class Claim(Record):
    """A figure's statement as a number: ``value`` compared (``relation``) with ``threshold``.

    ``holds`` is written into the JSON as a derived key (read-only, recomputed on reading)."""

    claim: str
    value: float
    threshold: float
    relation: Relation

    _derived_keys = frozenset({"holds"})

    def __post_init__(self) -> None:
        if self.relation not in ("<", ">", "<=", ">="):
            raise ValueError(f"Claim relation must be one of <, >, <=, >=; got {self.relation!r}")
        object.__setattr__(self, "value", float(self.value))
        object.__setattr__(self, "threshold", float(self.threshold))

    @property
    def holds(self) -> bool:
        v, th = self.value, self.threshold
        if not (math.isfinite(v) and math.isfinite(th)):
            return False
        return {"<": v < th, ">": v > th, "<=": v <= th, ">=": v >= th}[self.relation]

    def to_dict(self) -> dict[str, Any]:
        return {**super().to_dict(), "holds": self.holds}


@dataclass(frozen=True)
class NotReproduced(Record):
    """A thesis result this model does not reproduce: the claim (with its number) and why."""

    claim: Claim
    reason: str


@dataclass(frozen=True)
class Integrator(Record):
    """How a simulation was integrated: method name, fixed step (s), controller period (s)."""

    method: str
    step_s: float
    controller_period_s: float | None = None


def rk4_step(rhs: Callable[[float, float, float], tuple[float, float]], t: float, x: float,
             v: float, h: float) -> tuple[float, float]:
    """One classical RK4 step of the lever ``(α, ω)' = rhs(t, α, ω)`` with step ``h``."""
    k1 = rhs(t, x, v)
    k2 = rhs(t + 0.5 * h, x + 0.5 * h * k1[0], v + 0.5 * h * k1[1])
    k3 = rhs(t + 0.5 * h, x + 0.5 * h * k2[0], v + 0.5 * h * k2[1])
    k4 = rhs(t + h, x + h * k3[0], v + h * k3[1])
    return (x + h / 6.0 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]),
            v + h / 6.0 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]))
