"""Control-design figures: Bode with margins (Figs. 5.11, 5.13 left), root locus with the
forbidden region (Fig. 5.13 right), step responses against their spec boxes (Fig. 5.12(b)),
the (k_τ, i_τ) stability region (Section 5.3.2, Routh–Hurwitz), impedance envelopes with the
passivity bound (Fig. 5.14), the position PD's gain grid (Section 5.3.3).

Inputs are the design's result objects (:class:`design.drive.loopresult.LoopResult`,
:class:`design.drive.position.PositionResult`, :class:`design.drive.routh_region.StabilityRegion`,
read back from design.json). Every curve is one the design step stored (``report.bode``,
``report.step``,
``report.root_locus``); margins, crossovers and poles are the design step's verdicts. Nothing is
recomputed here. May import matplotlib (through the caller's axes), numpy, :mod:`design` result
types and :mod:`reports.figures`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from design.drive.artifacts import LoopDesign
from design.drive.loopresult import LoopResult, TorqueReport
from design.drive.position import PositionResult
from design.drive.routh_region import StabilityRegion
from design.drive.speccheck import SpecCheck
from design.drive.stability import LoopVerdict
from reports.figures import NoData, text

# ---- what a figure draws -------------------------------------------------------------------


def _floats(values) -> np.ndarray:
    return np.asarray([math.nan if v is None else v for v in values], float)


def _firmware(loop: LoopResult) -> LoopResult | None:
    return loop.firmware if isinstance(loop, LoopDesign) else None


def bode_curves(loop: LoopResult, prefix: str = "") -> list[tuple]:
    """``(label, ω, dB, deg, verdict)`` of the stored Bode curves of ``loop`` (continuous,
    discrete), labelled ``prefix`` + the domain."""
    bode = loop.report.bode if loop.report is not None else None
    if bode is None:
        return []
    return [(f"{prefix}{tag}", np.asarray(c.omega), np.asarray(c.magnitude_db),
             np.asarray(c.phase_deg), v)
            for tag, c, v in (("continuous", bode.continuous, loop.verdict.continuous),
                              ("discrete", bode.discrete, loop.verdict.discrete))
            if len(c.omega)]


def step_series(loop: LoopResult, prefix: str = "") -> list[tuple[str, list, list, bool]]:
    """``(label, t, y, discrete)`` of the stored step responses of ``loop``."""
    step = loop.report.step if loop.report is not None else None
    if step is None:
        return []
    return [(f"{prefix}{tag}", list(c.t), list(c.y), disc)
            for tag, c, disc in (("continuous", step.continuous, False),
                                 ("discrete", step.discrete, True))
            if c is not None and len(c.t)]


# ---- Bode (Figs. 5.11, 5.13 left) ----------------------------------------------------------

#: line styles of the Bode and step curves by label keyword (designed solid, firmware dashed)
_STYLE = {"continuous": ("black", "-"), "discrete": ("#c0392b", "-"),
          "firmware continuous": ("0.5", "--"), "firmware discrete": ("#1f4e79", "--")}
_COLOURS = ["black", "#c0392b", "0.55", "#1f4e79", "#2e8b57", "#d68910"]


def _style(label: str, i: int) -> tuple[str, str]:
    key = str(label).lower().replace("designed ", "").replace("(", "").replace(")", "").strip()
    return _STYLE.get(key, (_COLOURS[i % len(_COLOURS)], "-" if i < 2 else "--"))


def draw_bode(axes, loop: LoopResult) -> None:
    """Magnitude (dB) and phase (deg) of the loop's open loops (and of its firmware gains',
    dashed); gain crossovers (dashed vertical), phase margins (bar from the curve to −180°,
    with the value) and phase crossovers (upper/lower gain margin) from the stored verdicts."""
    ax_m, ax_p = axes[0], axes[1]
    curves = bode_curves(loop)
    fw = _firmware(loop)
    if fw is not None:
        curves += bode_curves(fw, "firmware ")
    if not curves:
        raise NoData("no Bode curves stored (the loop was evaluated without report data)")
    for i, (label, w, db, ph, verdict) in enumerate(curves):
        c, ls = _style(label, i)
        ax_m.semilogx(w, db, color=c, ls=ls, label=text(label))
        ax_p.semilogx(w, ph, color=c, ls=ls)
        _mark_margins(ax_m, ax_p, verdict, c, curve=(w, ph), label=label)
    ax_m.axhline(0, color="0.4", lw=0.7)
    lim = ax_p.get_ylim()
    for k in range(-8, 4):
        if lim[0] <= -180 + 360 * k <= lim[1]:
            ax_p.axhline(-180 + 360 * k, color="0.4", lw=0.7)
    ax_m.set_ylabel("|L| [dB]")
    ax_p.set_ylabel("∠L [deg]")
    ax_p.set_xlabel("ω [rad/s]")
    ax_m.legend(loc="lower left", frameon=False, fontsize=7)


def _on_curve(phase, w, curve) -> float:
    """``phase`` shifted by a multiple of 360° to the curve's branch at ``w`` (verdicts may
    report a discrete loop's phase on another branch, e.g. +237° for −123°)."""
    if curve is None or not len(curve[0]):
        return phase
    ref = float(np.interp(math.log(w), np.log(curve[0]), curve[1]))
    return phase - 360.0 * round((phase - ref) / 360.0)


def _corner_text(ax, text_: str, colour) -> None:
    """Stack a margin label in the axes' upper-right corner (several curves' margins would
    overlap at their nearly equal crossover frequencies)."""
    n = getattr(ax, "_jl_labels", 0)
    ax.text(0.99, 0.96 - 0.085 * n, text_, transform=ax.transAxes, ha="right", va="top",
            fontsize=7, color=colour,
            bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.7, "pad": 0.6})
    ax._jl_labels = n + 1


def _mark_margins(ax_m, ax_p, verdict: LoopVerdict, colour, *, curve=None,
                  label: str = "") -> None:
    """Crossovers as dashed verticals, φ_M as a bar from the curve to −180° (on the curve's
    branch), phase crossovers as dotted verticals; the values stacked in the corners."""
    tag = f" ({label})" if label else ""
    for gc in verdict.gain_crossovers:
        w, pm = gc.omega_rad_s, gc.phase_margin_deg
        if not (w > 0 and math.isfinite(w)):
            continue
        for ax in (ax_m, ax_p):
            ax.axvline(w, color=colour, ls="--", lw=0.8)
        ph = _on_curve(gc.phase_deg, w, curve)
        ax_p.plot([w, w], [ph - pm, ph], color=colour, lw=2.2, solid_capstyle="butt")
        _corner_text(ax_p, f"φ_M = {pm:.1f}° at {w:.3g} rad/s{tag}", colour)
    for pc in verdict.phase_crossovers:
        w, gm = pc.omega_rad_s, pc.margin_db
        if not (w > 0 and math.isfinite(w)) or pc.kind == "none":
            continue
        ax_m.axvline(w, color=colour, ls=":", lw=0.8)
        if math.isfinite(gm):
            _corner_text(ax_m, f"{pc.kind} GM {gm:.1f} dB at {w:.3g} rad/s{tag}", colour)


# ---- root locus (Fig. 5.13 right) ----------------------------------------------------------


def draw_root_locus(ax, loop: LoopResult, *, zoom: bool = False) -> None:
    """The stored locus branches, open-loop poles (×) and zeros (○), the closed-loop poles of
    the design (■) and the forbidden region shaded (right half plane, or outside the unit
    circle for a discrete loop, plus the settling-time bound ``Re s > −ln(1/band)/t_s`` where
    the design stored it); ``zoom``: the poles that shape the response (within 5·ω_C)."""
    rl = loop.report.root_locus if loop.report is not None else None
    if rl is None or not rl.branches:
        raise NoData("no root locus stored (the loop was evaluated without report data)")
    for b in rl.branches:
        z = np.asarray(b, complex)
        ax.plot(z.real, z.imag, "-", color="#1f4e79", lw=1.0)
    verdict = loop.verdict.continuous
    ol_p, ol_z, cl = rl.open_loop_poles, rl.open_loop_zeros, verdict.closed_loop_poles
    if ol_p:
        ax.plot([z.real for z in ol_p], [z.imag for z in ol_p], "x", color="black", ms=7,
                mew=1.5, label="open-loop poles")
    if ol_z:
        ax.plot([z.real for z in ol_z], [z.imag for z in ol_z], "o", mfc="none",
                color="black", ms=7, label="open-loop zeros")
    if cl:
        ax.plot([z.real for z in cl], [z.imag for z in cl], "s", color="#c0392b", ms=5,
                label="closed-loop poles")
    marked = [z for z in list(ol_p) + list(ol_z) + list(cl) if np.isfinite(z)]
    if marked and zoom and not rl.dt:
        # zoom on the marked poles and zeros: far locus branches would flatten the picture;
        # with a known crossover, on the poles within 5·ω_C (the ones that shape the response)
        r = 1.6 * max(max(abs(z) for z in marked), 1e-9)
        wc = verdict.crossover_frequency_rad_s
        near = [abs(z) for z in marked if wc and abs(z) <= 5 * wc]
        if near:
            r = 1.6 * max(max(near), wc)
        ax.set_xlim(-r, 0.25 * r)
        ax.set_ylim(-r, r)
    frp = loop.report.forbidden_real_part if isinstance(loop.report, TorqueReport) else None
    _forbidden(ax, None if frp is None else -frp, rl.dt)
    ax.set_xlabel("Re")
    ax.set_ylabel("Im")
    ax.legend(loc="upper left", frameon=False, fontsize=7)


def draw_root_locus_pair(axes, loop: LoopResult) -> None:
    """Fig. 5.13 (right): the whole locus (left) and the dominant region, the poles within
    5·ω_C (right)."""
    draw_root_locus(axes[0], loop)
    draw_root_locus(axes[1], loop, zoom=True)
    axes[0].set_title("whole locus", fontsize=8.5)
    axes[1].set_title("dominant poles (|s| ≤ 5·ω_C)", fontsize=8.5)
    if axes[1].get_legend() is not None:
        axes[1].get_legend().remove()


def _forbidden(ax, min_decay_rate: float | None, dt) -> None:
    xl, yl = ax.get_xlim(), ax.get_ylim()
    if dt:
        th = np.linspace(0, 2 * np.pi, 400)
        ax.plot(np.cos(th), np.sin(th), color="0.3", lw=0.8)
        ax.set_aspect("equal", adjustable="datalim")
        return
    right = max(xl[1], abs(xl[0]) * 0.05)
    ax.axvspan(0, right, color="#c0392b", alpha=0.10, lw=0, label="forbidden region")
    if min_decay_rate and min_decay_rate > 0:
        ax.axvspan(-min_decay_rate, 0, color="#c0392b", alpha=0.06, lw=0)
    ax.set_xlim(xl[0], right)
    ax.set_ylim(*yl)
    ax.axvline(0, color="0.3", lw=0.8)


# ---- step response against the spec box (Fig. 5.12(b)) -----------------------------------


def spec_limits(specs: tuple[SpecCheck, ...]) -> dict[str, float]:
    """Overshoot (fraction), settling time (s) and rise time from a loop's specs, by name."""
    out = {}
    for s in specs:
        name, req = s.name.lower(), s.required
        if not isinstance(req, float):
            continue
        if "overshoot" in name:
            out["overshoot"] = req / 100 if s.unit == "%" else req
        elif "settling" in name:
            out["settling_time_s"] = req / 1000 if s.unit == "ms" else req
        elif "rise" in name:
            out["rise_time_s"] = req
    return out


def draw_step(ax, loop: LoopResult) -> None:
    """Closed-loop unit steps, continuous and discrete (and those of the firmware gains,
    dashed), inside the spec box: the forbidden area above ``1 + overshoot_max`` and outside
    the settling band after ``settling_time_max_s`` is shaded. The box is the one the design
    stored with the curves, else read from the loop's specs."""
    series = step_series(loop)
    fw = _firmware(loop)
    if fw is not None:
        series += step_series(fw, "firmware ")
    if not series:
        raise NoData("no step responses stored")
    tmax = 0.0
    for i, (label, t, y, disc) in enumerate(series):
        c, ls = _style(label, i)
        if disc:
            ax.step(t, y, where="post", lw=1.1, color=c, ls=ls, label=text(label))
        else:
            ax.plot(t, y, lw=1.4, color=c, ls=ls, label=text(label))
        tmax = max(tmax, t[-1])
    sm = loop.verdict.continuous.step
    yss = (sm.steady_state if sm is not None else None) or 1.0
    band = (sm.settling_band if sm is not None else None) or 0.05
    lim = spec_limits(loop.specs)
    box = loop.report.step.box
    if box is not None:
        lim["overshoot"] = box.overshoot_max
        lim["settling_time_s"] = box.settling_time_max_s
        band = box.band or band
    ax.axhline(yss, color="0.3", lw=0.7, ls="-")
    if "overshoot" in lim:
        top = yss * (1 + lim["overshoot"])
        ax.axhspan(top, max(top, ax.get_ylim()[1]) + 0.05 * abs(yss), color="#c0392b",
                   alpha=0.10, lw=0)
        ax.axhline(top, color="#c0392b", lw=0.8, ls="--", label="overshoot limit")
    if "settling_time_s" in lim:
        ts = lim["settling_time_s"]
        lo, hi = yss * (1 - band), yss * (1 + band)
        y0, y1 = ax.get_ylim()
        ax.fill_between([ts, max(tmax, ts)], [y0, y0], [lo, lo], color="#c0392b", alpha=0.10,
                        lw=0)
        ax.fill_between([ts, max(tmax, ts)], [hi, hi], [y1, y1], color="#c0392b", alpha=0.10,
                        lw=0)
        ax.axvline(ts, color="#c0392b", lw=0.8, ls=":", label=f"settling limit {ts:g} s")
        ax.set_ylim(y0, y1)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("output / reference")
    ax.legend(loc="lower right", frameon=False, fontsize=7)


# ---- (k_τ, i_τ) stability region (Section 5.3.2) -------------------------------------------


@dataclass(frozen=True)
class GainPoint:
    """A PI gain pair marked in the stability region (``stable`` None: the design's own)."""

    k: float
    i: float
    label: str
    stable: bool | None = None


@dataclass(frozen=True)
class RegionPlot:
    """The stored (k, i) region and the gain pairs to mark in it (the design's first)."""

    region: StabilityRegion
    points: tuple[GainPoint, ...] = ()


def draw_stability_region(ax, data: RegionPlot) -> None:
    """Stable set of PI gains from the closed-loop poles (Routh–Hurwitz cross-checked): for
    each ``k`` the stable ``i`` from ``i_min`` up to ``i_upper``; the gains marked."""
    reg = data.region
    if not reg.k:
        raise NoData("empty stability region")
    k, imax = np.asarray(reg.k, float), _floats(reg.i_upper)
    if any(len(row) > 1 for row in reg.intervals):
        # several stable i-intervals at some k: drawn per k (bars), not joined across k
        unlabelled = True
        for kk, row in zip(k, reg.intervals, strict=True):
            for lo_m, hi_m in row:
                if math.isfinite(lo_m) and math.isfinite(hi_m):
                    ax.vlines(kk, lo_m, hi_m, color="#2e8b57", alpha=0.45, lw=5,
                              label="stable" if unlabelled else None)
                    unlabelled = False
    else:
        ax.fill_between(k, [reg.i_min] * len(k), imax, color="#2e8b57", alpha=0.25, lw=0,
                        label="stable")
    ax.plot(k, imax, color="#2e8b57", lw=1.2)
    top = max((v for v in imax if math.isfinite(v)), default=None)
    if top is None or reg.i_max < 3 * top:
        ax.axhline(reg.i_max, color="0.5", ls=":", lw=0.8, label="scan limit")
    for p in data.points:
        ax.plot(p.k, p.i, "o" if p.stable is not False else "X", ms=7,
                color="black" if p.stable is not False else "#c0392b", label=text(p.label))
    ax.set_xlabel("k_τ")
    ax.set_ylabel("i_τ [1/s]")
    ax.legend(loc="upper left", frameon=False)


# ---- impedance (Fig. 5.14) -----------------------------------------------------------------


@dataclass(frozen=True)
class Curve:
    """A labelled impedance magnitude on the plot's frequencies."""

    label: str
    y: tuple[float, ...]


@dataclass(frozen=True)
class Envelope:
    """A labelled range of impedance magnitudes (``lower`` … ``upper``)."""

    label: str
    lower: tuple[float, ...]
    upper: tuple[float, ...]


@dataclass(frozen=True)
class ImpedancePlot:
    """One impedance panel: envelopes (filled), lines (dashed) and the passivity bound (red)."""

    omega: tuple[float, ...]
    envelopes: tuple[Envelope, ...] = ()
    lines: tuple[Curve, ...] = ()
    bound: Curve | None = None


def draw_impedance(ax, data: ImpedancePlot) -> None:
    """|Z_L(jω)| envelopes (eq. (5.14)) as filled areas between ``lower`` and ``upper``, extra
    lines (e.g. the output inertia) and the passivity bound."""
    w = list(data.omega)
    if not w:
        raise NoData("no omega array")
    drawn = False
    colours = ["#1f4e79", "0.6", "#2e8b57", "#d68910"]
    for i, env in enumerate(data.envelopes):
        if len(env.lower) == len(env.upper) == len(w) and w:
            ax.fill_between(w, env.lower, env.upper, color=colours[i % 4], alpha=0.35, lw=0,
                            label=text(env.label))
            drawn = True
    for line in data.lines:
        if len(line.y) == len(w):
            ax.plot(w, line.y, "--", color="0.3", label=text(line.label))
            drawn = True
    if data.bound is not None and len(data.bound.y) == len(w):
        ax.plot(w, data.bound.y, "-", color="#c0392b", lw=1.2, label=text(data.bound.label))
        drawn = True
    if not drawn:
        raise NoData("no envelopes, lines or passivity bound")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("ω [rad/s]")
    ax.set_ylabel("|Z_L(jω)| [N·m·s/rad]")
    ax.legend(loc="upper left", frameon=False)


# ---- position PD loop over its gain grid (Section 5.3.3) ---------------------------------


def draw_gain_grid(ax, pos: PositionResult) -> None:
    """The largest real part of the closed-loop poles at every ``(k_p[a], d_p[b])`` of the
    position loop's gain grid, as a colour map over log axes with every grid point marked
    stable (✓) or unstable (✗)."""
    if not pos.k_p or not pos.d_p or len(pos.max_real_part) != len(pos.k_p):
        raise NoData("no k_p / d_p / max_real_part grid")
    z = np.array([_floats(row) for row in pos.max_real_part], float)
    lk, ld = np.log10(pos.k_p), np.log10(pos.d_p)
    im = ax.pcolormesh(_edges(ld), _edges(lk), z, cmap="viridis", shading="flat",
                       rasterized=True)
    cb = ax.figure.colorbar(im, ax=ax, shrink=0.9)
    cb.set_label("max Re(pole) [1/s]")
    for a, row in enumerate(pos.stable):
        for b_, v in enumerate(row):
            if a < len(lk) and b_ < len(ld):
                ax.text(ld[b_], lk[a], "✓" if v else "✗", ha="center", va="center",
                        fontsize=7, color="white" if v else "#c0392b")
    ax.set_xlabel("log₁₀ d_p [N·m·s/rad]")
    ax.set_ylabel("log₁₀ k_p [N·m/rad]")
    ax.grid(False)


def _edges(c: np.ndarray) -> np.ndarray:
    """Cell edges around centres ``c`` (midpoints, extrapolated at the ends)."""
    if len(c) == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = (c[1:] + c[:-1]) / 2
    return np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])
