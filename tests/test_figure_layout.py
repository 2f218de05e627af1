"""render_svg's cheap paths draw what matplotlib's own machinery would: log minor ticks as one
marker line, ticks updated once per pass, text layouts computed once per figure, markers
copied without a deep copy, a colorbar beside the grid laid out without constrained layout
(never clipped)."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest

import reports.figures as figures
from reports.figures import render_svg


def _bode(axes):
    w = np.logspace(-1, 4, 200)
    axes[0].loglog(w, 1 / (1 + w), label="a rather long legend label for the layout")
    axes[1].semilogx(w, -np.degrees(np.arctan(w)))
    axes[1].set_xlabel("ω [rad/s]")


def _marks(ax):
    """The minor tick marks :func:`reports.figures._log_minor_ticks` added (out of layout)."""
    return [line for line in ax.lines if not line.get_in_layout()]


def test_log_minor_ticks_are_the_locators_positions():
    from matplotlib.figure import Figure
    from matplotlib.ticker import NullLocator

    fig = Figure()
    ax = fig.subplots()
    ax.loglog([0.2, 3e3], [1e-2, 5.0])
    # what matplotlib itself draws: the minor Tick objects it keeps for the view (the locator
    # returns whole decades, beyond the limits, which it leaves out; drawn as marks they stood
    # outside the axes: the default report's Fig. 5.14)
    want_x, want_y = ([t.get_loc() for t in axis._update_ticks() if t in axis.minorTicks]
                      for axis in (ax.xaxis, ax.yaxis))
    assert len(want_x) > 20  # eight a decade
    assert len(want_x) < len(ax.xaxis.get_minorticklocs())  # some lie beyond the limits
    figures._log_minor_ticks([ax])
    assert isinstance(ax.xaxis.get_minor_locator(), NullLocator)
    assert len(ax.xaxis.get_minorticklocs()) == 0
    marks = _marks(ax)
    assert len(marks) == 2
    got = {tuple(np.round(m.get_xdata(), 12)) if m.get_transform() == ax.get_xaxis_transform()
           else tuple(np.round(m.get_ydata(), 12)) for m in marks}
    assert got == {tuple(np.round(want_x, 12)), tuple(np.round(want_y, 12))}
    assert all(not m.get_in_layout() and not m.get_clip_on() for m in marks)


def test_shared_log_axes_keep_their_minor_ticks():
    seen = {}

    def draw(axes):
        _bode(axes)
        seen["axes"] = axes

    svg = render_svg(draw, nrows=2, sharex=True)
    top, bottom = seen["axes"]
    assert len(_marks(top)) == 2 and len(_marks(bottom)) == 1  # x and y marks; x marks
    assert np.array_equal(_marks(top)[0].get_xdata(), _marks(bottom)[0].get_xdata())
    assert svg.startswith("<svg")


def _linear(axes):
    """Linear axes: shared x, an offset text (a small range far from 0), a twin on the right,
    rotated labels, a colorbar-free grid."""
    t = np.linspace(0, 7.3, 50)
    axes[0].plot(t, 1e5 + np.sin(t) * 1e-2)
    axes[1].plot(t, np.cos(t))
    twin = axes[1].twinx()
    twin.plot(t, 40 * t, color="C1")
    twin.set_ylabel("right")
    axes[1].tick_params(axis="x", labelrotation=30)


def _legends(axes):
    """Legends placed every way: "best" among lines, expanded over the axes in columns, at a
    fixed place with a title, outside the axes."""
    t = np.linspace(0, 6, 80)
    for ax in axes:
        ax.plot(t, np.sin(t), label="sin")
        ax.plot(t, np.cos(t), label="cos, a longer label")
    axes[0].legend(loc="best")
    axes[0].legend(loc="lower left", mode="expand", ncols=2, bbox_to_anchor=(0, 1.02, 1, 0.2))
    axes[1].legend(loc="upper right", title="two lines")
    axes[1].add_artist(axes[1].legend(loc="best", fontsize=6))
    axes[1].legend(loc=(1.02, 0.1))


@pytest.mark.parametrize("draw", [_bode, _linear, _legends])
def test_ticks_once_changes_nothing(monkeypatch, draw):
    once = render_svg(draw, nrows=2, sharex=True, prefix="t")
    monkeypatch.setattr(figures, "ticks_once", contextlib.nullcontext)
    assert render_svg(draw, nrows=2, sharex=True, prefix="t") == once


def test_ticks_made_only_in_view():
    from matplotlib.figure import Figure

    def count(inside):
        ax = Figure().subplots()
        ax.plot([0.05, 0.93], [0.1, 7.7])
        with figures.ticks_once() if inside else contextlib.nullcontext():
            drawn = ax.xaxis._update_ticks()
        lo, hi = ax.get_xlim()
        assert all(lo <= t.get_loc() <= hi for t in drawn)
        return [t.get_loc() for t in drawn], len(ax.xaxis.majorTicks)

    (mpl_locs, mpl_made), (locs, made) = count(False), count(True)
    assert locs == mpl_locs  # the same ticks drawn
    assert made == len(locs) < mpl_made  # and none made beyond the view


@pytest.mark.parametrize("label", ["k", "a very long colorbar label [N·m/rad], normalised"])
def test_colorbar_beside_grid_is_not_clipped(label):
    seen = {}

    def draw(axes):
        z = np.arange(12.0).reshape(3, 4)
        im = None
        for ax in axes:
            im = ax.pcolormesh(z, vmin=0, vmax=11)
            ax.set_xlabel("α [rad]")
        cb = axes[0].figure.colorbar(im, ax=list(axes), shrink=0.85)
        cb.set_label(label)
        seen["axes"] = axes

    render_svg(draw, nrows=2, ncols=3, size=(6.4, 3.4))
    fig = seen["axes"][0].figure
    assert fig.get_layout_engine() is None
    renderer = fig._get_renderer()
    cax = next(a for a in fig.axes if a.get_subplotspec() is None)
    bar, whole = cax.get_window_extent(renderer), cax.get_tightbbox(renderer)
    grid = max(ax.get_tightbbox(renderer).x1 for ax in seen["axes"])
    assert grid < bar.x0  # beside the grid, labels included
    assert 0 <= whole.x0 and whole.x1 <= fig.bbox.width  # nothing cut off at the edge
    assert 0 <= whole.y0 and whole.y1 <= fig.bbox.height


def test_tick_memo_only_inside_a_pass():
    from matplotlib.figure import Figure

    ax = Figure().subplots()

    def locs():
        return [t.get_loc() for t in ax.xaxis._update_ticks()]

    ax.set_xlim(0, 1)
    with figures.ticks_once():
        inside = locs()
        ax.set_xlim(0, 100)
        assert locs() == inside  # memoised within the pass
    assert locs() != inside  # outside: matplotlib's own update again
    with pytest.raises(RuntimeError), figures.ticks_once():
        raise RuntimeError("a pass that fails")
    ax.set_xlim(0, 1)
    assert locs() == inside


def _texts(axes):
    """Texts that differ in one layout property each: size, weight, rotation, alignment, lines."""
    ax = axes[0]
    ax.plot([0, 1], [0, 2], label="line")
    ax.legend(loc="upper left")
    ax.set_title("Title\nsecond line")
    ax.set_ylabel("y [unit]")
    for i, kw in enumerate([{}, {"size": 14}, {"weight": "bold"}, {"rotation": 30},
                            {"ha": "right"}, {"va": "top", "rotation": 90},
                            {"linespacing": 2.0}]):
        ax.text(0.1 + 0.1 * i, 1.0, "same\ntext", **kw)
    ax.tick_params(axis="x", labelrotation=45)


def test_text_layouts_change_nothing(monkeypatch):
    memo = render_svg(_texts, prefix="t")
    monkeypatch.setattr(figures, "text_layouts", contextlib.nullcontext)
    assert render_svg(_texts, prefix="t") == memo


def test_text_layout_memo_keys_what_the_layout_depends_on():
    from matplotlib.figure import Figure

    fig = Figure()
    ax = fig.subplots()
    texts = [ax.text(0, 0, "abc", **kw) for kw in
             ({}, {"size": 20}, {"rotation": 90}, {"ha": "right"}, {"family": "monospace"})]
    renderer = fig._get_renderer()
    outside = [t.get_window_extent(renderer).bounds for t in texts]
    assert len(set(outside)) == len(texts)
    with figures.text_layouts():
        inside = [t.get_window_extent(renderer).bounds for t in texts]
        texts[0].set_text("abcdef")  # a new string: a new layout
        longer = texts[0].get_window_extent(renderer).width
    assert inside == outside
    assert longer > outside[0][2]


def test_text_layouts_last_from_figure_to_figure(monkeypatch):
    from reports.figures import mplfast

    render_svg(_bode, nrows=2)  # the layouts of another figure kept: the same tick labels
    render_svg(_linear, nrows=2)
    assert len(mplfast._PASS.lasting_layouts) > 10
    kept = render_svg(_texts, prefix="t")
    monkeypatch.setattr(figures, "text_layouts", contextlib.nullcontext)
    assert render_svg(_texts, prefix="t") == kept


def test_lasting_text_layouts_follow_the_dpi():
    from matplotlib.figure import Figure

    def extents(dpi):
        fig = Figure(dpi=dpi)
        texts = [fig.subplots().text(0, 0, s, size=10) for s in ("abc", "0.5")]
        renderer = fig._get_renderer()
        return [t.get_window_extent(renderer).bounds for t in texts]

    outside = extents(100), extents(200)
    with figures.text_layouts():
        inside = extents(100), extents(200)
    with figures.text_layouts():  # a figure later: the kept layouts, at their own dpi
        later = extents(200), extents(100)
    assert outside == inside == later[::-1]
    assert outside[0] != outside[1]


@pytest.mark.parametrize("spec", ["o", 3, "|", "$x$", (5, 0, 30), "none", "D"])
@pytest.mark.parametrize("fillstyle", [None, "left"])
def test_marker_copies_are_equal_and_independent(spec, fillstyle):
    import copy

    from matplotlib.markers import MarkerStyle
    from matplotlib.transforms import Affine2D

    source = MarkerStyle(spec, fillstyle=fillstyle, transform=Affine2D().rotate(0.3))
    deep = MarkerStyle(source)
    with figures.marker_copies():
        cheap = MarkerStyle(source)
    for m in (deep, cheap):
        assert m.get_marker() == source.get_marker()
        assert m.get_path() is not None
        assert np.array_equal(m.get_path().vertices, deep.get_path().vertices)
        assert np.array_equal(m.get_transform().get_matrix(),
                              deep.get_transform().get_matrix())
        assert (m.get_fillstyle(), m.is_filled(), m.get_joinstyle(), m.get_capstyle(),
                m.get_snap_threshold()) == (deep.get_fillstyle(), deep.is_filled(),
                                            deep.get_joinstyle(), deep.get_capstyle(),
                                            deep.get_snap_threshold())
    before = source.get_transform().get_matrix().copy()
    turned = cheap.rotated(deg=40)  # changes a copy of the copy's transform, not the source's
    if isinstance(cheap._transform, Affine2D):
        cheap._transform.rotate(1.0)
    assert np.array_equal(source.get_transform().get_matrix(), before)
    assert not np.array_equal(turned.get_transform().get_matrix(), before)
    assert copy.deepcopy(cheap).get_marker() == source.get_marker()


def test_marker_copies_change_nothing(monkeypatch):
    memo = render_svg(_texts, prefix="t")
    monkeypatch.setattr(figures, "marker_copies", contextlib.nullcontext)
    assert render_svg(_texts, prefix="t") == memo


def _picture(svg: str):
    """What an SVG paints, without its grouping: each path's subpaths with their style and
    clip, each marker placed (which marker, where, style), each text (place, style, string);
    ids and the references to them left out, they differ with the grouping."""
    import re
    from collections import Counter

    def attr(element, name):
        m = re.search(rf'\b{name}="([^"]*)"', element)
        return m[1] if m else None

    painted = Counter()
    for path in re.findall(r"<path\b[^>]*>", svg, re.S):
        if attr(path, "id"):  # a definition (marker, clip), painted where it is used
            continue
        for sub in re.split(r"(?=M )", " ".join((attr(path, "d") or "").split())):
            if sub.strip():
                painted["path", sub.strip(), attr(path, "style"),
                        attr(path, "clip-path") is not None] += 1
    for use in re.findall(r"<use\b[^>]*>", svg):
        painted["use", attr(use, "x"), attr(use, "y"), attr(use, "style")] += 1
    for text in re.findall(r"<text\b[^>]*>[^<]*", svg):
        painted["text", text] += 1
    return painted


@pytest.mark.parametrize("draw", [_bode, _linear, _texts])
def test_flat_ticks_paint_the_same(monkeypatch, draw):
    n = 1 if draw is _texts else 2
    flat = render_svg(draw, nrows=n, sharex=True, prefix="t")
    monkeypatch.setattr(figures, "flat_ticks", contextlib.nullcontext)
    by_tick = render_svg(draw, nrows=n, sharex=True, prefix="t")
    assert flat != by_tick  # grouped otherwise,
    assert _picture(flat) == _picture(by_tick)  # the same strokes, marks and texts
    assert sum(k[0] == "use" for k in _picture(flat)) > 10


def test_flat_ticks_leave_polar_axes_alone(monkeypatch):
    def polar(axes):
        fig = axes[0].figure
        axes[0].remove()
        ax = fig.add_subplot(projection="polar")
        ax.plot(np.linspace(0, 6, 40), np.linspace(1, 2, 40))

    flat = render_svg(polar, prefix="t")
    monkeypatch.setattr(figures, "flat_ticks", contextlib.nullcontext)
    assert render_svg(polar, prefix="t") == flat  # theta ticks turn one by one: not joined


def _styled_ticks(axes):
    """Ticks styled every way a Tick is made from: tick parameters before and after Ticks are
    made, a moved spine (new tick transforms), a twin, a log axis, set_ticks with label kwargs."""
    t = np.linspace(0.1, 9.0, 40)
    axes[0].plot(t, np.sin(t))
    axes[0].tick_params(axis="y", direction="in", length=6, width=1.5, colors="C1", pad=7,
                        labelsize=6, grid_linestyle=":", grid_color="0.2")
    axes[0].xaxis.get_major_ticks(3)  # Ticks made before the parameters change
    axes[0].tick_params(axis="x", labelrotation=20, top=True, labeltop=True)
    axes[0].spines["left"].set_position(("outward", 5))
    axes[0].set_yticks([-1, 0, 1], ["low", "mid", "high"], fontsize=7, color="C2")
    axes[1].semilogy(t, np.exp(t))
    twin = axes[1].twinx()
    twin.plot(t, t, color="C3")
    twin.tick_params(axis="y", which="both", direction="inout", labelcolor="C3")


@pytest.mark.parametrize("draw", [_bode, _linear, _texts, _styled_ticks])
def test_tick_clones_change_nothing(monkeypatch, draw):
    n = 1 if draw is _texts else 2
    cloned = render_svg(draw, nrows=n, prefix="t")
    monkeypatch.setattr(figures, "tick_clones", contextlib.nullcontext)
    assert render_svg(draw, nrows=n, prefix="t") == cloned


def _tick_state(tick):
    """What a Tick draws and is made of, part by part (matplotlib's own property getters)."""
    def props(artist):
        out = {}
        for name, value in artist.properties().items():
            if name in ("children", "figure", "axes", "path", "transformed_clip_path_and_affine",
                        "window_extent", "tightbbox", "clip_box", "clip_path", "transform",
                        "xydata", "data", "xdata", "ydata", "bbox_patch", "fontproperties",
                        "font_properties", "marker"):
                continue
            out[name] = repr(value)
        return out

    return [props(tick)] + [props(getattr(tick, part)) for part in
                            ("tick1line", "tick2line", "gridline", "label1", "label2")]


def test_tick_clones_are_made_ticks():
    from matplotlib.figure import Figure

    ax = Figure().subplots()
    ax.tick_params(axis="x", direction="in", colors="C1", labelsize=6, grid_alpha=0.8)
    made = ax.xaxis._get_tick(True)  # outside the scope: made by matplotlib
    with figures.tick_clones():
        first, second = ax.xaxis._get_tick(True), ax.xaxis._get_tick(True)
    assert first is not second
    for tick in (first, second):
        assert _tick_state(tick) == _tick_state(made)
        assert tick.axes is ax and tick.tick1line.get_transform() is \
            made.tick1line.get_transform()
    # independent of each other: a change to one is not seen by the other
    first.label1.set_fontsize(20)
    first.tick1line.set_xdata([0.5])
    first.gridline.set_color("C4")
    assert second.label1.get_fontsize() == made.label1.get_fontsize()
    assert list(second.tick1line.get_xdata()) == list(made.tick1line.get_xdata())
    assert second.gridline.get_color() == made.gridline.get_color()


def test_tick_clones_follow_what_ticks_are_made_from():
    from matplotlib.figure import Figure

    ax = Figure().subplots()
    with figures.tick_clones():
        before = ax.yaxis._get_tick(True)
        ax.tick_params(axis="y", length=9, colors="C2")  # new parameters: a new prototype
        after = ax.yaxis._get_tick(True)
        ax.spines["left"].set_position(("outward", 12))  # a new tick transform
        moved = ax.yaxis._get_tick(True)
        minor = ax.yaxis._get_tick(False)
    assert before.tick1line.get_markersize() != after.tick1line.get_markersize() == 9
    assert after.tick1line.get_color() == "C2"
    assert moved.tick1line.get_transform() is not after.tick1line.get_transform()
    assert not minor._major


def test_tick_clones_moved_to_other_axes_are_made_there():
    from matplotlib.figure import Figure

    fig = Figure()
    a, b = fig.subplots(1, 2)
    b.set_xlim(10, 20)
    b.spines["top"].set_position(("outward", 4))  # b's x ticks: a transform of their own
    with figures.tick_clones():
        a.yaxis._get_tick(True)  # the prototype, made on a
        moved = b.yaxis._get_tick(True)
        a.xaxis._get_tick(True)
        own = b.xaxis._get_tick(True)
    for tick, axis in ((moved, b.yaxis), (own, b.xaxis)):
        made = axis._get_tick(True)  # outside the scope: made by matplotlib on b
        assert tick.axes is b and _tick_state(tick) == _tick_state(made)
        for part in ("tick1line", "tick2line", "gridline", "label1", "label2"):
            mine, theirs = (getattr(t, part).get_transform() for t in (tick, made))
            assert np.array_equal(mine.get_matrix(), theirs.get_matrix()), part
    assert moved.gridline.get_transform() is b.get_yaxis_transform("grid")
    assert own.tick2line.get_transform() is not b.get_xaxis_transform("grid")


def test_bbox_unions_are_matplotlibs():
    from matplotlib.transforms import Affine2D, Bbox, TransformedBbox

    rng = np.random.default_rng(7)
    boxes = [Bbox(rng.normal(size=(2, 2)) * 50) for _ in range(6)]  # some inverted
    boxes.append(TransformedBbox(Bbox([[0, 0], [1, 2]]), Affine2D().scale(3).translate(-9, 1)))
    cases = [boxes, boxes[:1], [Bbox([[0, np.nan], [1, 2]]), boxes[0]],
             [Bbox([[-np.inf, 0], [1, np.inf]]), boxes[1]]]
    theirs = [Bbox.union(c).get_points() for c in cases]
    with figures.bbox_unions():
        mine = [Bbox.union(c).get_points() for c in cases]
        with pytest.raises(ValueError):
            Bbox.union([])
    for a, b in zip(mine, theirs, strict=True):
        assert np.array_equal(a, b, equal_nan=True)


def test_bbox_unions_change_nothing(monkeypatch):
    cheap = render_svg(_linear, nrows=2, sharex=True, prefix="t")
    monkeypatch.setattr(figures, "bbox_unions", contextlib.nullcontext)
    assert render_svg(_linear, nrows=2, sharex=True, prefix="t") == cheap


@pytest.mark.parametrize("draw", [_linear, _styled_ticks, _legends])
def test_cheap_setters_change_nothing(monkeypatch, draw):
    cheap = render_svg(draw, nrows=2, prefix="t")
    monkeypatch.setattr(figures, "cheap_setters", contextlib.nullcontext)
    assert render_svg(draw, nrows=2, prefix="t") == cheap


def test_cheap_setters_clip_as_matplotlib():
    import inspect

    from matplotlib.artist import Artist
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle

    def clips(ax):
        parts = [ax.xaxis, *(p for t in ax.xaxis.get_major_ticks(3) for p in (t, t.gridline))]
        return [np.round(a.get_clip_box().get_points(), 9).tolist() for a in parts]

    def made(inside):
        ax = Figure().subplots()
        ax.set_position([0.2, 0.1, 0.5, 0.6])
        with figures.cheap_setters() if inside else contextlib.nullcontext():
            ax.xaxis.set_clip_path(ax.patch)
            line, = ax.plot([0, 1])
            assert line.set() == []
            line.set_clip_path(Circle((0.5, 0.5), 0.2, transform=ax.transAxes))
        return clips(ax), line.get_clip_path() is not None

    assert made(True) == made(False)
    assert inspect.signature(Artist.set) == inspect.signature(Artist.set.__wrapped__)


def test_collector_paused_while_drawing_and_restored():
    import gc

    seen = []

    def draw(axes):
        seen.append(gc.isenabled())
        axes[0].plot([0, 1])

    def fails(axes):
        raise RuntimeError("a drawer that fails")

    assert gc.isenabled()
    render_svg(draw)
    with pytest.raises(RuntimeError):
        render_svg(fails)
    assert seen == [False] and gc.isenabled()
    gc.disable()  # a caller that had it off: left off
    try:
        render_svg(draw)
        assert not gc.isenabled()
    finally:
        gc.enable()


def test_collector_frees_the_figure():
    import gc
    import weakref

    kept = []
    render_svg(lambda axes: kept.append(weakref.ref(axes[0].figure)))
    assert kept[0]() is None  # collected when render_svg returned: no gc.collect() needed
    assert gc.isenabled()
