"""Result pieces shared by the bio-inspired studies: decimated time series and numeric claims.

Every simulation result carries a :class:`Series` per plotted signal (decimated to a few hundred
points), the thesis figure it reproduces (``figure``), the integrator and its step, and a list of
:class:`Claim` objects: the figure's statement as a number against a threshold.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from sysid.serial import plain  # the one JSON-plain converter; the bio modules import it here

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
class Series:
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

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "unit": self.unit, "t": plain(list(self.t)),
                "y": plain(list(self.y))}


@dataclass(frozen=True)
class Claim:
    """A figure's statement as a number: ``value`` compared (``relation``) with ``threshold``."""

    claim: str
    value: float
    threshold: float
    relation: str  # "<", ">", "<=", ">="

    def __post_init__(self) -> None:
        if self.relation not in ("<", ">", "<=", ">="):
            raise ValueError(f"Claim relation must be one of <, >, <=, >=; got {self.relation!r}")

    @property
    def holds(self) -> bool:
        v, th = self.value, self.threshold
        if not (math.isfinite(v) and math.isfinite(th)):
            return False
        return {"<": v < th, ">": v > th, "<=": v <= th, ">=": v >= th}[self.relation]

    def to_dict(self) -> dict[str, Any]:
        return {"claim": self.claim, "value": plain(float(self.value)),
                "threshold": plain(float(self.threshold)), "relation": self.relation,
                "holds": self.holds}


@dataclass(frozen=True)
class Integrator:
    """How a simulation was integrated: method name, fixed step (s), controller period (s)."""

    method: str
    step_s: float
    controller_period_s: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"method": self.method, "step_s": self.step_s,
                "controller_period_s": self.controller_period_s}
