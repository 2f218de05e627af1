"""Constant-speed plateaus of a friction experiment (Section 5.2.2, eqs. (5.6), (5.7)).

The Rigid Body Dynamics (RBD) method: the drive runs a piecewise-constant speed reference (steps of
2.5 s from −30 to 30 rad/s in the thesis, Fig. 5.6(a)). On the settled part of each step
ϑ̈_M ≈ 0, so eq. (5.6) gives τ_M ≈ τ_DF (5.7): every plateau yields one point (ω̄, τ̄) of the
friction characteristic (the star markers of Fig. 5.6(b)).

Holds :class:`PlateauTable` (per plateau the start/end time, mean speed and torque, and their
standard errors from batch means, honest under autocorrelated noise), :func:`detect_plateaus`
(from a ``friction_steps`` log) and :func:`plateaus_from_table` (from a precomputed map). The
friction fit on these points is :mod:`sysid.friction`. Imports :mod:`sysid.data`,
:mod:`sysid.serial`, :mod:`sysid.units` and the table readers only.

May import: numpy, pandas, scipy, :mod:`sysid.csvread`, :mod:`sysid.data`, :mod:`sysid.errors`,
:mod:`sysid.files`, :mod:`sysid.serial`, :mod:`sysid.units` and the standard library.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from sysid.data import Log
from sysid.errors import DataError, UnitError
from sysid.serial import Record
from sysid.units import hint_problem, scale_to_si

__all__ = ["PlateauTable", "detect_plateaus", "plateaus_from_table", "batch_means_se",
           "robust_plateau_mean", "TABLE_COLUMNS"]




@dataclass(frozen=True)
class PlateauTable(Record):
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

    _derived_keys = frozenset({"n_plateaus"})

    def to_dict(self) -> dict:
        return {**super().to_dict(), "n_plateaus": len(self)}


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
