"""Motor-side friction from constant-speed steps (Section 5.2.2, eqs. (5.6)–(5.9), Table 5.6).

The Rigid Body Dynamics (RBD) method: the drive runs a piecewise-constant speed reference (steps of
2.5 s from −30 to 30 rad/s in the thesis, Fig. 5.6(a)). On the settled part of each step
ϑ̈_M ≈ 0, so eq. (5.6) gives τ_M ≈ τ_DF (5.7): every plateau yields one point (ω̄, τ̄) of the
friction characteristic (the star markers of Fig. 5.6(b)), and the friction models are fitted to
these points.

Pipeline
--------
1. :func:`detect_plateaus` (or :func:`plateaus_from_table` for precomputed maps) gives a
   :class:`PlateauTable`: per plateau the start/end time, mean speed and torque, and their standard
   errors from batch means (honest under autocorrelated noise).
2. :class:`FrictionFit` fits the models by weighted least squares on the plateau means with robust
   iteratively reweighted least squares (the thesis's "iterative least squares"), and selects one
   by an information criterion and the residual structure.

Models (parameter names from docs/interface.md; ω is the motor speed):

* ``viscous`` (5.8):               τ = F_vl·ω
* ``coulomb_viscous`` (5.9):       τ = F_vd·ω + F_vs·sgn(ω)
* ``coulomb_viscous_asym``:        τ = F_vd_pos·ω + F_vs_pos  (ω > 0),
                                   τ = F_vd_neg·ω − F_vs_neg  (ω < 0);
  the direction-independent offset is (F_vs_pos − F_vs_neg)/2 and the mean Coulomb level
  (F_vs_pos + F_vs_neg)/2; both are reported in ``extra["derived"]``.
* ``stribeck``:                    τ = F_vd·ω + sgn(ω)·(F_vs + (F_s − F_vs)·exp(−(ω/ω_s)²))
  with F_vs the Coulomb level, F_s the breakaway (static) level and ω_s the Stribeck speed
  (Gaussian shape, exponent 2 fixed).

See ``docs/identification_friction_stiffness.md`` for the rules, estimators and results.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import optimize, stats

from sysid.data import Log
from sysid.errors import DataError, NotFittedError, SolverError, UnitError
from sysid.results import FitResult, Param, covariance_from_jacobian, fit_percent, identifiability
from sysid.serial import plain as _plain
from sysid.units import hint_problem, scale_to_si

MODELS = ("viscous", "coulomb_viscous", "coulomb_viscous_asym", "stribeck")
CRITERIA = ("bic", "aic", "aicc")
#: Huber tuning constant (95 % efficiency at the normal distribution)
HUBER_C = 1.345
#: p value of the one-sided Wald–Wolfowitz runs test below which residuals count as structured
RUNS_ALPHA = 0.05


# --------------------------------------------------------------------------------------------
# plateau table


@dataclass(frozen=True)
class PlateauTable:
    """Constant-speed plateaus: one point (ω̄, τ̄) of the friction characteristic each.

    All per-plateau fields are tuples of equal length. ``t_start``/``t_end`` are the times of the
    first and last *kept* sample (after the settling part was discarded); they are None for
    plateaus read from a precomputed table. ``omega_se``/``tau_se`` are standard errors of the
    means (None when the source has no spread information). ``n_samples`` counts kept samples.
    ``rule`` states how the plateaus were found, ``dropped`` lists the segments that were
    discarded and why. Speeds in rad/s (m/s for ``motion = "linear"``), torques in N·m (N).
    """

    t_start: tuple[float | None, ...]
    t_end: tuple[float | None, ...]
    omega: tuple[float, ...]
    tau: tuple[float, ...]
    omega_se: tuple[float | None, ...]
    tau_se: tuple[float | None, ...]
    n_samples: tuple[int, ...]
    source: str = "<plateaus>"
    motion: str = "rotary"
    rule: str = ""
    dropped: tuple[str, ...] = ()

    def __post_init__(self):
        n = len(self.omega)
        for name in ("t_start", "t_end", "tau", "omega_se", "tau_se", "n_samples"):
            if len(getattr(self, name)) != n:
                raise DataError(f"{self.source}: plateau field {name!r} has "
                                f"{len(getattr(self, name))} entries, expected {n}")
        bad = [i for i in range(n)
               if not (math.isfinite(self.omega[i]) and math.isfinite(self.tau[i]))]
        if bad:
            raise DataError(f"{self.source}: plateaus {bad[:5]} have NaN/inf mean speed or "
                            "torque; remove those rows")

    def __len__(self) -> int:
        return len(self.omega)

    @property
    def omega_array(self) -> np.ndarray:
        return np.asarray(self.omega, dtype=float)

    @property
    def tau_array(self) -> np.ndarray:
        return np.asarray(self.tau, dtype=float)

    @property
    def has_errors(self) -> bool:
        """True when every plateau has a torque standard error (weighted fits possible)."""
        return len(self) > 0 and all(se is not None for se in self.tau_se)

    def to_dict(self) -> dict:
        return _plain({
            "source": self.source, "motion": self.motion, "rule": self.rule,
            "n_plateaus": len(self),
            "t_start": list(self.t_start), "t_end": list(self.t_end),
            "omega": list(self.omega), "tau": list(self.tau),
            "omega_se": list(self.omega_se), "tau_se": list(self.tau_se),
            "n_samples": list(self.n_samples), "dropped": list(self.dropped),
        })


def batch_means_se(x: np.ndarray, *, n_batches: int = 10) -> float:
    """Standard error of the mean of ``x`` by non-overlapping batch means.

    ``x`` is split into ``n_batches`` contiguous batches of equal length (a remainder at the end is
    spread over the batches by ``array_split``); the SE is std(batch means, ddof=1)/√n_batches.
    Unlike σ/√n this stays honest when the samples are autocorrelated, as long as a batch is
    much longer than the correlation time (with ten batches the SE itself is uncertain by
    about 24 %).
    """
    x = np.asarray(x, dtype=float)
    n = x.size
    if n < 2 * n_batches:
        return float(np.std(x, ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    means = np.array([b.mean() for b in np.array_split(x, n_batches)])
    return float(np.std(means, ddof=1) / math.sqrt(n_batches))


#: a sample is wild when it lies further from the plateau median than this many half-widths of
#: the plateau's central 99 % range
REJECT_HALF_WIDTHS = 3.0


def robust_plateau_mean(x: np.ndarray, *, k: float = REJECT_HALF_WIDTHS
                        ) -> tuple[float, np.ndarray]:
    """Mean of a plateau after rejecting wild samples, and the pseudo-observations.

    Under a speed loop with a 12-bit encoder the torque samples of a plateau are far from
    Gaussian: a quantisation limit cycle makes them skewed and spiky, with the spikes part of the
    physics. Eq. (5.7) asks for their plain mean (mean torque = friction at the mean speed); any
    estimator that down-weights the body's tails (a Huber location with c = 1.345, or rejection
    at a few MAD) was biased by up to 30 % on the bundled log. So only samples outside the body
    are rejected: further from the median than ``k`` half-widths of the central 99 % range
    (0.5 %–99.5 % quantiles, which a handful of wild samples cannot move). The
    pseudo-observations are the samples with the rejected ones replaced by the mean, so that
    their batch-means SE is the SE of the plateau mean.
    """
    x = np.asarray(x, dtype=float)
    med = float(np.median(x))
    lo, hi = np.quantile(x, [0.005, 0.995])
    half = 0.5 * float(hi - lo)
    if half == 0.0:
        return float(np.mean(x)), x.copy()
    keep = np.abs(x - med) <= k * half
    mu = float(np.mean(x[keep]))
    return mu, np.where(keep, x, mu)


def _segments_from_reference(ref: np.ndarray, tol: float) -> list[tuple[int, int]]:
    """Maximal runs [i, j) where the reference stays within ``tol`` of its first value."""
    segs = []
    i, n = 0, ref.size
    while i < n:
        j = i + 1
        while j < n and abs(ref[j] - ref[i]) <= tol:
            j += 1
        segs.append((i, j))
        i = j
    return segs


def _segments_from_speed(omega: np.ndarray, tol_abs: float, tol_rel: float
                         ) -> list[tuple[int, int]]:
    """Greedy runs [i, j) where the (median-filtered) speed stays within tol of its anchor.

    The anchor of a run is the filtered speed at its first sample; the tolerance is
    ``tol_abs + tol_rel·|anchor|``, but at most |anchor|, so that a run never reaches the other
    direction. During a transient the runs are short (and are dropped by ``min_samples``); once
    the speed has settled one run covers the rest of the step. Neighbouring runs whose medians
    agree within the tolerance and do not have opposite signs are then merged: two slow runs of
    opposite direction in a row stay two plateaus even when their speeds differ by less than the
    noise.
    """
    segs = []
    i, n = 0, omega.size
    while i < n:
        anchor = omega[i]
        tol = min(tol_abs + tol_rel * abs(anchor), abs(anchor)) if anchor else tol_abs
        dev = np.abs(omega[i:] - anchor) > tol
        k = int(np.argmax(dev)) if dev.any() else n - i
        j = i + max(k, 1)
        segs.append((i, j))
        i = j
    # merge neighbours whose medians agree within the tolerance: a run whose anchor lay in the
    # tail of a transient can end inside the plateau; the merged run then covers the whole step
    merged: list[tuple[int, int]] = []
    for seg in segs:
        if merged:
            a, b = merged[-1]
            m_prev = float(np.median(omega[a:b]))
            m_next = float(np.median(omega[seg[0]:seg[1]]))
            if (abs(m_prev - m_next) <= tol_abs + tol_rel * max(abs(m_prev), abs(m_next))
                    and m_prev * m_next >= 0.0):
                merged[-1] = (a, seg[1])
                continue
        merged.append(seg)
    return merged


def _speed_noise(omega: np.ndarray) -> float:
    """Robust per-sample noise level of a speed record: 1.4826·MAD(Δω)/√2.

    Differences remove the (slowly varying) speed itself; the MAD ignores wild samples.
    """
    d = np.diff(omega)
    return 1.4826 * float(np.median(np.abs(d - np.median(d)))) / math.sqrt(2.0) if d.size else 0.0


def _filtered(omega: np.ndarray, median_window: int) -> tuple[np.ndarray, float]:
    """The median-filtered speed and its noise 1.2533·σ̂/√w (asymptotic median efficiency)."""
    from scipy.ndimage import median_filter

    w = max(1, int(median_window) | 1)
    filt = median_filter(omega, size=w, mode="nearest") if w > 1 else omega
    return filt, 1.2533 * _speed_noise(omega) / math.sqrt(w)


def _not_away_from_zero(w_seg: np.ndarray, w_mean: float, w_se: float, *, min_speed: float,
                        median_window: int) -> str:
    """Why a settled run's speed is not away from zero, judged against its noise ("" if it is)."""
    if not abs(w_mean) > max(3.0 * w_se, min_speed):
        return (f"not significantly away from zero (3·SE = {3.0 * w_se:.3g}, min_speed "
                f"{min_speed:g})")
    filt, sigma_f = _filtered(w_seg, median_window)
    low = float(np.min(np.sign(w_mean) * filt))
    if low < -3.0 * sigma_f:
        return (f"the speed changes sign after settling (the filtered speed reaches "
                f"{np.sign(w_mean) * low:.3g}, beyond 3·noise = {3.0 * sigma_f:.3g})")
    return ""


def detect_plateaus(log: Log, *, settle_fraction: float = 0.4, settle_time: float = 0.0,
                    min_samples: int = 100, n_batches: int = 20, robust: bool = True,
                    ref_tolerance: float | None = None, speed_tolerance: float | None = None,
                    speed_rel_tolerance: float = 0.02, median_window: int = 9,
                    min_speed: float = 0.0) -> PlateauTable:
    """Find the constant-speed plateaus of a ``friction_steps`` log (Section 5.2.2).

    Rule:

    1. *Segments.* With an ``omega_m_ref`` signal: maximal runs where the reference stays within
       ``ref_tolerance`` of its value at the run's start (default 1e-6·max|ω_ref| + 1e-12).
       Without it: the speed is median-filtered (``median_window`` samples, which removes wild
       samples) and cut greedily into runs that stay within
       ``speed_tolerance + speed_rel_tolerance·|anchor|`` of their first value, and neighbouring
       runs whose medians agree within that tolerance are merged; the default
       ``speed_tolerance`` is 6·1.2533·σ̂_ω/√w, six times the noise of the filtered speed, with
       σ̂_ω = 1.4826·MAD(Δω)/√2 the robust per-sample noise level.
    2. *Settling.* The first max(``settle_fraction``·duration, ``settle_time``) of each segment
       is discarded (the speed transient, during which J·ϑ̈ ≠ 0 in eq. (5.6)); with the default
       0.4 and the thesis's 2.5 s steps that is 1 s, many speed-loop time constants.
    3. *Keep.* A segment is kept when at least ``min_samples`` samples remain and its speed is
       away from zero as judged against the run's own noise (eq. (5.7) needs sgn(ω) constant on
       the plateau, so that the Coulomb term is):

       * the mean is significantly non-zero: |ω̄| > 3·SE(ω̄), SE from the batch means of the run
         (honest under autocorrelation), and |ω̄| > ``min_speed``;
       * the speed does not change sign after settling: the median-filtered speed (the
         ``median_window`` filter, which removes wild samples) stays above −3·σ_f on the side of
         ω̄, with σ_f = 1.2533·σ̂_ω/√w the noise of the filtered speed and σ̂_ω the run's robust
         per-sample noise level (1.4826·MAD(Δω)/√2).

       A slow run whose noise is larger than its mean (an encoder-quantised speed of 0.2 rad/s
       jumping between 0 and 0.1 rad/s) is kept: it never changes sign, and its mean is far from
       zero in units of its standard error. Every dropped segment is listed with the reason in
       ``dropped``. Without ``omega_m_ref`` no segment spans both directions (see
       :func:`_segments_from_speed`), so two slow runs of opposite direction that follow each
       other are not merged.
    4. *Estimates.* Per plateau the location of ω and τ_m: the Huber M-estimate when ``robust``
       (wild samples have bounded influence), else the mean; the standard error from
       ``n_batches`` batch means (of the Huber pseudo-observations when robust).
    """
    if not isinstance(log, Log):
        raise DataError(f"detect_plateaus needs a Log, got {type(log).__name__}")
    if not 0.0 <= settle_fraction < 1.0:
        raise DataError(f"settle_fraction must be in [0, 1), got {settle_fraction}")
    if settle_time < 0.0:
        raise DataError(f"settle_time must be >= 0 s, got {settle_time}")
    if min_samples < 2 * n_batches:
        raise DataError(f"min_samples ({min_samples}) must be at least 2·n_batches "
                        f"({2 * n_batches}) for batch-means standard errors")
    t = log.t
    omega = log["omega_m"]
    tau = log["tau_m"]
    if np.ptp(omega) == 0.0:
        raise DataError(f"{log.source}: the speed omega_m is constant ({omega[0]:.6g}); a friction "
                        "identification needs steps at several constant speeds")

    if log.has("omega_m_ref"):
        ref = log["omega_m_ref"]
        tol = ref_tolerance if ref_tolerance is not None else 1e-6 * float(np.max(np.abs(ref))) \
            + 1e-12
        segs = _segments_from_reference(ref, tol)
        how = (f"segments of constant omega_m_ref (within {tol:.3g})")
    else:
        w = max(1, int(median_window) | 1)
        filt, sigma_f = _filtered(omega, w)
        tol_abs = speed_tolerance if speed_tolerance is not None else 6.0 * sigma_f
        segs = _segments_from_speed(filt, tol_abs, speed_rel_tolerance)
        how = (f"segments where the {w}-sample median-filtered omega_m stays within "
               f"{tol_abs:.3g} + {speed_rel_tolerance:g}·|ω| of its first value and keeps "
               "its sign")
    rule = (f"{how}; first max({settle_fraction:g}·duration, {settle_time:g} s) of each segment "
            f"discarded; kept if >= {min_samples} samples remain, |mean speed| > "
            f"max(3·SE, {min_speed:g}) and the {median_window}-sample median-filtered speed "
            f"stays above -3·(its noise) on the side of the mean (no sign change); "
            f"{'robust' if robust else 'plain'} location, SE from {n_batches} batch means")

    rows: list[tuple] = []
    dropped: list[str] = []
    for i, j in segs:
        if j - i < 2:
            continue
        t0, t1 = t[i], t[j - 1]
        cut = t0 + max(settle_fraction * (t1 - t0), settle_time)
        k = i + int(np.searchsorted(t[i:j], cut, side="left"))
        n = j - k
        if n < min_samples:
            if j - i >= min_samples:
                dropped.append(f"t={t0:.4g}–{t1:.4g} s: {n} samples after settling "
                               f"< min_samples {min_samples}")
            continue
        w_seg, tau_seg = omega[k:j], tau[k:j]
        if robust:
            w_mean, w_pseudo = robust_plateau_mean(w_seg)
            tau_mean, tau_pseudo = robust_plateau_mean(tau_seg)
        else:
            w_mean, w_pseudo = float(w_seg.mean()), w_seg
            tau_mean, tau_pseudo = float(tau_seg.mean()), tau_seg
        w_se = batch_means_se(w_pseudo, n_batches=n_batches)
        reason = _not_away_from_zero(w_seg, w_mean, w_se, min_speed=min_speed,
                                     median_window=median_window)
        if reason:
            dropped.append(f"t={t[k]:.4g}–{t1:.4g} s: mean speed {w_mean:.3g}: {reason}")
            continue
        rows.append((float(t[k]), float(t1), w_mean, tau_mean, w_se,
                     batch_means_se(tau_pseudo, n_batches=n_batches), int(n)))

    if not rows:
        raise DataError(f"{log.source}: no constant-speed plateau found ({len(segs)} segments, "
                        f"none with >= {min_samples} settled samples away from zero speed); "
                        "check that the log holds speed steps of constant speed, each long "
                        f"enough to leave {min_samples} samples after its settling part")
    cols = list(zip(*rows, strict=True))
    return PlateauTable(t_start=tuple(cols[0]), t_end=tuple(cols[1]), omega=tuple(cols[2]),
                        tau=tuple(cols[3]), omega_se=tuple(cols[4]), tau_se=tuple(cols[5]),
                        n_samples=tuple(cols[6]), source=log.source, motion=log.motion,
                        rule=rule, dropped=tuple(dropped))


#: default column names of a precomputed friction map (the RViM screw-drive maps)
TABLE_COLUMNS = {"omega": "w_mean_rad_s", "tau": "tau_mean_Nm", "omega_std": "w_std_rad_s",
                 "tau_std": "tau_std_Nm", "n_samples": "n_samples"}


def plateaus_from_table(source: pd.DataFrame | str | Path, *,
                        columns: Mapping[str, str] | None = None,
                        units: Mapping[str, str] | None = None,
                        motion: str = "rotary", table: str = "the experiment") -> PlateauTable:
    """A :class:`PlateauTable` from a precomputed table of per-run means (one row per run).

    ``columns`` maps ``omega``, ``tau`` (required) and ``omega_std``, ``tau_std``, ``n_samples``
    (optional) to the table's columns; the defaults are the RViM friction-map names
    (:data:`TABLE_COLUMNS`). ``units`` gives the unit of ``omega``/``tau`` (and their std) when not
    SI (e.g. ``{"omega": "rpm", "tau": "mN*m"}``). The standard error is std/√n — the tables hold
    no autocorrelation information, so this is the white-noise value (optimistic for correlated
    samples); without std or n columns the SEs are None and fits are unweighted.

    Messages speak the project file's language: the project maps ``omega_m``/``tau_m`` onto
    ``omega``/``tau``, and ``table`` is the experiment's table ("[experiments.drive1]").
    """
    cols = dict(TABLE_COLUMNS)
    if columns:
        unknown = set(columns) - set(TABLE_COLUMNS)
        if unknown:
            raise DataError(f"plateaus_from_table: unknown column keys {sorted(unknown)}; "
                            f"known: {', '.join(TABLE_COLUMNS)}")
        cols.update(columns)
    units = dict(units or {})
    if set(units) - {"omega", "tau"}:
        raise DataError(f"plateaus_from_table: units may be given for 'omega' and 'tau', got "
                        f"{sorted(units)}")
    line_of = lambda i: int(i) + 1  # noqa: E731 - a DataFrame's rows, 1-based
    row_word = "rows"
    if isinstance(source, str | Path):
        from sysid.csvread import open_table
        from sysid.files import read_bytes

        path = Path(source)
        csv = open_table(read_bytes(path, what="friction table", gunzip=True), path,
                           what="friction table")
        # the columns used, as floats; messages give the file's own line numbers
        frame, line_of = csv.read({c: c for c in csv.header if c in cols.values()})
        frame = frame.reindex(columns=list(csv.header))
        name, row_word = str(path), "lines"
    elif isinstance(source, pd.DataFrame):
        frame, name = source, "<table>"
    else:
        raise DataError(f"plateaus_from_table needs a DataFrame or a path, got "
                        f"{type(source).__name__}")
    signal = {"omega": "omega_m", "tau": "tau_m"}
    for key in ("omega", "tau"):
        if cols[key] not in frame.columns:
            raise DataError(f"{name}: column {cols[key]!r} ({signal[key]}) not found (the table "
                            f"has {', '.join(map(str, frame.columns))}); map it with columns = "
                            f"{{ {signal[key]} = \"<column>\" }} in {table}")
    si = {"omega": "m/s" if motion == "linear" else "rad/s",
          "tau": "N" if motion == "linear" else "N*m"}
    for key in ("omega", "tau"):
        problem = None if key in units else hint_problem(cols[key], signal[key], si[key],
                                                         table=table)
        if problem:
            raise UnitError(f"{name}: {problem}")
    scale = {k: scale_to_si(units[k], si[k], what=f"friction table {signal[k]}")
             if k in units else 1.0 for k in ("omega", "tau")}

    def column(key: str, scale_key: str | None = None) -> np.ndarray | None:
        if cols[key] not in frame.columns:
            return None
        values = pd.to_numeric(frame[cols[key]], errors="coerce").to_numpy(dtype=float)
        return values * (scale[scale_key] if scale_key else 1.0)

    w = column("omega", "omega")
    tq = column("tau", "tau")
    ok = np.isfinite(w) & np.isfinite(tq)
    if not ok.any():
        raise DataError(f"{name}: columns {cols['omega']!r}/{cols['tau']!r} have no finite "
                        "values (all NaN or non-numeric)")
    if not ok.all():
        bad = np.flatnonzero(~ok)
        raise DataError(f"{name}: {bad.size} rows have NaN/non-numeric mean speed or torque "
                        f"({row_word} {', '.join(str(line_of(b)) for b in bad[:5])}); remove "
                        "them")
    n = column("n_samples")
    w_sd, tq_sd = column("omega_std", "omega"), column("tau_std", "tau")
    nn = n.astype(int) if n is not None and np.all(np.isfinite(n)) else None

    def se(sd):
        if sd is None or nn is None or not np.all(np.isfinite(sd)):
            return (None,) * len(w)
        return tuple(float(s / math.sqrt(k)) if k > 0 else None for s, k in zip(sd, nn,
                                                                                   strict=True))

    return PlateauTable(t_start=(None,) * len(w), t_end=(None,) * len(w),
                        omega=tuple(map(float, w)), tau=tuple(map(float, tq)),
                        omega_se=se(w_sd), tau_se=se(tq_sd),
                        n_samples=tuple(int(k) for k in nn) if nn is not None else (0,) * len(w),
                        source=name, motion=motion,
                        rule="precomputed table of per-run means; SE = std/sqrt(n)")


# --------------------------------------------------------------------------------------------
# models


def _units(motion: str) -> dict[str, str]:
    if motion == "linear":
        return {"visc": "N*s/m", "force": "N", "speed": "m/s"}
    return {"visc": "N*m*s/rad", "force": "N*m", "speed": "rad/s"}


PARAM_NAMES = {
    "viscous": ("F_vl",),
    "coulomb_viscous": ("F_vd", "F_vs"),
    "coulomb_viscous_asym": ("F_vd_pos", "F_vs_pos", "F_vd_neg", "F_vs_neg"),
    "stribeck": ("F_vd", "F_vs", "F_s", "omega_s"),
}
#: sign constraints: every friction level and viscous coefficient opposes the motion
PLAUSIBLE = {"F_vl": ">=0", "F_vd": ">=0", "F_vs": ">=0", "F_vd_pos": ">=0", "F_vs_pos": ">=0",
             "F_vd_neg": ">=0", "F_vs_neg": ">=0", "F_s": ">=0", "omega_s": ">0"}
_UNIT_KIND = {"F_vl": "visc", "F_vd": "visc", "F_vs": "force", "F_vd_pos": "visc",
              "F_vs_pos": "force", "F_vd_neg": "visc", "F_vs_neg": "force", "F_s": "force",
              "omega_s": "speed"}


def _design(model: str, w: np.ndarray) -> np.ndarray:
    """Regressor matrix of the linear-in-parameters models."""
    s = np.sign(w)
    if model == "viscous":
        return w[:, None]
    if model == "coulomb_viscous":
        return np.column_stack([w, s])
    if model == "coulomb_viscous_asym":
        pos, neg = (w > 0).astype(float), (w < 0).astype(float)
        return np.column_stack([w * pos, pos, w * neg, -neg])
    raise KeyError(model)


def friction_torque(model: str, params: Mapping[str, float] | Sequence[float],
                    omega: np.ndarray | float) -> np.ndarray:
    """Friction torque τ_DF(ω) of ``model`` (module docstring) at speeds ``omega``."""
    if model not in MODELS:
        raise DataError(f"unknown friction model {model!r}; known: {', '.join(MODELS)}")
    p = np.array([params[k] for k in PARAM_NAMES[model]] if isinstance(params, Mapping)
                 else params, dtype=float)
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    if model == "stribeck":
        f_vd, f_vs, f_s, w_s = p
        return f_vd * w + np.sign(w) * (f_vs + (f_s - f_vs) * np.exp(-(w / w_s) ** 2))
    return _design(model, w) @ p


def _stribeck_jac(p: np.ndarray, w: np.ndarray) -> np.ndarray:
    f_vd, f_vs, f_s, w_s = p
    e = np.exp(-(w / w_s) ** 2)
    s = np.sign(w)
    return np.column_stack([w, s * (1 - e), s * e, s * (f_s - f_vs) * e * 2 * w ** 2 / w_s ** 3])


def _slope(model: str, p: np.ndarray, w: np.ndarray) -> np.ndarray:
    """dτ/dω of the model (for the effective variance of errors in ω̄)."""
    if model == "viscous":
        return np.full_like(w, p[0])
    if model == "coulomb_viscous":
        return np.full_like(w, p[0])
    if model == "coulomb_viscous_asym":
        return np.where(w > 0, p[0], p[2])
    f_vd, f_vs, f_s, w_s = p
    return f_vd - np.sign(w) * (f_s - f_vs) * np.exp(-(w / w_s) ** 2) * 2 * w / w_s ** 2


def runs_test(residuals: np.ndarray, order: np.ndarray) -> dict:
    """One-sided Wald–Wolfowitz runs test on the residual signs, ordered by ``order``.

    Systematic misfit (e.g. a viscous line through Coulomb data) gives long runs of one sign,
    i.e. fewer runs than expected; ``p`` is P(R <= observed) under randomness (normal
    approximation); when all residuals have one sign, p = 2·0.5ⁿ exactly. Zero residuals are
    ignored.
    """
    r = np.asarray(residuals, dtype=float)[np.argsort(order, kind="stable")]
    s = np.sign(r[r != 0])
    n_pos, n_neg = int((s > 0).sum()), int((s < 0).sum())
    n = n_pos + n_neg
    runs = int(1 + np.count_nonzero(s[1:] != s[:-1])) if n else 0
    if n == 0:
        return {"runs": 0, "expected": 0.0, "z": None, "p": None, "n_pos": 0, "n_neg": 0}
    if n_pos == 0 or n_neg == 0:
        # every residual has the same sign: exact probability 2·0.5ⁿ under random signs
        return {"runs": runs, "expected": None, "z": None, "p": min(1.0, 2.0 * 0.5 ** n),
                "n_pos": n_pos, "n_neg": n_neg}
    mean = 2.0 * n_pos * n_neg / n + 1.0
    var = 2.0 * n_pos * n_neg * (2.0 * n_pos * n_neg - n) / (n ** 2 * (n - 1))
    z = (runs - mean) / math.sqrt(var) if var > 0 else 0.0
    return {"runs": runs, "expected": mean, "z": z, "p": float(stats.norm.cdf(z)),
            "n_pos": n_pos, "n_neg": n_neg}


def _shrink_se(se: np.ndarray, n: np.ndarray, lam: float) -> np.ndarray:
    """Standard errors shrunk towards the pooled value: √(λ·SE² + (1 − λ)·median(SE²·n)/n).

    A batch-means SE has only n_batches − 1 degrees of freedom (±24 % with ten batches); weights
    taken from such noisy SEs make the weighted estimate noisier than the covariance formula says
    (in simulation the standard errors came out ~30 % too small). The pooled part assumes one
    per-sample noise level and keeps the 1/n dependence exactly. ``n`` of 0 (unknown) → no
    pooling for that plateau.
    """
    if lam >= 1.0 or not np.any(se > 0):
        return se
    ok = n > 0
    if not ok.any():
        return se
    pooled = float(np.median((se[ok] ** 2) * n[ok]))
    out = se.copy()
    out[ok] = np.sqrt(lam * se[ok] ** 2 + (1.0 - lam) * pooled / n[ok])
    return out


def _huber_covariance(jw: np.ndarray, uw: np.ndarray, scale: float, *, c: float = HUBER_C
                      ) -> np.ndarray:
    """Covariance of a Huber M-estimate (Huber 1981, eq. 7.6.5): K²·s²·[Σψ²/(n−p)]/m²·(JᵀJ)⁻¹.

    ``jw``, ``uw``: Jacobian and residuals divided by the plateau SEs; ``scale`` s: the robust
    scale of ``uw``; ψ = clip(uw/s, ±c), m = mean ψ′ (the fraction of plateaus inside ±c·s),
    K = 1 + p/n·(1 − m)/m the small-sample correction. With m = 1 this is the ordinary
    s²(JᵀJ)⁻¹; the plain IRLS formula (JᵀWJ)⁻¹ with the down-weighted residuals is too small.
    """
    n, p = jw.shape
    z = uw / scale
    psi = np.clip(z, -c, c)
    m = max(float(np.mean(np.abs(z) <= c)), 1.0 / n)
    k = 1.0 + p / n * (1.0 - m) / m
    factor = k ** 2 * scale ** 2 * float(np.sum(psi ** 2)) / max(n - p, 1) / m ** 2
    unit = covariance_from_jacobian(jw, np.ones(n) * math.sqrt(max(n - p, 1) / n))
    return factor * unit


def _huber_rho(u: np.ndarray, c: float) -> np.ndarray:
    a = np.abs(u)
    return np.where(a <= c, u ** 2, 2 * c * a - c ** 2)


# --------------------------------------------------------------------------------------------
# the estimator


@dataclass(frozen=True)
class _RawFit:
    model: str
    p: np.ndarray
    cov: np.ndarray
    resid: np.ndarray
    u: np.ndarray            # residuals standardised by the plateau SE (or plain when unweighted)
    robust_w: np.ndarray
    scale: float
    iterations: int
    status: str
    lower: np.ndarray
    upper: np.ndarray
    at_bound: np.ndarray
    time_s: float = 0.0
    notes: tuple[str, ...] = field(default_factory=tuple)


class FrictionFit:
    """Friction models fitted to constant-speed plateaus (Section 5.2.2, eqs. (5.8), (5.9)).

    Settings (keyword-only, stored only):

    ``models``
        names from :data:`MODELS` to fit.
    ``robust``
        Huber IRLS on the per-plateau standardised residuals (c = 1.345, scale 1.4826·MAD), and
        plateau means with wild samples rejected when plateaus are detected from a log.
    ``criterion``
        ``"bic"`` (default), ``"aic"`` or ``"aicc"`` for the model choice.
    ``weighted``
        weights 1/(SE_τ² + (dτ/dω·SE_ω)²) from the plateau standard errors (the effective
        variance of both means); False gives ordinary least squares on the plateau means.
    ``weight_shrinkage``
        λ in [0, 1]: the torque/speed SEs used for the weights are √(λ·SE² + (1 − λ)·pooled);
        1 uses each plateau's own SE, 0 the pooled per-sample noise scaled by 1/n only.
    ``settle_fraction``, ``min_samples``
        passed to :func:`detect_plateaus` when ``fit`` gets a log.

    Learned: ``plateaus_`` (the :class:`PlateauTable` used), ``results_`` (model → FitResult),
    ``criteria_`` (model → criterion value), ``selected_`` and ``selection_reason_``.
    """

    def __init__(self, *, models: Sequence[str] = MODELS, robust: bool = True,
                 criterion: str = "bic", weighted: bool = True, weight_shrinkage: float = 0.5,
                 settle_fraction: float = 0.4, min_samples: int = 100):
        self.models = tuple(models)
        self.robust = robust
        self.criterion = criterion
        self.weighted = weighted
        self.settle_fraction = settle_fraction
        self.min_samples = min_samples
        self.weight_shrinkage = weight_shrinkage

    # ---- public --------------------------------------------------------------------------

    def fit(self, data: Log | PlateauTable) -> FrictionFit:
        unknown = [m for m in self.models if m not in MODELS]
        if unknown or not self.models:
            raise DataError(f"unknown friction models {unknown or '(none given)'}; "
                            f"known: {', '.join(MODELS)}")
        if not 0.0 <= self.weight_shrinkage <= 1.0:
            raise DataError(f"weight_shrinkage must be in [0, 1], got {self.weight_shrinkage}")
        if self.criterion not in CRITERIA:
            raise DataError(f"criterion {self.criterion!r} is not one of {', '.join(CRITERIA)}")
        if isinstance(data, Log):
            table = detect_plateaus(data, settle_fraction=self.settle_fraction,
                                    min_samples=self.min_samples, robust=self.robust)
        elif isinstance(data, PlateauTable):
            table = data
        else:
            raise DataError(f"FrictionFit.fit needs a Log or a PlateauTable, got "
                            f"{type(data).__name__}")

        w_all, tau_all = table.omega_array, table.tau_array
        use = w_all != 0.0
        w, tau = w_all[use], tau_all[use]
        if w.size == 0:
            raise DataError(f"{table.source}: every plateau has zero mean speed; friction "
                            "needs plateaus at non-zero speeds")
        if np.ptp(w) == 0.0:
            raise DataError(f"{table.source}: all {w.size} plateaus have the same speed "
                            f"{w[0]:.6g}; friction needs several different constant speeds")
        weighted = self.weighted and table.has_errors
        if weighted:
            se_t = np.array([s for s, u in zip(table.tau_se, use, strict=True) if u], float)
            se_w = np.array([(s if s is not None else 0.0)
                             for s, u in zip(table.omega_se, use, strict=True) if u], float)
            n_k = np.array([k for k, u in zip(table.n_samples, use, strict=True) if u], float)
            se_t = _shrink_se(se_t, n_k, self.weight_shrinkage)
            se_w = _shrink_se(se_w, n_k, self.weight_shrinkage)
        else:
            se_t, se_w = np.ones_like(w), np.zeros_like(w)

        for model in self.models:
            self._check_data(model, w, table.source)

        raw = {m: self._fit_one(m, w, tau, se_t, se_w, weighted, table.motion)
               for m in self.models}

        # information criteria on a common scale (see docs): Huber rho of u/s* with
        # s* = the smallest robust scale among the models (the best model's noise level)
        n = w.size
        s_star = min(r.scale for r in raw.values()) if self.robust else 1.0
        crit, runs, loss = {}, {}, {}
        for m, r in raw.items():
            k = r.p.size
            z = r.u / s_star
            ell = float(np.sum(_huber_rho(z, HUBER_C) if self.robust else z ** 2)) * s_star ** 2
            ell = max(ell, 1e-300)
            loss[m] = ell
            base = n * math.log(ell / n)
            if self.criterion == "bic":
                crit[m] = base + k * math.log(n)
            elif self.criterion == "aic":
                crit[m] = base + 2 * k
            else:
                crit[m] = base + 2 * k + (2 * k * (k + 1) / (n - k - 1) if n - k - 1 > 0
                                          else math.inf)
            runs[m] = runs_test(r.resid, w)

        results = {m: self._result(r, w, tau, table, crit[m], runs[m], weighted, s_star)
                   for m, r in raw.items()}
        selected, reason = self._select(crit, runs, results)

        self.plateaus_ = table
        self.results_ = results
        self.criteria_ = crit
        self.runs_ = runs
        self.selected_ = selected
        self.selection_reason_ = reason
        return self

    @property
    def result_(self) -> FitResult:
        """The FitResult of the selected model."""
        self._check_fitted()
        return self.results_[self.selected_]

    def predict(self, omega, *, model: str | None = None) -> np.ndarray:
        """Friction torque of the selected (or named) fitted model at speeds ``omega``."""
        self._check_fitted()
        model = model or self.selected_
        if model not in self.results_:
            raise DataError(f"model {model!r} was not fitted (fitted: "
                            f"{', '.join(self.results_)})")
        return friction_torque(model, self.results_[model].values, omega)

    def to_dict(self) -> dict:
        self._check_fitted()
        return _plain({
            "kind": "friction_steps",
            "models": {m: r.to_dict() for m, r in self.results_.items()},
            "selected": {"model": self.selected_, "reason": self.selection_reason_,
                         "criterion": self.criterion},
            "plateaus": self.plateaus_.to_dict(),
        })

    # ---- internals -----------------------------------------------------------------------

    def _check_fitted(self):
        if not hasattr(self, "results_"):
            raise NotFittedError("FrictionFit is not fitted yet; call fit(log_or_plateaus) first")

    @staticmethod
    def _check_data(model: str, w: np.ndarray, source: str) -> None:
        k = len(PARAM_NAMES[model])
        n_pos, n_neg = int((w > 0).sum()), int((w < 0).sum())
        need = k + 1
        if w.size < need:
            raise DataError(f"{source}: model {model!r} has {k} parameters and needs at least "
                            f"{need} plateaus (one more than parameters, for the residual "
                            f"variance); found {w.size}")
        if model in ("coulomb_viscous", "stribeck") and (n_pos == 0 or n_neg == 0):
            raise DataError(f"{source}: model {model!r} needs plateaus at positive and negative "
                            f"speeds (no sign change found: {n_pos} positive, {n_neg} negative); "
                            "without both directions the Coulomb term cannot be told from a "
                            "torque offset")
        if model == "coulomb_viscous_asym":
            for label, side in (("positive", w[w > 0]), ("negative", w[w < 0])):
                if np.unique(side).size < 2:
                    raise DataError(f"{source}: model 'coulomb_viscous_asym' fits each direction "
                                    f"separately and needs at least 2 plateaus at different "
                                    f"{label} speeds; found {side.size}")
        if model == "stribeck" and np.unique(np.abs(w)).size < 4:
            raise DataError(f"{source}: model 'stribeck' needs at least 4 different speed "
                            f"magnitudes; found {np.unique(np.abs(w)).size}")

    def _fit_one(self, model, w, tau, se_t, se_w, weighted, motion) -> _RawFit:
        t0 = time.perf_counter()
        k = len(PARAM_NAMES[model])
        lower, upper = np.full(k, -np.inf), np.full(k, np.inf)
        notes: list[str] = []
        if model == "stribeck":
            aw = np.abs(w)
            lower = np.array([0.0, 0.0, 0.0, 1e-3 * aw.min()])
            upper = np.array([np.inf, np.inf, np.inf, 10.0 * aw.max()])
        h = np.ones_like(w)
        var = se_t ** 2
        p = None
        status = "converged"
        scale = 1.0
        it = 0
        for it in range(1, 101):  # noqa: B007
            # effective variance: torque SE plus the speed SE propagated through the slope
            if p is not None and weighted:
                var = se_t ** 2 + (_slope(model, p, w) * se_w) ** 2
            floor = 1e-12 * float(np.median(var)) if np.median(var) > 0 else 1.0
            var = np.maximum(var, floor) if np.any(var > 0) else np.ones_like(var)
            sw = np.sqrt(h / var)
            p_new = self._solve(model, w, tau, sw, p, lower, upper)
            r = tau - friction_torque(model, p_new, w)
            u = r / np.sqrt(var)
            if self.robust:
                scale = 1.4826 * float(np.median(np.abs(u)))
                scale = scale if scale > 0 else float(np.sqrt(np.mean(u ** 2))) or 1.0
                a = np.abs(u) / scale
                h_new = np.where(a <= HUBER_C, 1.0, HUBER_C / np.maximum(a, 1e-300))
            else:
                scale = float(np.sqrt(np.sum(u ** 2) / max(w.size - k, 1))) or 1.0
                h_new = h
            done = p is not None and np.all(np.abs(p_new - p) <= 1e-10 * (np.abs(p_new) + 1e-300)) \
                and np.max(np.abs(h_new - h)) < 1e-8
            p, h = p_new, h_new
            if done or (not self.robust and not weighted):
                break
        else:
            status = "IRLS iteration limit (100) reached"
        # final weights and covariance s²·(JᵀWJ)⁻¹ at the solution
        sw = np.sqrt(h / var)
        r = tau - friction_torque(model, p, w)
        jac = _stribeck_jac(p, w) if model == "stribeck" else _design(model, w)
        if self.robust:
            cov = _huber_covariance(jac / np.sqrt(var)[:, None], r / np.sqrt(var), scale)
        else:
            cov = covariance_from_jacobian(jac * sw[:, None], r * sw)
        at_bound = (np.isclose(p, lower, rtol=1e-6, atol=0) | np.isclose(p, upper, rtol=1e-6,
                                                                         atol=0))
        if self.robust and np.any(h < 1):
            notes.append(f"{int(np.sum(h < 1))} of {w.size} plateaus down-weighted by the "
                         f"Huber IRLS (min weight {h.min():.3g})")
        return _RawFit(model=model, p=p, cov=cov, resid=r, u=r / np.sqrt(var), robust_w=h,
                       scale=scale, iterations=it, status=status, lower=lower, upper=upper,
                       at_bound=at_bound, time_s=time.perf_counter() - t0, notes=tuple(notes))

    @staticmethod
    def _solve(model, w, tau, sw, p0, lower, upper) -> np.ndarray:
        if model != "stribeck":
            X = _design(model, w)
            p, *_ = np.linalg.lstsq(X * sw[:, None], tau * sw, rcond=None)
            return p

        def fun(p):
            return sw * (friction_torque("stribeck", p, w) - tau)

        def jac(p):
            return sw[:, None] * _stribeck_jac(p, w)

        if p0 is None:
            # starting values: Coulomb + viscous fit for F_vd, F_vs; breakaway level from the
            # slowest plateaus; several Stribeck speeds (local optima in omega_s)
            X = _design("coulomb_viscous", w)
            cv, *_ = np.linalg.lstsq(X * sw[:, None], tau * sw, rcond=None)
            aw = np.abs(w)
            f_vd, f_vs = max(cv[0], 0.0), max(cv[1], 0.0)
            slow = aw <= np.quantile(aw, 0.25)
            f_s = max(float(np.max(np.abs(tau[slow]) - f_vd * aw[slow])), f_vs)
            starts = [np.array([f_vd, f_vs, f_s, ws])
                      for ws in np.geomspace(max(aw.min(), lower[3] * 1.01), aw.max(), 6)]
        else:
            starts = [p0]
        best = None
        for x0 in starts:
            x0 = np.clip(x0, lower + 1e-12 * np.abs(lower), np.where(np.isfinite(upper),
                                                                       upper * (1 - 1e-9), x0))
            try:
                sol = optimize.least_squares(fun, x0, jac=jac, bounds=(lower, upper),
                                             x_scale="jac", xtol=1e-12, ftol=1e-12, gtol=1e-12,
                                             max_nfev=2000)
            except (ValueError, np.linalg.LinAlgError) as exc:
                raise SolverError(f"Stribeck least squares failed: {exc}") from None
            if best is None or sol.cost < best.cost:
                best = sol
        if best.status <= 0:
            raise SolverError(f"Stribeck least squares did not converge: {best.message}")
        return best.x

    def _result(self, r: _RawFit, w, tau, table: PlateauTable, crit: float, runs: dict,
                weighted: bool, s_star: float) -> FitResult:
        units = _units(table.motion)
        names = PARAM_NAMES[r.model]
        sd = np.sqrt(np.clip(np.diag(r.cov), 0, None))
        params = tuple(
            Param(name=nm, value=float(r.p[i]), unit=units[_UNIT_KIND[nm]],
                  stderr=float(sd[i]) if np.isfinite(sd[i]) else None,
                  lower=float(r.lower[i]), upper=float(r.upper[i]), at_bound=bool(r.at_bound[i]))
            for i, nm in enumerate(names))
        cov = tuple(tuple(float(c) for c in row) for row in r.cov)
        tau_hat = friction_torque(r.model, r.p, w)
        derived = {}
        if r.model == "coulomb_viscous_asym":
            derived = {"offset": float((r.p[1] - r.p[3]) / 2),
                       "F_vs_mean": float((r.p[1] + r.p[3]) / 2),
                       "F_vd_mean": float((r.p[0] + r.p[2]) / 2)}
        torque_name = "tau_m"
        extra = {
            "criterion": self.criterion, "criterion_value": crit, "runs_test": runs,
            "weighted": weighted, "robust": self.robust, "robust_scale": r.scale,
            "common_scale": s_star,
            "robust_weights": r.robust_w.tolist(), "plateau_omega": w.tolist(),
            "plateau_tau": tau.tolist(), "tau_hat": tau_hat.tolist(),
            "standardised_residuals": r.u.tolist(), "derived": derived,
        }
        return FitResult(
            model=r.model, params=params, cost=float(0.5 * np.sum(r.robust_w * r.u ** 2)),
            n_samples=int(w.size), covariance=cov,
            fit_percent={torque_name: fit_percent(tau, tau_hat)},
            residual_rms={torque_name: float(np.sqrt(np.mean(r.resid ** 2)))},
            status=r.status, success=r.status == "converged", iterations=r.iterations,
            solve_time_s=r.time_s,
            diagnostics=identifiability(params, r.cov) + r.notes, extra=_plain(extra),
        ).checked(rules=PLAUSIBLE,
                  jac=_stribeck_jac(r.p, w) if r.model == "stribeck" else _design(r.model, w))

    def _select(self, crit: Mapping[str, float], runs: Mapping[str, dict],
                results: Mapping[str, FitResult]) -> tuple[str, str]:
        """Lowest criterion among the plausible models whose residuals show no structure."""
        def structured(m):
            p = runs[m]["p"]
            return p is not None and p < RUNS_ALPHA

        # a model with friction of the wrong sign or undetermined parameters is chosen only
        # when no model is plausible (and then the entry is marked so: check fails on it)
        candidates = [m for m in crit if results[m].plausible] or list(crit)
        clean = [m for m in candidates if not structured(m)]
        pool = clean or candidates
        best = min(pool, key=lambda m: crit[m])
        label = self.criterion.upper()
        parts = []
        for m in sorted(crit, key=lambda m: crit[m]):
            p = runs[m]["p"]
            ptxt = "n/a" if p is None else f"{p:.3g}"
            parts.append(f"{m} {label} {crit[m]:.2f} (runs test p={ptxt}"
                         f"{', structured' if structured(m) else ''})")
        others = [crit[m] for m in pool if m != best]
        margin = (f"; next-best in that set is {min(others) - crit[best]:.2f} higher"
                  if others else "")
        if clean:
            why = (f"selected {best}: lowest {label} among the models whose residuals, ordered "
                   f"by speed, show no structure (one-sided runs test p >= {RUNS_ALPHA})"
                   f"{margin}")
        else:
            why = (f"selected {best}: lowest {label}; every model's residuals show structure "
                   f"(runs test p < {RUNS_ALPHA}), so none describes the data fully{margin}")
        return best, why + ". " + "; ".join(parts) + "."
