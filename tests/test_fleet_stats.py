"""Fleet statistics (jointlab/fleet/stats.py) on constructed fleets with known answers: the
Mahalanobis distance uses each drive's own covariance (a noisy drive is not flagged for its
noise), and EWMA/CUSUM find a step drift and no drift in a stable line (Montgomery 2009,
§9.1–9.2)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from jointlab.fleet.config import Drift, Limit
from jointlab.fleet.stats import control_chart, fleet_spread, limit_reason, outliers
from jointlab.fleet.task import DriveResult
from sysid.identified import IdentifiedArtifact, Selection, StiffnessExperiment
from sysid.results import FitResult, Param


def _drive(name: str, values: dict[str, float], rel_se: dict[str, float]) -> DriveResult:
    params = tuple(Param(k, v, "1", stderr=rel_se[k] * v) for k, v in values.items())
    ident = IdentifiedArtifact({"exp": StiffnessExperiment(
        kind="stiffness", models={"m": FitResult("m", params, cost=0.0, n_samples=1)},
        selected=Selection("m", "test"), torsion="theta_s")})
    return DriveResult(name=name, key="k", status="ok", identified=ident.to_dict())


def _fleet(rng, n=14, spread=0.03):
    return [_drive(f"d{i:02d}", {"a": 1.0 * math.exp(spread * rng.standard_normal()),
                                 "b": 5.0 * math.exp(spread * rng.standard_normal())},
                   {"a": 0.002, "b": 0.002}) for i in range(n)]


def test_noisy_drive_is_not_flagged_but_a_precise_one_is(rng):
    """The same 40 % deviation: flagged when the drive's own σ̂ is 0.2 %, not when it is 15 %
    (B + Σ_i: the deviation is within the drive's own noise)."""
    base = _fleet(rng)
    precise = _drive("precise", {"a": 1.4, "b": 5.0}, {"a": 0.002, "b": 0.002})
    noisy = _drive("noisy", {"a": 1.4, "b": 5.0}, {"a": 0.15, "b": 0.15})
    out = outliers(base + [precise, noisy], 0.999)
    assert "precise" in out.flagged and "noisy" not in out.flagged
    # d² of the precise drive: (ln 1.4)² / (B + σ²), B ≈ 0.03²
    assert out.d2["precise"] == pytest.approx(math.log(1.4) ** 2 / (0.03 ** 2 + 0.002 ** 2),
                                              rel=0.6)
    assert out.threshold == pytest.approx(13.8155, rel=1e-4)  # χ²(2) at 0.999
    assert set(out.flagged) == {"precise"}


def test_spread_is_not_shrunk_by_a_two_sigma_drive(rng):
    x = np.log(np.r_[np.exp(0.03 * rng.standard_normal(11)), 3.0])[:, None]
    own = np.full_like(x, 1e-6)
    centre, between = fleet_spread(x, own)
    assert math.sqrt(between[0]) == pytest.approx(np.std(x[:11, 0], ddof=1), rel=0.05)
    assert abs(centre[0]) < 0.03


def test_ewma_finds_a_step_drift_and_not_a_stable_line(rng):
    stable = 100 + rng.standard_normal(40)
    names = [f"d{i}" for i in range(40)]
    chart = control_chart("p", names, stable, Drift())
    assert chart.alarms == ()
    # the asymptotic EWMA limit L σ √(λ/(2−λ)) (Montgomery eq. 9.24)
    assert chart.upper[-1] - chart.centre == pytest.approx(
        3 * chart.sigma * math.sqrt(0.2 / 1.8), rel=1e-6)
    drifted = np.r_[stable[:20], stable[20:] + 1.5]
    chart = control_chart("p", names, drifted, Drift())
    assert chart.alarms and min(names.index(a) for a in chart.alarms) >= 20
    cusum = control_chart("p", names, drifted, Drift(method="cusum"))
    assert cusum.alarms and min(names.index(a) for a in cusum.alarms) >= 20


def test_outliers_do_not_move_the_drift_statistic(rng):
    values = 100 + rng.standard_normal(20)
    values[5] = 150.0
    names = [f"d{i}" for i in range(20)]
    assert control_chart("p", names, values, Drift()).alarms != ()
    assert control_chart("p", names, values, Drift(), skip=frozenset({"d5"})).alarms == ()


def test_limit_reasons():
    lim = Limit(relative=0.1)
    assert limit_reason("x", 1.05, lim, 1.0) is None
    assert "+20.0 % from the nominal 1" in limit_reason("x", 1.2, lim, 1.0)
    assert "below the minimum" in limit_reason("x", 0.5, Limit(min=1.0), None)
    assert "was not identified" in limit_reason("x", None, Limit(max=1.0), None)
