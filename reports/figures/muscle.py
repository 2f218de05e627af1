"""Virtual-muscle and bio-inspired-control figures: curves against joint angle (stiffness,
viscosity, torque: Figs. 2.6–2.9, 2.11, 2.12), node prediction errors (Fig. 2.14), stiffness
surfaces (Figs. 3.11, 3.13) and controller simulations (Figs. 3.2, 3.8, 4.9).

Inputs are pieces of ``muscle.json``.
"""

from __future__ import annotations

import numpy as np

from reports.figures import NoData, array, first, num, text
from reports.figures.generic import apply_labels, draw_plot_spec, is_plot_spec


def draw_curves(ax, data: dict) -> None:
    """Curves over a common abscissa: ``{"x"|"alpha": [...], "curves": [{"y", "label"}]}``
    (or a plot spec). Node angles in ``nodes`` are marked by vertical dotted lines."""
    if is_plot_spec(data):
        draw_plot_spec(ax, data)
    else:
        x = array(first(data, "x", "alpha"))
        curves = data.get("curves") if isinstance(data, dict) else None
        drawn = 0
        for i, c in enumerate(curves or []):
            y = array(c.get("y")) if isinstance(c, dict) else array(c)
            if x and y and len(x) == len(y):
                lab = c.get("label") if isinstance(c, dict) else None
                ax.plot(x, y, label=text(lab) if lab is not None else None,
                        color=f"{0.15 + 0.6 * i / max(len(curves) - 1, 1):.2f}"
                        if data.get("greyscale") else None)
                drawn += 1
        if not drawn:
            raise NoData("no x and curves")
        apply_labels(ax, data)
    for a in (data.get("nodes") or []) if isinstance(data, dict) else []:
        v = num(a.get("alpha") if isinstance(a, dict) else a)
        if v is not None:
            ax.axvline(v, color="#c0392b", ls=":", lw=1.0)


def draw_node_errors(axes, data: dict) -> None:
    """Fig. 2.14: mean node-position prediction error per node for the quadratic (a) and
    spline (b) force-length curve against the Gaussian; missing bars: node does not exist."""
    drawn = 0
    for ax, key, title in zip(axes, ("per_node_quadratic", "per_node_spline"),
                              ("(a) quadratic", "(b) cubic spline"), strict=False):
        rows = data.get(key) if isinstance(data, dict) else None
        if not isinstance(rows, list) or not rows:
            ax.set_visible(False)
            continue
        labels = [text(r.get("node", i)) for i, r in enumerate(rows) if isinstance(r, dict)]
        vals = [num(r.get("mean_error")) for r in rows if isinstance(r, dict)]
        ax.bar(range(len(vals)), [v if v is not None else 0.0 for v in vals], color="#1f4e79")
        ax.set_xticks(range(len(vals)), labels, rotation=45, ha="right", fontsize=7)
        ax.set_title(title, loc="left")
        ax.set_ylabel("mean error [rad]")
        drawn += 1
    if not drawn:
        raise NoData("no per_node_quadratic/per_node_spline lists")


def draw_surface(ax, data: dict) -> None:
    """A stiffness (or activation) surface ``z[i][j]`` over ``x[j]`` (angle) and ``y[i]``
    (torque) as filled contours with a colour bar (the top views of Figs. 3.11, 3.13)."""
    x, y = array(data.get("x")), array(data.get("y"))
    z = data.get("z")
    if not x or not y or not isinstance(z, list) or len(z) != len(y):
        raise NoData("no x/y/z grid")
    try:
        zz = np.array([[np.nan if v is None else float(v) for v in row] for row in z])
    except (TypeError, ValueError):
        raise NoData("z is not a numeric grid") from None
    if zz.shape != (len(y), len(x)) or not np.isfinite(zz).any():
        raise NoData(f"z has shape {zz.shape}, expected {(len(y), len(x))}")
    cs = ax.contourf(x, y, np.ma.masked_invalid(zz), levels=14, cmap="viridis")
    cb = ax.figure.colorbar(cs, ax=ax, shrink=0.9)
    cb.set_label(text(data.get("zlabel", "")))
    apply_labels(ax, {k: data.get(k) for k in ("xlabel", "ylabel", "title")})


def draw_simulation(axes, data: dict) -> None:
    """A controller simulation: one axes per panel ``{"t", "panels": [{"ylabel", "series":
    [{"y", "label"}]}]}`` (Figs. 3.2, 3.8, 4.9)."""
    t = array(data.get("t")) if isinstance(data, dict) else None
    panels = data.get("panels") if isinstance(data, dict) else None
    if not t or not isinstance(panels, list) or not panels:
        raise NoData("no t / panels")
    drawn = 0
    for ax, panel in zip(axes, panels, strict=False):
        for s in panel.get("series") or [] if isinstance(panel, dict) else []:
            y = array(s.get("y")) if isinstance(s, dict) else None
            if y and len(y) == len(t):
                ax.plot(t, y, "--" if s.get("style") == "dashed" else "-",
                        label=text(s.get("label", "")) or None)
                drawn += 1
        apply_labels(ax, {"ylabel": panel.get("ylabel"), "title": panel.get("title")})
    if not drawn:
        raise NoData("no series matching t")
    axes[min(len(panels), len(axes)) - 1].set_xlabel("t [s]")


# ---- muscle.json pieces as written by design.muscle / design.bio -------------------------


def _grid(z) -> np.ndarray:
    try:
        return np.array([[np.nan if num(v) is None else num(v) for v in row] for row in z],
                        float)
    except TypeError:
        raise NoData("not a numeric grid") from None


def _edges(c) -> np.ndarray:
    c = np.asarray(c, float)
    if len(c) == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = (c[1:] + c[:-1]) / 2
    return np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])


def draw_angle_curves(ax, data: dict) -> None:
    """One quantity against the joint angle for every co-activation (Figs. 2.7–2.9):
    ``{"alpha": [n], "curves": [[n], ...], "labels": [...], "ylabel", "title"}``; the
    highest co-activation darkest, as the thesis draws it."""
    x = array(data.get("alpha"))
    curves = data.get("curves") or []
    labels = data.get("labels") or []
    drawn = 0
    for i, c in enumerate(curves):
        y = array(c)
        if x and y and len(y) == len(x):
            shade = 0.75 - 0.65 * i / max(len(curves) - 1, 1)
            ax.plot(x, y, color=(0.1 * shade, 0.35 + 0.4 * shade, 0.1 * shade),
                    label=text(labels[i]) if i < len(labels) else None)
            drawn += 1
    if not drawn:
        raise NoData("no alpha and curves of matching length")
    ax.set_xlabel("joint angle α [rad]")
    apply_labels(ax, {"ylabel": data.get("ylabel"), "title": data.get("title")})


def draw_forces(ax, data: dict) -> None:
    """Fig. 2.6: the two muscle forces at full activation against the joint angle."""
    x = array(data.get("alpha"))
    forces = data.get("forces") if isinstance(data.get("forces"), dict) else {}
    drawn = 0
    for (name, f), colour in zip(forces.items(), ("#c0392b", "#1f4e79", "black", "#2e8b57"),
                                 strict=False):
        y = array(f)
        if x and y and len(y) == len(x):
            ax.plot(x, y, color=colour, label=text(name))
            drawn += 1
    if not drawn:
        raise NoData("no muscle forces against alpha")
    ax.set_xlabel("joint angle α [rad]")
    ax.set_ylabel("muscle force [N]")
    ax.legend(loc="best", frameon=False)


def draw_regions(ax, data: dict) -> None:
    """Fig. 2.10 (regions): the active range of every muscle's force-length curve as a bar
    over the joint angle, region 1 (where all overlap) shaded and the stiffness nodes marked:
    ``{"setups": [{"label", "active_ranges": [[lo, hi], ...], "region_1": [lo, hi],
    "nodes": [alpha, ...]}]}``."""
    setups = [s for s in data.get("setups") or [] if isinstance(s, dict)]
    y = 0
    ticks, labels = [], []
    colours = ("#c0392b", "#1f4e79", "black", "#2e8b57")
    for s in setups:
        rngs = [r for r in s.get("active_ranges") or [] if array(r) and len(r) == 2]
        if not rngs:
            continue
        r1 = array(s.get("region_1"))
        top = y + len(rngs) - 0.5
        if r1 and len(r1) == 2:
            ax.fill_between(r1, [y - 0.5] * 2, [top] * 2, color="#2e8b57", alpha=0.15, lw=0)
        for j, (lo, hi) in enumerate(rngs):
            ax.plot([lo, hi], [y, y], lw=6, color=colours[j % 4], solid_capstyle="butt")
            ticks.append(y)
            labels.append(text(f"{s.get('label', '')}: M{j + 1}"))
            y += 1
        for a in s.get("nodes") or []:
            v = num(a)
            if v is not None:
                ax.plot([v, v], [top - len(rngs) + 0.0, top], color="#d68910", lw=1.6,
                        ls="--")
        y += 0.6
    if not ticks:
        raise NoData("no active ranges")
    ax.set_yticks(ticks, labels, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("joint angle α [rad]")
    ax.grid(axis="y", visible=False)


def draw_heatmaps(axes, data: dict) -> None:
    """Stiffness surfaces in top view (Figs. 3.11(b)/(e), 3.13 a/b rows): ``{"x": angles,
    "y": torques, "panels": [{"title", "z": [[value per torque] per angle]}], "zlabel"}``;
    unreachable bins (None) blank; one colour scale for all panels."""
    x, y = array(data.get("x")), array(data.get("y"))
    panels = [p for p in data.get("panels") or [] if isinstance(p, dict)]
    grids = []
    for p in panels:
        z = p.get("z")
        if not x or not y or not isinstance(z, list) or len(z) != len(x):
            continue
        g = _grid(z)
        if g.shape == (len(x), len(y)) and np.isfinite(g).any():
            grids.append((p, g))
    if not grids:
        raise NoData("no angle × torque grids")
    vmin = min(np.nanmin(g) for _, g in grids)
    vmax = max(np.nanmax(g) for _, g in grids)
    im = None
    for ax, (p, g) in zip(axes, grids, strict=False):
        im = ax.pcolormesh(_edges(x), _edges(y), g.T, cmap="viridis", vmin=vmin, vmax=vmax,
                           shading="flat", rasterized=True)
        ax.set_title(text(p.get("title", "")), fontsize=8)
        ax.grid(False)
    for ax in axes[len(grids):]:
        ax.set_visible(False)
    ncols = int(data.get("ncols") or len(axes))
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
    cb.set_label(text(data.get("zlabel", "stiffness")))


def draw_series_panels(axes, data: dict) -> None:
    """Time series in stacked panels: ``{"panels": [{"ylabel", "series": [{"t", "y",
    "label", "style"}]}], "shade": [t0, t1]}`` (Figs. 3.2–3.9, 4.2, 4.9, 5.16–5.22); every
    series keeps its own time base."""
    panels = [p for p in data.get("panels") or [] if isinstance(p, dict)]
    drawn = 0
    styles = {"dashed": "--", "dotted": ":", "line": "-"}
    for ax, panel in zip(axes, panels, strict=False):
        for s in panel.get("series") or []:
            t, y = array(s.get("t")), array(s.get("y"))
            if t and y and len(t) == len(y):
                ax.plot(t, y, styles.get(s.get("style"), "-"), color=s.get("color"), lw=1.1,
                        label=text(s.get("label", "")) or None)
                drawn += 1
        sh = array(data.get("shade"))
        if sh and len(sh) == 2:
            ax.axvspan(sh[0], sh[1], color="0.85", alpha=0.5, lw=0)
        apply_labels(ax, {"ylabel": panel.get("ylabel"), "title": panel.get("title")})
        if ax.get_legend() is not None:
            ax.legend(loc="best", frameon=False, fontsize=7, ncols=3)
    if not drawn:
        raise NoData("no time series")
    for ax in axes[len(panels):]:
        ax.set_visible(False)
    axes[min(len(panels), len(axes)) - 1].set_xlabel(text(data.get("xlabel", "t [s]")))


def draw_phase_portraits(axes, data: dict) -> None:
    """Fig. 4.2 (bottom): lever trajectories in the (α, ω) plane, one panel per run:
    ``{"runs": [{"label", "alpha": [n], "omega": [n]}]}``."""
    drawn = 0
    runs = [r for r in data.get("runs") or [] if isinstance(r, dict)]
    for ax, r in zip(axes, runs, strict=False):
        a, w = array(r.get("alpha")), array(r.get("omega"))
        if a and w and len(a) == len(w):
            ax.plot(a, w, color="#1f4e79", lw=1.0)
            ax.plot(a[0], w[0], "o", color="black", ms=4, label="start")
            ax.set_title(text(r.get("label", "")), fontsize=8.5)
            ax.set_xlabel("α [rad]")
            ax.set_ylabel("ω [rad/s]")
            drawn += 1
    if not drawn:
        raise NoData("no alpha/omega trajectories")
