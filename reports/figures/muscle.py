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
