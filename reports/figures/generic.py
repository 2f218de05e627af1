"""The producer-defined plot specification: any artifact can ship a figure as data.

A *plot spec* is a JSON dict::

    {"title": str, "figure": "Fig. 5.6", "xlabel": str, "ylabel": str,
     "xscale": "linear" | "log", "yscale": "linear" | "log",
     "series": [{"x": [...], "y": [...], "label": str,
                 "style": "line" | "dashed" | "points" | "step" | "band",
                 "y_lower": [...], "y_upper": [...]}]}

``style = "band"`` fills between ``y_lower`` and ``y_upper`` (``y`` optional); any series with
``y_lower``/``y_upper`` also gets a light band. Unknown keys are ignored, so producers may add
their own.
"""

from __future__ import annotations

import numpy as np

from reports.figures import NoData, array, first, text

STYLES = ("line", "dashed", "points", "step", "band")


def is_plot_spec(value) -> bool:
    """True when ``value`` looks like a plot spec (a dict with a list of x/y series)."""
    return (isinstance(value, dict) and isinstance(value.get("series"), list)
            and any(isinstance(s, dict) and array(s.get("x")) for s in value["series"]))


def draw_plot_spec(ax, data: dict) -> None:
    """Draw a plot spec (see module docstring) on ``ax``."""
    if not is_plot_spec(data):
        raise NoData("no series with x/y data")
    drawn = 0
    for s in data["series"]:
        if not isinstance(s, dict):
            continue
        x = array(s.get("x"))
        if x is None:
            continue
        y = array(s.get("y"))
        lo, hi = array(s.get("y_lower")), array(s.get("y_upper"))
        label = text(s["label"]) if s.get("label") is not None else None
        style = s.get("style", "line")
        if lo is not None and hi is not None and len(lo) == len(x) == len(hi):
            ax.fill_between(x, lo, hi, alpha=0.25 if style == "band" else 0.15, linewidth=0,
                            label=label if (style == "band" or y is None) else None)
            drawn += 1
        if y is None or len(y) != len(x):
            continue
        if style == "points":
            ax.plot(x, y, "o", ms=3.5, label=label)
        elif style == "dashed":
            ax.plot(x, y, "--", label=label)
        elif style == "step":
            ax.step(x, y, where="post", label=label)
        elif style != "band":
            ax.plot(x, y, "-", label=label)
        drawn += 1
    if not drawn:
        raise NoData("no series with matching x/y lengths")
    apply_labels(ax, data)


def apply_labels(ax, data: dict) -> None:
    """Axis labels, scales, title and legend from a spec-like dict."""
    if data.get("xlabel"):
        ax.set_xlabel(text(data["xlabel"]))
    if data.get("ylabel"):
        ax.set_ylabel(text(data["ylabel"]))
    for axis, key in (("x", "xscale"), ("y", "yscale")):
        if first(data, key) in ("log", "symlog", "linear"):
            getattr(ax, f"set_{axis}scale")(data[key])
    if data.get("title"):
        ax.set_title(text(data["title"]))
    if ax.get_legend_handles_labels()[1]:
        ax.legend(loc="best", frameon=False)


def finite(values) -> np.ndarray:
    v = np.asarray(values, dtype=float)
    return v[np.isfinite(v)]
