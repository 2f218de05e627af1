"""Fleet statistics: the drive table, acceptance, Mahalanobis outliers and drift (docs/fleet.md).

Outliers. A drive's estimate is its true parameter plus its own identification error, so its
deviation from the fleet centre ``r_i = ln θ_i − m`` has covariance ``B + Σ_i``: the
between-drive spread ``B`` plus the drive's own covariance ``Σ_i`` (from its fits, in
log-parameters). The centre ``m`` and the diagonal ``B`` start from the median and
(1.4826·MAD)² less the median own variance and are re-estimated from the drives within 4σ, per
parameter, by the Paule–Mandel random-effects estimator (:func:`fleet_spread`). The distance
``d_i² = r_iᵀ (B + Σ_i)⁻¹ r_i`` is χ²(p) for a drive of the fleet; above the ``quantile`` it is
flagged. A noisy drive has a large Σ_i and is not flagged for its noise; a precise drive far
from the others is.

Drift. The control charts take each parameter in serial (or date) order. EWMA: ``z_t = λ x_t +
(1 − λ) z_{t−1}`` from the centre, limits ``m ± L σ √(λ/(2−λ)(1−(1−λ)^{2t}))`` (Montgomery,
*Introduction to Statistical Quality Control*, 2009, §9.2); tabular CUSUM: ``C± = max(0, C± ±
(x − m)/σ − k)``, signalled at ``h``. ``m`` and σ are the median and 1.4826·MAD of the first
half of the drives in production order (phase I), outliers left out.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.special import chdtri

from jointlab.fleet.config import Drift, Fleet, Limit
from jointlab.fleet.task import DriveResult
from sysid.identified import IdentifiedArtifact

MAD_SCALE = 1.4826
#: re-estimations of the fleet centre and spread from the drives within REJECT_SIGMA
REWEIGHT_STEPS = 3
REJECT_SIGMA = 4.0


@dataclass(frozen=True)
class ParamValue:
    value: float
    stderr: float | None
    unit: str


def drive_params(identified: Mapping) -> dict[str, ParamValue]:
    """``experiment.param`` -> value of the selected model of every experiment
    (``identified``: one drive's identified.json content)."""
    out = {}
    for exp, entry in IdentifiedArtifact.from_dict(identified).items():
        for p in entry.selected_fit.params:
            out[f"{exp}.{p.name}"] = ParamValue(p.value, p.stderr, p.unit)
    return out


def drive_covariance(identified: Mapping, names: Sequence[str]) -> np.ndarray:
    """Covariance of the log-parameters ``names`` of one drive (block diagonal over the
    experiments; a fit's own covariance when it is consistent with its standard errors)."""
    n = len(names)
    cov = np.zeros((n, n))
    index = {name: i for i, name in enumerate(names)}
    for exp, entry in IdentifiedArtifact.from_dict(identified).items():
        fit = entry.selected_fit
        pnames = [p.name for p in fit.params]
        values = np.array([p.value for p in fit.params], float)
        se = np.array([np.nan if p.stderr is None else p.stderr for p in fit.params], float)
        full = fit.covariance
        c = np.diag(se ** 2)
        if full is not None:
            arr = np.array(full, float)
            if arr.shape == (len(pnames), len(pnames)) and np.allclose(
                    np.sqrt(np.abs(np.diag(arr))), se, rtol=1e-3, equal_nan=True):
                c = arr
        c = c / np.outer(values, values)  # delta method: var(ln θ) = var(θ)/θ²
        for a, pa in enumerate(pnames):
            for b, pb in enumerate(pnames):
                ia, ib = index.get(f"{exp}.{pa}"), index.get(f"{exp}.{pb}")
                if ia is not None and ib is not None:
                    cov[ia, ib] = c[a, b]
    return cov


@dataclass(frozen=True)
class Outliers:
    names: tuple[str, ...]
    centre: dict[str, float]
    between_sd: dict[str, float]
    d2: dict[str, float]
    threshold: float
    flagged: tuple[str, ...]

    def to_dict(self) -> dict:
        return {"parameters": list(self.names), "centre": self.centre,
                "between_drive_sd_log": self.between_sd, "d2": self.d2,
                "threshold_d2": self.threshold, "flagged": list(self.flagged),
                "method": "Mahalanobis distance of ln θ against the fleet median with "
                          "covariance B + Σ_i (between-drive spread + the drive's own)"}


def outliers(results: Sequence[DriveResult], quantile: float,
             params: Sequence[str] = ()) -> Outliers | None:
    """Mahalanobis outlier flags of the identified drives (None with fewer than 4).

    ``params`` restricts the parameters (default: every parameter with a standard error in
    every identified drive); the centre and spread are :func:`fleet_spread`'s: the MAD
    alone wastes most of the information of a fleet of a dozen drives and flags good ones.
    """
    ok = [r for r in results if r.status == "ok"]
    if len(ok) < 4:
        return None
    values = {r.name: drive_params(r.identified) for r in ok}
    common = set.intersection(*(set(p) for p in values.values()))
    wanted = set(params) if params else common
    names = tuple(sorted(n for n in common & wanted if all(
        values[d][n].stderr is not None and values[d][n].value > 0 for d in values)))
    if not names:
        return None
    x = np.array([[math.log(values[r.name][n].value) for n in names] for r in ok])
    covs = [drive_covariance(r.identified, names) for r in ok]
    own = np.array([np.diag(c) for c in covs])
    threshold = float(chdtri(len(names), 1.0 - quantile))  # the χ²(p) quantile
    centre, between = fleet_spread(x, own)
    d2 = np.array([_d2(xi - centre, between, ci) for xi, ci in zip(x, covs, strict=True)])
    flagged = tuple(r.name for r, v in zip(ok, d2, strict=True) if v > threshold)
    return Outliers(names=names, centre=dict(zip(names, map(float, np.exp(centre)),
                                                  strict=True)),
                    between_sd=dict(zip(names, map(float, np.sqrt(between)), strict=True)),
                    d2={r.name: float(v) for r, v in zip(ok, d2, strict=True)},
                    threshold=threshold, flagged=flagged)


def fleet_spread(x: np.ndarray, own: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centre and between-drive variance of each column of ``x`` (drives × parameters) whose
    own estimation variances are ``own``: start from the median and (1.4826·MAD)², then
    re-estimate from the drives within :data:`REJECT_SIGMA` of the centre, per parameter (a
    drive faulty in friction still counts for the elastomer's spread; a good drive two σ out
    still counts, so the spread of a dozen drives is not shrunk by rejecting it)."""
    centre = np.median(x, axis=0)
    var = (MAD_SCALE * np.median(np.abs(x - centre), axis=0)) ** 2
    between = np.maximum(var - np.median(own, axis=0), 0.0)
    for _ in range(REWEIGHT_STEPS):
        keep = np.abs(x - centre) <= REJECT_SIGMA * np.sqrt(between + own)
        for j in range(x.shape[1]):
            k = keep[:, j]
            if k.sum() >= 3:
                between[j], centre[j] = paule_mandel(x[k, j], own[k, j])
    return centre, between


def paule_mandel(x: np.ndarray, s2: np.ndarray) -> tuple[float, float]:
    """Between-unit variance B and weighted mean of estimates ``x`` with own variances ``s2``:
    the B at which ``Σ wᵢ (xᵢ − x̄_w)² = n − 1``, ``wᵢ = 1/(B + s2ᵢ)`` (Paule and Mandel,
    J. Res. NBS 87, 1982; the random-effects estimator of meta-analysis). Unlike
    var(x) − mean(s2), one drive with a large own variance gets a small weight instead of
    cancelling the spread of the others."""
    def q(b: float) -> tuple[float, float]:
        w = 1.0 / (b + s2)
        mu = float((w * x).sum() / w.sum())
        return float((w * (x - mu) ** 2).sum()) - (x.size - 1), mu

    q0, mu = q(0.0)
    if q0 <= 0 or not np.all(s2 > 0):
        return (0.0, mu) if q0 <= 0 else (float(np.var(x, ddof=1)), float(np.mean(x)))
    lo, hi = 0.0, float(np.var(x) * x.size + s2.max())
    for _ in range(100):  # Q(B) decreases monotonically in B
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if q(mid)[0] > 0 else (lo, mid)
    b = 0.5 * (lo + hi)
    return b, q(b)[1]


def _d2(resid: np.ndarray, between: np.ndarray, own: np.ndarray) -> float:
    total = np.diag(between) + own
    return float(resid @ np.linalg.lstsq(total, resid, rcond=1e-12)[0])


@dataclass(frozen=True)
class Chart:
    """One control chart: a parameter over the drives in production order."""

    param: str
    drives: tuple[str, ...]
    values: tuple[float, ...]
    centre: float
    sigma: float
    statistic: tuple[float, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    alarms: tuple[str, ...]
    method: str
    #: drives drawn but not counted (the outliers)
    skipped: tuple[str, ...] = ()

    def to_dict(self) -> dict:
        return {"param": self.param, "drives": list(self.drives), "values": list(self.values),
                "centre": self.centre, "sigma": self.sigma, "statistic": list(self.statistic),
                "lower": list(self.lower), "upper": list(self.upper),
                "alarms": list(self.alarms), "method": self.method,
                "skipped": list(self.skipped)}


def control_chart(param: str, drives: Sequence[str], values: Sequence[float],
                  drift: Drift, *, skip: frozenset[str] = frozenset()) -> Chart | None:
    """The drift chart of one parameter; drives in ``skip`` (the outliers, already flagged
    one by one) are drawn but do not move the statistic: one bad drive is not a drift."""
    x = np.asarray(values, float)
    use = np.array([d not in skip for d in drives], bool)
    if use.sum() < 4:
        return None
    # phase I: the centre and σ come from the first half of the line (at least 4 drives), so
    # that a shift in the second half is measured against where the line started
    base = x[use][:max(4, int(use.sum()) // 2)]
    centre = float(np.median(base))
    sigma = (float(MAD_SCALE * np.median(np.abs(base - centre))) or float(np.std(x[use]))
             or 1.0)
    if drift.method == "ewma":
        lam, z = drift.lam, centre
        stat, lo, hi = [], [], []
        t = 0
        for v, u in zip(x, use, strict=True):
            if u:
                t += 1
                z = lam * v + (1 - lam) * z
            w = drift.L * sigma * math.sqrt(lam / (2 - lam) * (1 - (1 - lam) ** (2 * t)))
            stat.append(z)
            lo.append(centre - w)
            hi.append(centre + w)
        alarms = [d for d, s, a, b, u in zip(drives, stat, lo, hi, use, strict=True)
                  if u and not a <= s <= b]
        method = f"EWMA λ = {lam:g}, L = {drift.L:g}"
    else:
        cp = cm = 0.0
        stat, lo, hi, alarms = [], [], [], []
        for d, v, used in zip(drives, x, use, strict=True):
            if used:
                u = (v - centre) / sigma
                cp, cm = max(0.0, cp + u - drift.k), max(0.0, cm - u - drift.k)
                if cp > drift.h or cm > drift.h:
                    alarms.append(d)
            stat.append(cp if cp >= cm else -cm)
            lo.append(-drift.h)
            hi.append(drift.h)
        method = f"tabular CUSUM k = {drift.k:g}σ, h = {drift.h:g}σ"
    return Chart(param=param, drives=tuple(drives), values=tuple(map(float, x)), centre=centre,
                 sigma=sigma, statistic=tuple(map(float, stat)), lower=tuple(map(float, lo)),
                 upper=tuple(map(float, hi)), alarms=tuple(alarms), method=method,
                 skipped=tuple(d for d in drives if d in skip))


def nominal_values(results: Sequence[DriveResult]) -> dict[str, float]:
    """The fleet's nominal value of each parameter: the median over the identified drives."""
    values: dict[str, list[float]] = {}
    for r in results:
        if r.status == "ok":
            for name, p in drive_params(r.identified).items():
                values.setdefault(name, []).append(p.value)
    return {k: float(np.median(v)) for k, v in values.items()}


def limit_reason(label: str, value: float | None, limit: Limit, nominal: float | None,
                 unit: str = "") -> str | None:
    """Why ``value`` violates ``limit`` (None: it passes)."""
    if value is None or not math.isfinite(value):
        return f"{label} was not identified"
    u = f" {unit}" if unit and unit != "1" else ""
    if limit.min is not None and value < limit.min:
        return f"{label} = {value:.4g}{u} below the minimum {limit.min:.4g}{u}"
    if limit.max is not None and value > limit.max:
        return f"{label} = {value:.4g}{u} above the maximum {limit.max:.4g}{u}"
    if limit.relative is not None:
        nom = limit.nominal if limit.nominal is not None else nominal
        if nom is not None and nom != 0:
            dev = value / nom - 1.0
            if abs(dev) > limit.relative:
                return (f"{label} = {value:.4g}{u} is {100 * dev:+.1f} % from the nominal "
                        f"{nom:.4g}{u} (limit ±{100 * limit.relative:g} %)")
    return None


def acceptance(result: DriveResult, fleet: Fleet, nominal: Mapping[str, float]) -> list[str]:
    """The reasons a drive fails acceptance (empty: it passes)."""
    if result.status != "ok":
        return [f"error: {result.error}"]
    reasons = []
    params = drive_params(result.identified)
    for name, limit in fleet.param_limits.items():
        p = params.get(name)
        reason = limit_reason(name, p.value if p else None, limit, nominal.get(name),
                              p.unit if p else "")
        if reason:
            reasons.append(reason)
    rows = {f"{r['loop']}.{r['name']}": r for r in result.checks.get("checks", [])}
    wanted = (rows if fleet.specs == "all" else () if fleet.specs == "none" else fleet.specs)
    for name in wanted:
        row = rows.get(name)
        if row is None:
            reasons.append(f"spec {name} was not checked")
        elif not row["pass"]:
            reasons.append(f"spec {name} failed: achieved {_fmt(row['achieved'])} "
                           f"{row['unit']}, required {row['kind']} {_fmt(row['required'])}")
    for name, limit in fleet.check_limits.items():
        row = rows.get(name)
        achieved = row["achieved"] if row else None
        value = float(achieved) if isinstance(achieved, int | float) else None
        reason = limit_reason(f"check {name}", value, limit, None, row["unit"] if row else "")
        if reason:
            reasons.append(reason)
    return reasons


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)
