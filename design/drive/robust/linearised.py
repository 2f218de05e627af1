"""The linearised (delta-method) interval of each verdict number.

``f(theta) ≈ f(theta_0) + g'(theta - theta_0)``, ``Var f ≈ g' Σ g`` with ``g`` the central-
difference sensitivities at the nominal drive (relative step ``rel_step``) and ``Σ`` the
parameters' covariance (:meth:`UncertainModel.covariance`: the fits' covariances, ``width²/12``
for the intervals). Valid while ``f`` is close to linear over the spread of the parameters
and differentiable at the nominal point (no switch of the crossing that defines a margin); the
report compares it with the Monte Carlo quantiles, which need neither.

May import: numpy, scipy, :mod:`design.drive.robust.loops`,
:mod:`design.drive.robust.uncertainty` and the standard library.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy.stats import norm

from design.drive.robust.loops import LoopSetup, evaluate
from design.drive.robust.uncertainty import UncertainModel


@dataclass(frozen=True)
class LinearisedResult:
    """Per verdict key: ``nominal``, ``sensitivity`` (per parameter, d f / d theta) and
    ``stderr``; ``names`` the parameters of the sensitivities."""

    names: tuple[str, ...]
    nominal: Mapping[str, float]
    sensitivity: Mapping[str, np.ndarray]
    stderr: Mapping[str, float]

    def interval(self, key: str, confidence: float) -> tuple[float, float]:
        """Two-sided ``confidence`` interval ``nominal ± z sd``."""
        z = float(norm.ppf(0.5 + confidence / 2))
        return self.nominal[key] - z * self.stderr[key], self.nominal[key] + z * self.stderr[key]

    def bound(self, key: str, confidence: float, kind: str) -> float:
        """One-sided bound: ``nominal - z sd`` for a minimum spec, ``+ z sd`` for a maximum."""
        z = float(norm.ppf(confidence))
        s = -1.0 if kind == "min" else 1.0
        return self.nominal[key] + s * z * self.stderr[key]


def delta_method(model: UncertainModel, setup: LoopSetup, *,
                 rel_step: float = 1e-4) -> LinearisedResult:
    """Sensitivities by central differences (all ``2p + 1`` drives in one batch)."""
    theta0 = model.nominal_values
    varying = [j for j, p in enumerate(model.parameters) if p.distribution != "fixed"]
    rows = [theta0]
    for j in varying:
        for s in (1.0, -1.0):
            th = theta0.copy()
            th[j] *= 1.0 + s * rel_step
            rows.append(th)
    out = evaluate(model.models(np.array(rows)), setup)
    cov = model.covariance()
    nominal, sens, sd = {}, {}, {}
    for key, v in out.items():
        v = np.asarray(v, float)
        g = np.zeros(len(theta0))
        with np.errstate(invalid="ignore"):   # inf - inf (no crossing): NaN sensitivity
            for c, j in enumerate(varying):
                g[j] = (v[1 + 2 * c] - v[2 + 2 * c]) / (2 * rel_step * theta0[j])
        nominal[key] = float(v[0])
        sens[key] = g
        sd[key] = float(np.sqrt(max(g @ cov @ g, 0.0))) if np.all(np.isfinite(g)) else np.nan
    return LinearisedResult(model.names, nominal, sens, sd)
