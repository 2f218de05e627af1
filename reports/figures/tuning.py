"""Figures of the "Tuning" section (``jointlab tune``, tune.json): the project's and the tuned
speed loop on one Bode plot, one Nyquist plot near −1 with the max|S| circle and one step plot
in the spec box, and the scenario envelope (|S| over the ``--robust`` scenarios and the
measured FRFs with their discs, and the same on the Nyquist plane).

Drawn from :class:`design.drive.tune_artifact.TuneCurves` (every curve is one tune stored;
nothing is recomputed). May import matplotlib (through the axes it is handed), numpy,
:mod:`design.drive.tune_artifact` and :mod:`reports.figures`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from matplotlib.patches import Circle

from design.drive.tune_artifact import LoopCurves, TuneCurves
from reports.figures import NoData, text

__all__ = ["StepPlot", "draw_tune_bode", "draw_tune_nyquist", "draw_tune_step",
           "draw_tune_envelope"]

#: colour per loop: the project's grey, the tuned blue; measured lines red
_COLOUR = {"project": "0.45", "tuned": "#1f4e79"}
_MEASURED = "#c0392b"
#: the Nyquist window around −1 (half-width)
_WINDOW = 2.5


def _both(c: TuneCurves) -> tuple[LoopCurves, LoopCurves]:
    if not c.tuned.omega:
        raise NoData("tune.json stores no loop curves")
    return c.project, c.tuned


def _label(loop: LoopCurves) -> str:
    g = loop.gains
    return text(f"{loop.label} (k = {g.k:.3g}, i = {g.i:.3g}"
                + (f", {len(loop.filters)} filter(s)" if loop.filters else "") + ")")


def _phase(L: np.ndarray) -> np.ndarray:
    """Unwrapped phase in degrees, on the branch that starts within (−360°, 0°]."""
    ph = np.degrees(np.unwrap(np.angle(L)))
    return ph - 360.0 * np.ceil(ph[0] / 360.0) if ph.size else ph


def draw_tune_bode(axes, c: TuneCurves) -> None:
    """|L| and ∠L of the discrete open loops (solid; continuous dashed) of the project's and
    the tuned controller, and the measured loops C·Ĝ of the tuned controller (dots)."""
    ax_m, ax_p = axes
    for loop in _both(c):
        w = np.asarray(loop.omega)
        col = _COLOUR[loop.label]
        for L, ls, label in ((np.asarray(loop.discrete), "-", _label(loop)),
                             (np.asarray(loop.continuous), "--", None)):
            lw = 1.4 if ls == "-" else 0.9
            ax_m.semilogx(w, 20 * np.log10(np.abs(L)), color=col, ls=ls, lw=lw, label=label)
            ax_p.semilogx(w, _phase(L), color=col, ls=ls, lw=lw)
    for m in c.measured:
        L = np.asarray(m.after)
        w = np.asarray(m.omega)
        ax_m.semilogx(w, 20 * np.log10(np.abs(L)), ".", color=_MEASURED, ms=2.5,
                      label=text(f"measured C·Ĝ ({m.name}), tuned"))
        ax_p.semilogx(w, _phase(L), ".", color=_MEASURED, ms=2.5)
    ax_m.axhline(0, color="0.3", lw=0.7)
    lo, hi = ax_p.get_ylim()
    for k in range(-6, 3):
        if lo <= -180 + 360 * k <= hi:
            ax_p.axhline(-180 + 360 * k, color="0.3", lw=0.7)
    ax_m.set_ylabel("|L| [dB]")
    ax_p.set_ylabel("∠L [deg]")
    ax_p.set_xlabel("ω [rad/s]")
    ax_m.legend(loc="lower left", frameon=False, fontsize=6.5)


def _critical(ax, ms: float) -> None:
    """The point −1, the unit circle and the max|S| disc around −1 (radius 1/Ms: inside it
    |S| > Ms), and the window around −1."""
    ax.add_patch(Circle((-1.0, 0.0), 1.0 / ms, color="#c0392b", alpha=0.12, lw=0))
    ax.add_patch(Circle((-1.0, 0.0), 1.0 / ms, fill=False, color="#c0392b", lw=0.8, ls="--",
                        label=f"|S| = {ms:g}"))
    t = np.linspace(0, 2 * np.pi, 200)
    ax.plot(np.cos(t), np.sin(t), color="0.3", lw=0.5)
    ax.plot([-1], [0], marker="+", color="k", ms=9, mew=1.4)
    ax.set_xlim(-1 - _WINDOW, -1 + _WINDOW)
    ax.set_ylim(-_WINDOW, _WINDOW)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("Re L")
    ax.set_ylabel("Im L")


def _near(L: np.ndarray) -> np.ndarray:
    """``L`` with the points far outside the window set to NaN (the low frequencies, where
    the integrator makes |L| huge, would stretch nothing but cost SVG size)."""
    return np.where(np.abs(L + 1) <= 3 * _WINDOW, L, np.nan)


def draw_tune_nyquist(ax, c: TuneCurves) -> None:
    """The discrete open loops of the project's and the tuned controller near −1, with the
    disc that max|S| ≤ Ms excludes."""
    for loop in _both(c):
        L = _near(np.asarray(loop.discrete))
        ax.plot(L.real, L.imag, color=_COLOUR[loop.label], lw=1.3, label=_label(loop))
    _critical(ax, c.modulus_margin_max)
    ax.legend(loc="upper right", frameon=False, fontsize=6.5)


@dataclass(frozen=True)
class StepPlot:
    """The curves and the step spec box (None: that spec is not set): the largest overshoot
    (fraction) and the settling time (s) in its 5 % band."""

    curves: TuneCurves
    overshoot_max: float | None
    settling_time_max_s: float | None
    band: float = 0.05


def draw_tune_step(ax, data: StepPlot) -> None:
    """The closed-loop unit steps of both loops, discrete (held) and continuous (dashed), in
    the spec box (overshoot and settling band shaded outside)."""
    drawn = 0
    t_max = 0.0
    for loop in _both(data.curves):
        col = _COLOUR[loop.label]
        if loop.step_discrete is not None:
            ax.step(loop.step_discrete.t, loop.step_discrete.y, where="post", color=col,
                    lw=1.3, label=_label(loop) + ", discrete")
            t_max = max(t_max, loop.step_discrete.t[-1])
            drawn += 1
        if loop.step_continuous is not None:
            ax.plot(loop.step_continuous.t, loop.step_continuous.y, color=col, ls="--", lw=0.9)
            drawn += 1
    if not drawn:
        raise NoData("neither closed loop is stable: no step response")
    ax.axhline(1.0, color="0.3", lw=0.7)
    y0, y1 = ax.get_ylim()
    if data.overshoot_max is not None:
        top = 1.0 + data.overshoot_max
        y1 = max(y1, top + 0.05)
        ax.axhspan(top, y1, color="#c0392b", alpha=0.10, lw=0)
        ax.axhline(top, color="#c0392b", lw=0.8, ls="--", label="overshoot limit")
    if data.settling_time_max_s is not None:
        ts = data.settling_time_max_s
        end = max(t_max, ts)
        ax.fill_between([ts, end], [y0, y0], [1 - data.band] * 2, color="#c0392b", alpha=0.10,
                        lw=0)
        ax.fill_between([ts, end], [1 + data.band] * 2, [y1, y1], color="#c0392b",
                        alpha=0.10, lw=0)
        ax.axvline(ts, color="#c0392b", lw=0.8, ls=":", label=f"settling limit {ts:g} s")
    ax.set_ylim(y0, y1)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("ω / ω_ref")
    ax.legend(loc="lower right", frameon=False, fontsize=6.5)


def _disc_peak(L: np.ndarray, r: np.ndarray) -> np.ndarray:
    """The largest |S| over each line's disc: 1/(|1 + L| − r) (inf where the disc reaches
    −1)."""
    gap = np.abs(1 + L) - r
    return np.where(gap > 0, 1.0 / np.maximum(gap, 1e-300), np.inf)


def draw_tune_envelope(axes, c: TuneCurves) -> None:
    """Left: |S| of the tuned loop on the model (discrete), its band over the ``--robust``
    scenarios and the largest |S| over each measured line's disc, the project's worst case
    dashed, and the bound Ms. Right: the same scenarios on the Nyquist plane near −1 (thin),
    the measured loop with its discs and the tuned model loop."""
    ax_s, ax_n = axes
    _project, tuned = _both(c)
    w = np.asarray(tuned.omega)
    ax_s.loglog(w, 1 / np.abs(1 + np.asarray(tuned.discrete)), color=_COLOUR["tuned"], lw=1.3,
                label="tuned, model")
    for band in c.scenarios:
        col = _COLOUR.get(band.label, "0.5")
        bw = np.asarray(band.omega)
        if band.label == "tuned":
            ax_s.fill_between(bw, band.s_min, band.s_max, color=col, alpha=0.3, lw=0.6,
                              edgecolor=col, label=f"tuned, band of {band.count} scenarios")
            for L in band.nyquist:
                z = _near(np.asarray(L))
                ax_n.plot(z.real, z.imag, color=col, lw=0.4, alpha=0.5)
        else:
            ax_s.loglog(bw, band.s_max, color=col, lw=0.9, ls="--",
                        label=f"{band.label}, worst of {band.count} scenarios")
    for m in c.measured:
        om = np.asarray(m.omega)
        ax_s.loglog(om, _disc_peak(np.asarray(m.after), np.asarray(m.radius_after)), ".",
                    color=_MEASURED, ms=2.5, label=text(f"tuned, measured {m.name} (disc)"))
        ax_s.loglog(om, _disc_peak(np.asarray(m.before), np.asarray(m.radius_before)), "x",
                    color="0.55", ms=2.0, mew=0.6, label=text(f"project, measured {m.name}"))
        L, r = np.asarray(m.after), np.asarray(m.radius_after)
        near = np.abs(L + 1) <= _WINDOW * 1.5
        for z, rr in zip(L[near], r[near], strict=True):
            ax_n.add_patch(Circle((z.real, z.imag), rr, color=_MEASURED, alpha=0.15, lw=0))
        ax_n.plot(L.real, L.imag, color=_MEASURED, lw=0.8, marker=".", ms=2,
                  label=text(f"measured C·Ĝ ({m.name})"))
    if not c.scenarios and not c.measured:
        raise NoData("no scenarios: tuned without --robust and without a measured FRF")
    ax_s.axhline(c.modulus_margin_max, color="#c0392b", lw=0.8, ls="--",
                 label=f"bound {c.modulus_margin_max:g}")
    lo, hi = ax_s.get_ylim()
    ax_s.set_ylim(max(lo, 0.05), min(max(hi, 1.5 * c.modulus_margin_max), 20.0))
    ax_s.set_xlabel("ω [rad/s]")
    ax_s.set_ylabel("|S| (discrete)")
    # below the axes: the curves fill the plot from low |S| to the bound
    ax_s.legend(loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2, frameon=False,
                fontsize=6)
    L = _near(np.asarray(tuned.discrete))
    ax_n.plot(L.real, L.imag, color=_COLOUR["tuned"], lw=1.3, label="tuned, model")
    _critical(ax_n, c.modulus_margin_max)
    ax_n.legend(loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2, frameon=False,
                fontsize=6)
