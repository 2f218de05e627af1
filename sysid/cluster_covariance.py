"""Covariances of output-error fits whose errors are correlated over windows of a record.

Holds :func:`jackknife_covariance` (delete-one-cluster jackknife, the CR3 cluster-robust form)
and :func:`hac_covariance` (Bartlett/Newey-West sandwich on the per-time-sample scores), used by
the gray-box fit (:mod:`sysid.graybox`, whose position windows are the clusters). The plain and
per-sample Newey-West forms are in :mod:`sysid.results`. Imports numpy, scipy and
:mod:`sysid.results`.

May import: numpy, scipy, :mod:`sysid.results` and the standard library.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from sysid.results import inverse_normal_matrix

__all__ = ["jackknife_covariance", "hac_covariance"]


def jackknife_covariance(jac: np.ndarray, resid: np.ndarray,
                         clusters: Sequence[np.ndarray]) -> np.ndarray:
    """Delete-one-cluster jackknife covariance of a least-squares estimate (the CR3
    cluster-robust form), from one Gauss-Newton step per cluster.

    Leaving cluster ``c`` (row indices ``clusters[c]``) out moves the estimate by
    ``Δ_c = (JᵀJ − J_cᵀJ_c)⁻¹ J_cᵀ r_c``; the covariance is ``(C − 1)/C Σ_c (Δ_c − Δ̄)(Δ_c − Δ̄)ᵀ``.
    Unlike the plain cluster sandwich (CR1) it accounts for each cluster's own leverage,
    which matters with the few clusters (20 one-second windows) of a 20 s record.
    """
    jac = np.asarray(jac, float)
    H = jac.T @ jac
    D = []
    for rows in clusters:
        Jc = jac[rows]
        Hc = H - Jc.T @ Jc
        g = Jc.T @ resid[rows]
        try:
            D.append(np.linalg.solve(Hc, g))
        except np.linalg.LinAlgError:
            D.append(np.linalg.pinv(Hc) @ g)
    D = np.array(D)
    C = D.shape[0]
    if C < 2:
        return np.full((jac.shape[1], jac.shape[1]), np.inf)
    dev = D - D.mean(axis=0)
    return (C - 1) / C * (dev.T @ dev)


def hac_covariance(jac: np.ndarray, resid: np.ndarray, layout: Sequence[tuple[int, int]], *,
                   n_params: int, lags: int | None = None) -> tuple[np.ndarray, int]:
    """Sandwich covariance ``(JᵀJ)⁻¹ Ŝ (JᵀJ)⁻¹`` with a Newey-West (Bartlett) estimate ``Ŝ`` of
    the score covariance, and the number of lags used.

    ``layout`` gives per record ``(n_samples, n_outputs)``; the rows of ``jac``/``resid`` are
    ordered per record, per output, per sample. The score of a *time sample* is the sum over
    the outputs ``g_t = Σ_o J_{o,t} r_{o,t}`` (the outputs at one instant share the same
    error: treating them as separate observations drops their cross terms), and ``Ŝ`` is
    ``Σ_{|l| ≤ L} (1 − |l|/(L + 1)) Σ_t g_{t+l} g_tᵀ`` per record, summed over records. The
    Bartlett sum is ``Σ_t u_t u_tᵀ/(L + 1)`` of the moving sums ``u_t = Σ_{s=t}^{t+L} g_s``
    (g zero outside the record; each pair ``g_s g_{s'}ᵀ`` lies in ``L + 1 − |s − s'|`` of the
    windows): one cumulative sum and one product, O(n p²) for any L. ``lags`` (L) defaults to
    the record's position window (see :class:`GrayboxFit`) or, without windows,
    ``⌈4 (n/100)^(2/9)⌉``.
    A small-sample factor n/(n − p) is applied.
    """
    jac = np.asarray(jac, float)
    p = jac.shape[1]
    S = np.zeros((p, p))
    start, used, n_tot = 0, 0, 0
    for n, q in layout:
        blk = slice(start, start + n * q)
        start += n * q
        n_tot += n
        g = (jac[blk] * resid[blk, None]).reshape(q, n, p).sum(axis=0)
        L = lags if lags is not None else int(math.ceil(4 * (n / 100.0) ** (2.0 / 9.0)))
        L = int(min(max(L, 0), n - 1))
        used = max(used, L)
        c = np.zeros((n + 2 * L + 1, p))
        np.cumsum(g, axis=0, out=c[L + 1:n + L + 1])
        c[n + L + 1:] = c[n + L]
        u = c[L + 1:] - c[:n + L]  # u_t for t = −L … n − 1
        S += (u.T @ u) / (L + 1)
    S *= n_tot / max(n_tot - n_params, 1)
    bread = inverse_normal_matrix(jac)
    with np.errstate(invalid="ignore"):
        cov = bread @ S @ bread
    return np.where(np.isnan(cov), np.inf, cov), used
