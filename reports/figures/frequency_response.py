"""Figures of the measured frequency response section: the measured and model loop on one Bode
plot with the confidence band and the line quality (coherence or relative std), and the
Nyquist plot of L near -1 with the uncertainty discs. Drawn from
:class:`design.drive.measured.MeasuredLoopVerdict` and
:class:`sysid.frequency.response.MeasuredFRF`.

May import: numpy, matplotlib, :mod:`reports.figures` and the standard library.
"""

from __future__ import annotations

import numpy as np
from matplotlib.collections import EllipseCollection

from reports.figures import NoData, array

__all__ = ["draw_measured_bode", "draw_measured_nyquist"]


def _loops(v):
    L = np.asarray(array(v.L_re), float) + 1j * np.asarray(array(v.L_im), float)
    M = np.asarray(array(v.model_re), float) + 1j * np.asarray(array(v.model_im), float)
    return np.asarray(array(v.omega_rad_s), float), L, M, np.asarray(array(v.L_radius), float)


def draw_measured_bode(axes, data: dict) -> None:
    """``data``: {"verdict": MeasuredLoopVerdict, "frf": MeasuredFRF | None}: |L| and ∠L of the
    measured loop (with its band at the verdict's confidence) and of the model at the same
    lines; below, the squared coherence per line (Welch) or std/|Ĝ| (periodic)."""
    ax_m, ax_p, ax_q = axes
    v, frf = data["verdict"], data.get("frf")
    w, L, M, r = _loops(v)
    if w.size == 0:
        raise NoData("the measured loop has no lines")
    mag = np.abs(L)
    lo = 20 * np.log10(np.maximum(mag - r, mag * 1e-3))
    hi = 20 * np.log10(mag + r)
    pct = f"{100 * v.confidence:g} %"
    ax_m.fill_between(w, lo, hi, color="C3", alpha=0.3, lw=0, label=f"measured, {pct} band")
    ax_m.semilogx(w, 20 * np.log10(mag), color="C3", lw=1, label="measured C·Ĝ")
    ax_m.semilogx(w, 20 * np.log10(np.abs(M)), color="C0", lw=1, ls="--", label="model C·P")
    ph = np.degrees(np.unwrap(np.angle(L)))
    phm = np.degrees(np.unwrap(np.angle(M)))
    phm += 360.0 * np.round((ph[0] - phm[0]) / 360.0)
    dph = np.degrees(np.arcsin(np.minimum(r / np.maximum(mag, 1e-300), 1.0)))
    ax_p.fill_between(w, ph - dph, ph + dph, color="C3", alpha=0.3, lw=0)
    ax_p.semilogx(w, ph, color="C3", lw=1)
    ax_p.semilogx(w, phm, color="C0", lw=1, ls="--")
    for ax in (ax_m, ax_p, ax_q):
        ax.set_xscale("log")
    ax_m.axhline(0, color="k", lw=0.5)
    for k in range(int(np.floor((min(ph.min(), phm.min()) + 180) / 360)),
                   int(np.ceil((max(ph.max(), phm.max()) + 180) / 360)) + 1):
        ax_p.axhline(-180 + 360 * k, color="k", lw=0.5)
    ax_m.set_ylabel("|L| (dB)")
    ax_p.set_ylabel("∠L (deg)")
    ax_m.legend(fontsize=7)
    if frf is not None and frf.coherence is not None:
        ax_q.semilogx(array(frf.omega_rad_s), array(frf.coherence), color="C2", lw=1)
        ax_q.set_ylabel("coherence²")
        ax_q.set_ylim(0, 1.05)
    elif frf is not None:
        rel = np.asarray(array(frf.std), float) / np.maximum(np.abs(frf.G), 1e-300)
        ax_q.semilogx(array(frf.omega_rad_s), 100 * rel, color="C2", lw=1)
        ax_q.set_ylabel("std/|Ĝ| (%)")
    else:
        ax_q.text(0.5, 0.5, "no FRF in identified.json", transform=ax_q.transAxes,
                  ha="center")
    ax_q.set_xlabel("ω (rad/s)")


def draw_measured_nyquist(ax, data: dict) -> None:
    """``data``: {"verdict": MeasuredLoopVerdict}: L near -1 (the window |Re|, |Im| <= 2.5
    around it), measured with a disc per line at the verdict's confidence, the model dashed,
    the unit circle and the point -1."""
    ax = ax[0] if isinstance(ax, (list, tuple, np.ndarray)) else ax
    v = data["verdict"]
    _w, L, M, r = _loops(v)
    if L.size == 0:
        raise NoData("the measured loop has no lines")
    near = np.abs(L + 1) <= 2.5
    # the discs as one collection (a patch each cost a data-limit update and a draw call)
    ax.add_collection(EllipseCollection(2 * r[near], 2 * r[near], 0.0, units="xy",
                                        offsets=np.column_stack([L[near].real, L[near].imag]),
                                        offset_transform=ax.transData, facecolors="C3",
                                        alpha=0.15, lw=0), autolim=False)
    ax.plot(L.real, L.imag, color="C3", lw=1, marker=".", ms=2, label="measured C·Ĝ")
    ax.plot(M.real, M.imag, color="C0", lw=1, ls="--", label="model C·P")
    t = np.linspace(0, 2 * np.pi, 200)
    ax.plot(np.cos(t), np.sin(t), color="k", lw=0.5)
    ax.plot([-1], [0], marker="+", color="k", ms=10, mew=1.5)
    ax.set_xlim(-3.5, 1.5)
    ax.set_ylim(-2.5, 2.5)
    ax.set_aspect("equal")
    ax.set_xlabel("Re L")
    ax.set_ylabel("Im L")
    ax.legend(fontsize=7, loc="upper right")
