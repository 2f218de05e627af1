"""Figures for the design report: ``draw_<thing>(ax, data)`` functions and an inline-SVG helper.

Every drawing function draws on axes it is given, from a result object (a piece of an
artifact as its compute stage made it), and never creates a figure (docs/report.md). A drawer
that finds none of the data it needs raises :class:`NoData`; the report then says "not
available" for that figure instead of failing.

:func:`render_svg` makes a figure with :class:`matplotlib.figure.Figure` (no pyplot, no global
state), lets a callback draw on its axes and returns an inline ``<svg>`` string: deterministic
(fixed ``svg.hashsalt``, ``Date`` metadata removed), text kept as text (``svg.fonttype = 'none'``,
small and selectable), element ids prefixed per figure so that several SVGs in one HTML page do
not share ids.

Modules by topic: :mod:`reports.figures.identification` (friction, gearbox, ECM, gray-box
validation), :mod:`reports.figures.control` (Bode, root locus, step, stability region,
impedance) and :mod:`reports.figures.muscle` (curves, surfaces, node errors, simulations);
:mod:`reports.figures.mplfast` holds what makes matplotlib's repeated work cheap within one
figure (ticks and text layouts computed once, Ticks and tick markers copied cheaply, ticks drawn
as one line per part).

May import: matplotlib and the standard library.
"""

from __future__ import annotations

import contextlib
import gc
import io
import math
import re
import threading
import warnings
from collections.abc import Callable, Iterator, Sequence

import matplotlib
from matplotlib._tight_layout import get_tight_layout_figure  # stable since 3.6; <4 pinned
from matplotlib.backends.backend_svg import FigureCanvasSVG
from matplotlib.figure import Figure
from matplotlib.layout_engine import ConstrainedLayoutEngine

from reports.figures.mplfast import (
    bbox_unions,
    cheap_setters,
    flat_ticks,
    in_view,
    marker_copies,
    text_layouts,
    tick_clones,
    ticks_once,
)

#: rcParams applied while a report figure is drawn and saved
RC = {
    "svg.fonttype": "none",
    "svg.hashsalt": "jointlab-report",
    "font.family": "DejaVu Sans",
    "font.size": 9.0,
    "axes.titlesize": 9.5,
    "axes.labelsize": 9.0,
    "legend.fontsize": 8.0,
    "xtick.labelsize": 8.0,
    "ytick.labelsize": 8.0,
    "axes.grid": True,
    "grid.alpha": 0.35,
    "grid.linewidth": 0.6,
    "lines.linewidth": 1.4,
    "axes.prop_cycle": matplotlib.cycler(color=["#1f4e79", "#c0392b", "#2e8b57", "#8e44ad",
                                                "#d68910", "#555555", "#17a2b8", "#7f6000"]),
}


class NoData(Exception):
    """A drawer found none of the data it needs (the report shows "not available")."""


_ID = re.compile(r'\bid="([^"]+)"')
#: an element id and the references to it: ``id="x"``, ``url(#x)``, ``href="#x"``
_ID_USE = re.compile(r'(id="|url\(#|href="#)([^")]+)([")])')


def render_svg(draw: Callable[[Sequence], None], *, nrows: int = 1, ncols: int = 1,
               size: tuple[float, float] = (6.4, 3.6), prefix: str = "fig",
               sharex: bool = False) -> str:
    """Draw with ``draw(axes)`` on a new ``nrows × ncols`` figure; return inline SVG markup.

    ``axes`` is a flat list of the figure's axes. ``prefix`` is prepended to every element id
    (and to the references to it) so that ids stay unique within one HTML page.
    """
    with _collector_paused():
        svg = _drawn_svg(draw, nrows=nrows, ncols=ncols, size=size, sharex=sharex)
    return _inline(svg, prefix)


def _drawn_svg(draw, *, nrows, ncols, size, sharex) -> str:
    with matplotlib.rc_context(RC), text_layouts(), marker_copies(), tick_clones(), \
            bbox_unions(), cheap_setters():
        fig = Figure(figsize=size)
        FigureCanvasSVG(fig)
        axs = fig.subplots(nrows, ncols, sharex=sharex, squeeze=False)
        draw([a for row in axs for a in row])
        for ax in fig.axes:
            _plain_log_labels(ax)
        _log_minor_ticks(fig.axes)
        _layout(fig)
        buf = io.StringIO()
        with ticks_once(), flat_ticks():
            fig.savefig(buf, format="svg", metadata={"Date": None, "Creator": None})
    return buf.getvalue()


#: figures being drawn with the cyclic garbage collector paused, and whether it was on before
#: the first of them (:func:`_collector_paused`; threads may draw figures at once)
_PAUSED = {"figures": 0, "was_on": False}
_PAUSED_LOCK = threading.Lock()


@contextlib.contextmanager
def _collector_paused() -> Iterator[None]:
    """The cyclic garbage collector off while figures are drawn, their garbage collected after.

    A figure makes ~10⁵ objects that live as long as it does, tied in reference cycles (each
    artist and its figure, transforms and their parents): the collector ran ~8 times a figure
    for nothing, moving them to older generations, whose collections then went through every
    object of the process (the worker's analysis included): a tenth of the drawing. Off
    while the figure lives, then one collection of the youngest generation frees it: the
    figure's objects are all young, and no older object is traversed. The collector's state
    is what it was after the last figure ends, also when one raises."""
    with _PAUSED_LOCK:
        if _PAUSED["figures"] == 0:
            _PAUSED["was_on"] = gc.isenabled()
            gc.disable()
        _PAUSED["figures"] += 1
    try:
        yield
    finally:
        with _PAUSED_LOCK:
            _PAUSED["figures"] -= 1
            if _PAUSED["figures"] == 0 and _PAUSED["was_on"]:
                gc.collect(0)
                gc.enable()


#: margins of :func:`_layout`, in font sizes (9 pt): at the figure's edge and between axes
#: (about constrained layout's 3 pt pads and 2 % spacing)
PAD, AXES_PAD = 0.35, 1.2


def _layout(fig: Figure) -> None:
    """Fit the axes and their labels into the figure, computed once before saving.

    Constrained layout as the figure's engine measured every axes' tight bounding box twice
    and made savefig draw the figure twice (a layout draw, then the real one): most of the
    report's drawing time. Here the tight layout's subplot parameters are computed from one
    measuring pass (``get_tight_layout_figure`` measures every axes again when given a
    ``rect``, which the whole figure as rect does not change: only the colorbar case passes
    one) and no engine is left on the figure, so savefig draws once. A colorbar beside all
    the grid's axes (``colorbar(ax=axes)``, no grid cell of its own) gets its room at the
    right, measured once, and is placed beside the laid out grid as ``make_axes`` places it
    (constrained layout here took half of the stiffness surfaces' drawing). Any other axes
    without a grid cell, or a tight layout that gives up, gets one constrained-layout
    computation."""
    renderer = fig._get_renderer()
    grid = [ax for ax in fig.axes if ax.get_subplotspec() is not None]
    bars = [ax for ax in fig.axes if ax.get_subplotspec() is None]
    cax = bars[0] if len(bars) == 1 and _beside_grid(bars[0], grid) else None
    if grid and (not bars or cax is not None):
        specs = [ax.get_subplotspec() for ax in grid]
        with warnings.catch_warnings(), ticks_once():
            warnings.simplefilter("error", UserWarning)
            try:
                # a rect makes matplotlib measure every axes a second time: only for the bar
                rect = None if cax is None else \
                    (0.0, 0.0, 1.0 - _colorbar_room(fig, cax, renderer), 1.0)
                params = get_tight_layout_figure(fig, grid, specs, renderer, pad=PAD,
                                                 h_pad=AXES_PAD, w_pad=AXES_PAD, rect=rect)
            except UserWarning:  # "tight layout not applied" (labels larger than the axes)
                params = None
        if params:
            fig.subplots_adjust(**params)
            if cax is not None:
                _place_colorbar(cax, grid)
            return
    ConstrainedLayoutEngine().execute(fig)


def _beside_grid(cax, grid) -> bool:
    """Whether ``cax`` is a colorbar that ``make_axes`` put at the right of all of ``grid``."""
    info = getattr(cax, "_colorbar_info", None)
    return (info is not None and info.get("location") == "right"
            and {id(a) for a in info.get("parents", ())} == {id(a) for a in grid})


def _colorbar_room(fig, cax, renderer) -> float:
    """The figure width (fraction) a right colorbar needs: its gap, its bar and what sticks
    out of the bar (ticks, tick labels, the label), measured on the bar as it stands, plus
    :data:`PAD`. The bar's width follows the grid's height (box aspect): 10 % slack."""
    info = cax._colorbar_info
    width = fig.bbox.width
    cax.apply_aspect()
    bar = cax.get_window_extent(renderer)
    sticks_out = max(cax.get_tightbbox(renderer).x1 - bar.x1, 0.0)
    pad = PAD * matplotlib.rcParams["font.size"] * fig.dpi / 72
    return (info["pad"] * _union(info["parents"]).width
            + (1.1 * bar.width + sticks_out + pad) / width)


def _union(axes):
    from matplotlib.transforms import Bbox

    return Bbox.union([ax.get_position(original=True) for ax in axes])


def _place_colorbar(cax, grid) -> None:
    """The bar beside the laid-out grid, as ``make_axes`` places it: a gap of ``pad`` times the
    grid's width, ``fraction`` of it wide (the box aspect narrows it, anchored left) and
    ``shrink`` of its height, centred."""
    info = cax._colorbar_info
    box = _union(grid)
    h = box.height * info["shrink"]
    cax.set_position([box.x1 + info["pad"] * box.width, box.y0 + (box.height - h) / 2,
                      info["fraction"] * box.width, h])


_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def _pow10(value, _pos=None) -> str:
    """``10⁻²`` as plain text (Unicode superscripts) for a decade tick, '' between decades."""
    if value <= 0 or not math.isfinite(value):
        return ""
    e = math.log10(value)
    if abs(e - round(e)) > 1e-9:
        return ""
    return "10" + str(int(round(e))).translate(_SUPERSCRIPT)


def _plain_log_labels(ax) -> None:
    """Log-axis tick labels as plain text: matplotlib's default ``$10^{2}$`` labels go
    through mathtext (a pyparsing parse per label, about a quarter of the drawing time) and
    its minor labels (``9×10¹``) clutter narrow axes."""
    from matplotlib.ticker import FuncFormatter, NullFormatter

    for axis in (ax.xaxis, ax.yaxis):
        if axis.get_scale() == "log":
            axis.set_major_formatter(FuncFormatter(_pow10))
            axis.set_minor_formatter(NullFormatter())


#: the minor tick mark of a log axis by side and direction (what :class:`matplotlib.axis.Tick`
#: draws for ``xtick``/``ytick.direction``)
_TICK_MARKER = {("x", "out"): 3, ("x", "in"): 2, ("y", "out"): 0, ("y", "in"): 1,
                ("x", "inout"): "|", ("y", "inout"): "_"}


def _log_minor_ticks(axes) -> None:
    """A log axis' minor tick marks as one marker line instead of a Tick object each.

    A decade has eight minor ticks, and a Tick is two marker lines, a grid line and two
    texts, created, laid out and drawn one by one (matplotlib's Tick machinery was about a
    third of a Bode figure's drawing). The marks are the same: the minor locator's positions
    that matplotlib draws (those within the view limits: :func:`mplfast.in_view`), the rc
    size, width and colour, on the bottom/left spine.
    Shared axes share their locators, so all positions are taken before any is replaced."""
    from matplotlib.lines import Line2D
    from matplotlib.ticker import NullLocator

    marks = []
    for ax in axes:
        for name, axis in (("x", ax.xaxis), ("y", ax.yaxis)):
            if axis.get_scale() != "log" or isinstance(axis.get_minor_locator(), NullLocator):
                continue
            side = "bottom" if name == "x" else "left"
            if not matplotlib.rcParams[f"{name}tick.minor.{side}"]:
                continue
            locs = axis.get_minorticklocs()
            marks.append((ax, name, axis, locs[in_view(axis, locs)]))
    for ax, name, axis, locs in marks:
        axis.set_minor_locator(NullLocator())
        if not len(locs):
            continue
        rc = matplotlib.rcParams
        direction = rc[f"{name}tick.direction"]
        zeros = [0.0] * len(locs)
        xy, transform = ((locs, zeros), ax.get_xaxis_transform()) if name == "x" else \
            ((zeros, locs), ax.get_yaxis_transform())
        colour = rc[f"{name}tick.color"]
        ax.add_artist(Line2D(*xy, transform=transform, ls="none",
                             marker=_TICK_MARKER[(name, direction)],
                             ms=rc[f"{name}tick.minor.size"],
                             mew=rc[f"{name}tick.minor.width"], color=colour,
                             clip_on=False, zorder=2.01, in_layout=False))


def _inline(svg: str, prefix: str) -> str:
    start = svg.find("<svg")
    if start < 0:  # pragma: no cover - matplotlib always writes an <svg> element
        raise ValueError("matplotlib produced no <svg> element")
    svg = svg[start:]
    ids = set(_ID.findall(svg))
    # one pass over the text (a replace per id and kind was quadratic in the figure's size)
    svg = _ID_USE.sub(lambda m: f"{m[1]}{prefix}-{m[2]}{m[3]}" if m[2] in ids else m[0], svg)
    # let CSS size the figure: keep the viewBox, turn the fixed width into a max-width so a
    # figure is never drawn larger than made (and shrinks on narrow screens)
    m = re.match(r'<svg([^>]*?) width="([0-9.]+)pt" height="[^"]*"', svg)
    if m:
        svg = (f'<svg{m.group(1)} style="max-width: {m.group(2)}pt"' + svg[m.end():])
    return svg.replace("<svg", '<svg role="img" preserveAspectRatio="xMidYMid meet"', 1)


def reprefix(svg: str, old: str, new: str) -> str:
    """``svg`` (from :func:`render_svg` with ``prefix=old``) as if drawn with ``prefix=new``."""
    return re.sub(r'(id="|url\(#|href="#)' + re.escape(old) + "-", lambda m: f"{m[1]}{new}-",
                  svg)


# ---- helpers shared by the drawers ---------------------------------------------------------


def text(value) -> str:
    """A string safe for matplotlib: ``$`` escaped so user text never turns into mathtext."""
    return str(value).replace("$", r"\$")


def num(value) -> float | None:
    """A float, or None for missing/non-numeric values (``"inf"`` strings become inf)."""
    if isinstance(value, bool) or value is None:
        return None
    if isinstance(value, int | float):
        return float(value)
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return None
    return None


def array(value) -> list[float] | None:
    """A list of floats (None entries become NaN), or None when ``value`` is not a number list."""
    if not isinstance(value, list | tuple) or not value:
        return None
    out = []
    for v in value:
        x = num(v)
        if x is None and v is not None:
            return None
        out.append(math.nan if x is None else x)
    return out

