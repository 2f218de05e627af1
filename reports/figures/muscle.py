"""Virtual-muscle and bio-inspired-control figures, drawn from the result objects of
``muscle.json`` (:class:`design.bio.artifact.MuscleArtifact`): forces and curves against the
joint angle (Figs. 2.6–2.9), regions and nodes (Fig. 2.10), node prediction errors (Fig. 2.14),
stiffness surfaces (Figs. 3.11, 3.13), time series (Figs. 3.2–3.17, 4.2, 4.9, 5.16–5.22) and
phase portraits (Fig. 4.2).

Every drawer draws what the compute stage stored; the small view records here (:class:`Line`,
:class:`Panel`, :class:`Panels`, :class:`Heatmaps`, :class:`RegionSetup`, :class:`AngleCurves`)
only say which stored arrays go into which axes. Empty input raises :class:`NoData`.

May import: matplotlib (through the axes it is given), numpy, :mod:`design.muscle`,
:mod:`design.bio`, :mod:`reports.figures`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from design.bio.stability import ImpulseRun
from design.muscle.analysis import ElbowCurves
from design.muscle.nodes import NodePrediction, Regions
from design.muscle.surfaces import Grid
from reports.figures import NoData, text

#: line styles of the time-series panels
STYLES = {"dashed": "--", "dotted": ":", "line": "-"}


def _labels(ax, *, ylabel: str | None = None, title: str | None = None, **legend) -> None:
    """Axis label, title and (when a line has a label) one legend, ``legend`` its options."""
    if ylabel:
        ax.set_ylabel(text(ylabel))
    if title:
        ax.set_title(text(title))
    if ax.get_legend_handles_labels()[1]:
        ax.legend(**{"loc": "best", "frameon": False, **legend})


def _nan(values) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in values], float)


# ---- Chapter 2 ---------------------------------------------------------------------------


def draw_forces(ax, curves: ElbowCurves) -> None:
    """Fig. 2.6: the muscle forces at full activation against the joint angle."""
    x = curves.alpha
    drawn = 0
    for (name, f), colour in zip(curves.force_full_activation.items(),
                                 ("#c0392b", "#1f4e79", "black", "#2e8b57"), strict=False):
        if x and len(f) == len(x):
            ax.plot(x, f, color=colour, label=text(name))
            drawn += 1
    if not drawn:
        raise NoData("no muscle forces against alpha")
    ax.set_xlabel("joint angle α [rad]")
    ax.set_ylabel("muscle force [N]")
    ax.legend(loc="best", frameon=False)


@dataclass(frozen=True)
class AngleCurves:
    """One stored quantity of :class:`ElbowCurves` (``stiffness``, ``net_torque`` or
    ``viscosity``) against the angle, one curve per co-activation."""

    curves: ElbowCurves
    quantity: str
    ylabel: str


def draw_angle_curves(ax, data: AngleCurves) -> None:
    """Figs. 2.7–2.9: one quantity against the joint angle for every co-activation, the
    highest co-activation darkest, as the thesis draws it."""
    x = data.curves.alpha
    curves = getattr(data.curves, data.quantity)
    labels = [f"a1 = a2 = {c:.4g}" for c in data.curves.coactivation]
    drawn = 0
    for i, y in enumerate(curves):
        if x and len(y) == len(x):
            shade = 0.75 - 0.65 * i / max(len(curves) - 1, 1)
            ax.plot(x, y, color=(0.1 * shade, 0.35 + 0.4 * shade, 0.1 * shade),
                    label=text(labels[i]) if i < len(labels) else None)
            drawn += 1
    if not drawn:
        raise NoData("no alpha and curves of matching length")
    ax.set_xlabel("joint angle α [rad]")
    _labels(ax, ylabel=data.ylabel)


@dataclass(frozen=True)
class RegionSetup:
    """One setup of Fig. 2.10: its label, its regions and the stiffness nodes to mark."""

    label: str
    regions: Regions
    nodes: tuple[float, ...] = ()


def draw_regions(ax, setups: tuple[RegionSetup, ...]) -> None:
    """Fig. 2.10 (regions): the active range of every muscle's force-length curve as a bar
    over the joint angle, region 1 (where all overlap) shaded and the stiffness nodes marked."""
    y = 0
    ticks, labels = [], []
    colours = ("#c0392b", "#1f4e79", "black", "#2e8b57")
    for s in setups:
        rngs = s.regions.active_ranges
        if not rngs:
            continue
        r1 = s.regions.region_1
        top = y + len(rngs) - 0.5
        if r1 is not None:
            ax.fill_between(r1, [y - 0.5] * 2, [top] * 2, color="#2e8b57", alpha=0.15, lw=0)
        for j, (lo, hi) in enumerate(rngs):
            ax.plot([lo, hi], [y, y], lw=6, color=colours[j % 4], solid_capstyle="butt")
            ticks.append(y)
            labels.append(text(f"{s.label}: M{j + 1}"))
            y += 1
        for v in s.nodes:
            ax.plot([v, v], [top - len(rngs) + 0.0, top], color="#d68910", lw=1.6, ls="--")
        y += 0.6
    if not ticks:
        raise NoData("no active ranges")
    ax.set_yticks(ticks, labels, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("joint angle α [rad]")
    ax.grid(axis="y", visible=False)


def draw_node_errors(axes, pred: NodePrediction) -> None:
    """Fig. 2.14: mean node-position prediction error per node for the quadratic (a) and
    spline (b) force-length curve against the Gaussian; no bar: no node pair."""
    drawn = 0
    for ax, rows, title in zip(axes, (pred.per_node_quadratic, pred.per_node_spline),
                               ("(a) quadratic", "(b) cubic spline"), strict=False):
        if not rows:
            ax.set_visible(False)
            continue
        labels = [text(r.node) for r in rows]
        vals = [r.mean_error for r in rows]
        ax.bar(range(len(vals)), [v if v is not None else 0.0 for v in vals], color="#1f4e79")
        ax.set_xticks(range(len(vals)), labels, rotation=45, ha="right", fontsize=7)
        ax.set_title(title, loc="left")
        ax.set_ylabel("mean error [rad]")
        drawn += 1
    if not drawn:
        raise NoData("no per-node errors")


# ---- stiffness surfaces -------------------------------------------------------------------


@dataclass(frozen=True)
class Heatmaps:
    """Stiffness grids ``z[angle][torque]`` (None: not reachable) over the same angles ``x``
    and torque bin centres ``y``, one panel ``(title, z)`` each, ``ncols`` panels a row."""

    x: tuple[float, ...]
    y: tuple[float, ...]
    panels: tuple[tuple[str, Grid], ...]
    ncols: int
    zlabel: str = "stiffness"


def _edges(c) -> np.ndarray:
    c = np.asarray(c, float)
    if len(c) == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = (c[1:] + c[:-1]) / 2
    return np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])


def draw_heatmaps(axes, data: Heatmaps) -> None:
    """Stiffness surfaces in top view (Figs. 3.11(b)/(e), 3.13 a/b rows); unreachable bins
    blank; one colour scale for all panels."""
    x, y = data.x, data.y
    grids = []
    for title, z in data.panels:
        if not x or not y or len(z) != len(x):
            continue
        g = np.array([_nan(row) for row in z], float)
        if g.shape == (len(x), len(y)) and np.isfinite(g).any():
            grids.append((title, g))
    if not grids:
        raise NoData("no angle × torque grids")
    vmin = min(np.nanmin(g) for _, g in grids)
    vmax = max(np.nanmax(g) for _, g in grids)
    im = None
    for ax, (title, g) in zip(axes, grids, strict=False):
        im = ax.pcolormesh(_edges(x), _edges(y), g.T, cmap="viridis", vmin=vmin, vmax=vmax,
                           shading="flat", rasterized=True)
        ax.set_title(text(title), fontsize=8)
        ax.grid(False)
    for ax in axes[len(grids):]:
        ax.set_visible(False)
    ncols = data.ncols or len(axes)
    xt = [v for v in (-1.0, 0.0, 1.0) if x[0] <= v <= x[-1]]
    yt = [v for v in (-1.0, 0.0, 1.0) if min(y) <= v <= max(y)]
    for i, ax in enumerate(axes[:len(grids)]):
        # fixed ticks, labels on the outer panels only: tick layout is most of the drawing time
        ax.set_xticks(xt)
        ax.set_yticks(yt)
        if i % ncols == 0:
            ax.set_ylabel("torque τ")
        else:
            ax.tick_params(labelleft=False)
        if i >= len(grids) - ncols:
            ax.set_xlabel("α [rad]")
        else:
            ax.tick_params(labelbottom=False)
    cb = axes[0].figure.colorbar(im, ax=list(axes), shrink=0.85)
    cb.set_label(text(data.zlabel))


# ---- time series --------------------------------------------------------------------------


@dataclass(frozen=True)
class Line:
    """One stored series (or a target level) in a panel."""

    t: tuple[float, ...]
    y: tuple[float, ...]
    label: str
    style: str = "line"
    color: str | None = None


@dataclass(frozen=True)
class Panel:
    ylabel: str
    lines: tuple[Line, ...]
    title: str | None = None


@dataclass(frozen=True)
class Panels:
    """Stacked time-series panels; ``shade`` = (t0, t1) greys an interval in every panel."""

    panels: tuple[Panel, ...]
    shade: tuple[float, float] | None = None
    xlabel: str = "t [s]"


def draw_series_panels(axes, data: Panels) -> None:
    """Time series in stacked panels (Figs. 3.2–3.17, 4.2, 4.9, 5.16–5.22); every series keeps
    its own time base."""
    drawn = 0
    for ax, panel in zip(axes, data.panels, strict=False):
        for s in panel.lines:
            if s.t and len(s.t) == len(s.y):
                ax.plot(s.t, s.y, STYLES.get(s.style, "-"), color=s.color, lw=1.1,
                        label=text(s.label) or None)
                drawn += 1
        if data.shade is not None:
            ax.axvspan(data.shade[0], data.shade[1], color="0.85", alpha=0.5, lw=0)
        _labels(ax, ylabel=panel.ylabel, title=panel.title, fontsize=7, ncols=3)
    if not drawn:
        raise NoData("no time series")
    for ax in axes[len(data.panels):]:
        ax.set_visible(False)
    axes[min(len(data.panels), len(axes)) - 1].set_xlabel(text(data.xlabel))


def draw_phase_portraits(axes, runs: tuple[ImpulseRun, ...]) -> None:
    """Fig. 4.2 (bottom): lever trajectories in the (α, ω) plane, one panel per run."""
    drawn = 0
    for ax, r in zip(axes, runs, strict=False):
        s = {x.name: x for x in r.series}
        if "alpha" not in s or "omega" not in s:
            continue
        a, w = s["alpha"].y, s["omega"].y
        if a and len(a) == len(w):
            ax.plot(a, w, color="#1f4e79", lw=1.0)
            ax.plot(a[0], w[0], "o", color="black", ms=4, label="start")
            ax.set_title(text(f"{r.label} activation"), fontsize=8.5)
            ax.set_xlabel("α [rad]")
            ax.set_ylabel("ω [rad/s]")
            drawn += 1
    if not drawn:
        raise NoData("no alpha/omega trajectories")
