"""MATLAB-compatible filtering, decimation and differentiation helpers.

The EMPS benchmark (Janot, Gautier, Brunot, "Data Set and Reference Models of EMPS", 2019) publishes
numbers computed by MATLAB scripts (``Script_IDIM_LS.m``: ``butter``/``filtfilt``, the authors'
``diffcent`` and ``decimate``). scipy's defaults differ from MATLAB's in two places, and the four
published parameters only come out to the fourth decimal with MATLAB's semantics:

* **filtfilt padding.** MATLAB's ``filtfilt(b, a, x)`` pads each end with an odd reflection of
  ``3·(nfilt − 1)`` samples, ``nfilt = max(len(a), len(b))``, and starts both passes from the
  steady-state initial conditions of the filter scaled by the first padded sample. scipy's
  ``filtfilt`` does the same with ``padtype="odd"`` except that its default pad length is
  ``3·nfilt``; :func:`filtfilt_matlab` passes ``padlen = 3·(nfilt − 1)``.
* **decimate offset.** MATLAB's ``decimate(x, r)`` (IIR default) designs ``cheby1(8, 0.05,
  0.8/r)``, filters with ``filtfilt`` and keeps ``x(nbeg:r:nd)`` with
  ``nbeg = r − (r·nout − nd)``, ``nout = ceil(nd/r)`` (1-based), i.e. it keeps the *last* sample
  and aligns the grid on it. scipy's ``decimate(..., zero_phase=True)`` keeps ``x[::r]`` (aligned
  on the first sample) and pads with scipy's default length.

The filters themselves are designed by :func:`scipy.signal.cheby1` / :func:`scipy.signal.butter`
and run by :func:`scipy.signal.filtfilt`; only the pad length and the sample offset are written
here. MATLAB's ``decimate`` also lowers the Chebyshev order when the design is numerically poor
(its ``filtmag_db`` check at the cutoff); that check is reproduced in :func:`decimate_matlab`.

Imports numpy, scipy and :mod:`sysid.errors` only.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import signal as _signal

from sysid.errors import DataError

__all__ = ["butter_filtfilt", "decimate_matlab", "diffcent", "filtfilt_matlab", "filtfilt_padlen"]


def filtfilt_padlen(b, a) -> int:
    """MATLAB's filtfilt pad length ``3·(max(len(a), len(b)) − 1)`` (at least 1)."""
    nfilt = max(len(np.atleast_1d(a)), len(np.atleast_1d(b)))
    return max(1, 3 * (nfilt - 1))


def filtfilt_matlab(b, a, x, *, what: str = "signal") -> np.ndarray:
    """Zero-phase filtering with MATLAB's ``filtfilt(b, a, x)`` semantics.

    Odd reflection padding of ``3·(nfilt − 1)`` samples at each end and scaled steady-state initial
    conditions (scipy's ``lfilter_zi``), forward then backward pass. ``x`` is 1-D. MATLAB requires
    more than the pad length samples; so does this function (``DataError`` otherwise, naming
    ``what``).
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 1:
        raise DataError(f"{what}: filtfilt_matlab needs a 1-D array, got shape {x.shape}")
    padlen = filtfilt_padlen(b, a)
    if x.size <= padlen:
        raise DataError(f"{what}: {x.size} samples are too few for zero-phase filtering; the "
                        f"filter needs more than {padlen} samples (3·(order)) — use a longer log")
    return _signal.filtfilt(b, a, x, padtype="odd", padlen=padlen, method="pad")


def _cheby1_decimation_filter(r: int) -> tuple[np.ndarray, np.ndarray]:
    """MATLAB decimate's default anti-alias filter: cheby1(8, 0.05, 0.8/r), order lowered while
    the design's gain at the cutoff is not −0.05 dB to 1e-6 dB (MATLAB's ``filtmag_db`` loop)."""
    order = 8
    rp = 0.05
    wc = 0.8 / r
    b, a = _signal.cheby1(order, rp, wc)
    while order > 1:
        _, h = _signal.freqz(b, a, worN=[math.pi * wc])
        mag_db = 20.0 * math.log10(abs(h[0])) if abs(h[0]) > 0 else -math.inf
        if np.any(b != 0) and abs(mag_db + rp) <= 1e-6:
            break
        order -= 1
        b, a = _signal.cheby1(order, rp, wc)
    return b, a


def decimate_matlab(x, r: int, *, what: str = "signal") -> np.ndarray:
    """MATLAB's ``decimate(x, r)`` (default IIR, zero-phase): anti-alias then keep every r-th.

    Chebyshev-I low pass of order 8, 0.05 dB passband ripple, cutoff 0.8·(fs/2)/r
    (:func:`scipy.signal.cheby1`), applied with :func:`filtfilt_matlab`, then the samples
    ``nbeg − 1, nbeg − 1 + r, …`` (0-based) with MATLAB's ``nbeg = r − (r·nout − nd)``,
    ``nout = ceil(nd/r)``, so the last input sample is always kept. Returns ``nout`` samples.
    """
    x = np.asarray(x, dtype=float)
    if isinstance(r, bool) or not isinstance(r, int | np.integer) or r < 1:
        raise DataError(f"{what}: decimation factor must be a positive integer, got {r!r}")
    r = int(r)
    if r == 1:
        return x.copy()
    b, a = _cheby1_decimation_filter(r)
    y = filtfilt_matlab(b, a, x, what=what)
    nd = x.size
    nout = math.ceil(nd / r)
    nbeg = r - (r * nout - nd)  # 1-based, MATLAB
    return y[nbeg - 1::r]


def butter_filtfilt(x, *, cutoff_hz: float, fs_hz: float, order: int = 4,
                    what: str = "signal") -> np.ndarray:
    """``filtfilt(butter(order, cutoff/(fs/2)), x)`` with MATLAB padding (EMPS position filter)."""
    nyq = fs_hz / 2.0
    if not (0.0 < cutoff_hz < nyq):
        raise DataError(f"{what}: Butterworth cutoff {cutoff_hz} Hz must lie between 0 and the "
                        f"Nyquist frequency {nyq:g} Hz of the log")
    b, a = _signal.butter(order, cutoff_hz / nyq)
    return filtfilt_matlab(b, a, x, what=what)


def diffcent(x, dt: float) -> np.ndarray:
    """Central-difference derivative of the EMPS scripts (``diffcent.m``, M. Gautier 1994).

    ``[x1 − x0, (x[2:] − x[:-2])/2, x[n−1] − x[n−2]] / dt``: central differences inside, one-sided
    first differences at both ends, same length as ``x``.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.size < 3:
        raise DataError(f"diffcent needs a 1-D signal of at least 3 samples, got shape {x.shape}")
    if not (dt > 0):
        raise DataError(f"diffcent: sample time must be positive, got {dt}")
    out = np.empty_like(x)
    out[0] = x[1] - x[0]
    out[1:-1] = (x[2:] - x[:-2]) / 2.0
    out[-1] = x[-1] - x[-2]
    return out / dt
