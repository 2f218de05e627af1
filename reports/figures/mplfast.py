"""Work matplotlib repeats while one report figure is laid out and drawn, done once or cheaply.

matplotlib recomputes the same things many times per figure: an axis' ticks each time the axis
*or a sibling* is measured or drawn (:func:`ticks_once`, with a legend's packing and place), a
text's layout (its lines' extents and offsets) each time the text is measured or drawn, in
every figure (:func:`text_layouts`); every new tick is made through all its artists' property
setters (:func:`tick_clones`) and deep-copies the markers of the axis' first tick
(:func:`marker_copies`), each Tick is drawn as five artists of its own (:func:`flat_ticks`),
and a few small helpers cost more than they do (:func:`bbox_unions`, :func:`cheap_setters`).
Each is one lasting wrapper of the matplotlib method that calls it straight through unless the
calling thread is inside its context, so threads drawing figures at once, a pass that raises,
or matplotlib used anywhere else never see a result kept for another figure (the text layouts,
keyed by values only, are kept from figure to figure on purpose).

May import: matplotlib and the standard library.
"""

from __future__ import annotations

import contextlib
import copy
import enum
import functools
import threading
from collections.abc import Callable, Iterator
from types import MethodType

#: the memos of the figure being drawn, per thread (``ticks``, ``layouts``: key -> result;
#: ``markers``: True while markers are copied cheaply)
_PASS = threading.local()


def _wrap_once(cls, name: str, slot: str, key: Callable, compute: Callable | None = None,
               *, hold: bool = True) -> None:
    """``cls.name`` memoised in ``_PASS.<slot>`` while that is a dict (else called through):
    ``key(self, *args)`` is the memo's key, None for a call that is not kept; ``compute(method,
    self, *args)``, when given, computes what is kept instead of the method itself. With
    ``hold`` the memo holds ``self`` and the arguments with the result, so that a key made of
    their ids is never reused within the memo's life (a key of values only needs not: the
    memo may then outlive the figure without keeping it alive)."""
    method = getattr(cls, name)
    if getattr(method, "_jointlab_memo", False):
        return

    def memo(self, *args):
        done = getattr(_PASS, slot, None)
        k = None if done is None else key(self, *args)
        if k is None:
            return method(self, *args)
        kept = done.get(k)
        if kept is None:
            value = method(self, *args) if compute is None else compute(method, self, *args)
            kept = done[k] = (self, args, value) if hold else (None, None, value)
        return kept[2]

    memo._jointlab_memo = True
    memo.__wrapped__ = method
    setattr(cls, name, memo)


@contextlib.contextmanager
def _scope(slot: str, value) -> Iterator[None]:
    """``_PASS.<slot>`` is ``value`` inside (a fresh memo dict, or True), what it was after."""
    outer = getattr(_PASS, slot, None)
    setattr(_PASS, slot, value)
    try:
        yield
    finally:
        setattr(_PASS, slot, outer)


def ticks_once():
    """Within one measuring pass or one draw (nothing moves): each axis' ticks updated once.

    matplotlib updates an axis' ticks (locator, formatter, every Tick's position and label)
    each time it measures or draws the axis *or a sibling* (label alignment looks at every
    axis of the shared group), 4–8 times per axis and pass; the result is the same each time
    while no limit, position or size changes, which holds within one pass (not across the
    layout and the draw: the layout resizes the axes, and a locator's tick count depends on
    the axes' size).

    Within a pass only the ticks in view are made and updated (:func:`_ticks_in_view`), and
    their labels' extents are measured once (they are measured again for each sibling's label
    position)."""
    from matplotlib.axis import Axis

    _wrap_once(Axis, "_update_ticks", "ticks", lambda axis: id(axis), _ticks_in_view)
    _wrap_once(Axis, "_get_ticklabel_bboxes", "ticks",
               lambda axis, ticks, renderer: ("extents", id(axis), id(ticks), id(renderer)))
    _legends_once()
    return _scope("ticks", {})


def _legends_once() -> None:
    """Within a pass, a legend's boxes packed and its place found once (:func:`ticks_once`).

    A legend draws its box from its packers' extents and offsets, which each packer computes
    again for its parent's extent, for the legend's extent and for its own draw (depth
    squared), and looks for its place (``loc="best"``: every candidate against every line of
    the axes) once for its extent and again when drawn. Within a pass nothing they depend on
    moves; the key holds what a packer's result depends on of its own (sizes, padding,
    spacing, alignment, mode, the children shown: theirs are keyed alike) and the legend's
    place its box' size and location setting."""
    from matplotlib.legend import Legend
    from matplotlib.offsetbox import HPacker, VPacker

    for packer in (HPacker, VPacker):
        _wrap_once(packer, "_get_bbox_and_child_offsets", "ticks", _packer_key)
    _wrap_once(Legend, "_findoffset", "ticks", _place_key)


def _packer_key(box, renderer) -> tuple:
    return ("packed", id(box), id(renderer), box.width, box.height, box.pad, box.sep,
            box.align, box.mode, tuple(map(id, box.get_visible_children())))


def _place_key(legend, width, height, xdescent, ydescent, renderer) -> tuple | None:
    loc = legend._loc
    if not isinstance(loc, int | tuple):
        return None
    return ("place", id(legend), id(renderer), width, height, xdescent, ydescent, loc)


def _ticks_in_view(update_ticks, axis) -> list:
    """``Axis._update_ticks`` (the ticks to draw, their positions and labels set), making Tick
    objects only for the locations in the view interval.

    The locator gives a location beyond each end of the view (MaxNLocator rounds the range
    out to whole steps), and matplotlib makes, places and labels a Tick for each of them only
    to leave them out of the drawing: a fifth of the report's Tick objects, the costliest
    objects of a figure. Here the labels are formatted from all the locations as before (a
    ScalarFormatter's format and offset look at all of them), the in-view test is
    matplotlib's own (the interval in display coordinates, with its tolerance) and the kept
    locations go to the axis' first Ticks in order, which are drawn as before: all of an
    axis' Ticks have the same properties (a new one copies the first one's). A 3-d axis
    (its view has margins of its own) is left to ``update_ticks``."""
    from matplotlib.ticker import NullLocator

    if getattr(getattr(axis, "axes", None), "name", None) == "3d":
        return update_ticks(axis)
    drawn = []
    for ticker, kw, get_ticks, get_locs in (
            (axis.major, axis._major_tick_kw, axis.get_major_ticks, axis.get_majorticklocs),
            (axis.minor, axis._minor_tick_kw, axis.get_minor_ticks, axis.get_minorticklocs)):
        if not axis._tick_group_visible(kw) or isinstance(ticker.locator, NullLocator):
            continue
        locs = get_locs()
        labels = ticker.formatter.format_ticks(locs)
        keep = in_view(axis, locs)
        ticks = get_ticks(len(keep))
        for tick, i in zip(ticks, keep, strict=True):
            tick.update_position(locs[i])
            tick.label1.set_text(labels[i])
            tick.label2.set_text(labels[i])
        drawn += ticks
    return drawn


def in_view(axis, locs) -> list[int]:
    """The indices of the tick locations ``locs`` that matplotlib draws on ``axis``: those in
    its view interval, by matplotlib's own test (display coordinates, with its tolerance). A
    locator also returns locations beyond each end (whole steps, a log locator's decades)."""
    transform = axis.get_transform()
    interval = transform.transform(sorted(axis.get_view_interval()))
    return [i for i, loc in enumerate(locs) if _in_view(transform, interval, loc)]


def _in_view(transform, interval, loc) -> bool:
    from matplotlib import transforms

    try:
        loc_t = transform.transform(loc)
    except AssertionError:  # a masked value of some scales (as in matplotlib)
        return False
    return transforms._interval_contains_close(interval, loc_t)


def text_layouts():
    """Within the figures a thread draws: a text's layout computed once for all texts alike.

    ``Text._get_layout`` (the extents and offsets of a text's lines, without its position) is
    computed each time a text is measured (the layout's measuring pass: tick labels 2–4 times,
    as siblings of a shared axis) and again when it is drawn, and the same tick label strings
    come back on every axes of a figure and in every figure; each time it looks the font up
    again and asks the renderer for the metrics. Its result depends only on what the key
    holds: the string, the font properties, rotation and alignments, line spacing, math
    parsing, the figure's dpi and the renderer's kind (the layout pass and the SVG have
    renderers of the same kind at the same dpi, and a renderer's text metrics depend on
    nothing else: the SVG renderer's come from the font at 72 dpi), so the memo, a key of
    values only, lasts from figure to figure (:data:`_LAYOUTS_KEPT` at most). Wrapped text
    (its lines depend on the text's place) and TeX are not kept."""
    from matplotlib.text import Text

    _wrap_once(Text, "_get_layout", "layouts", _layout_key, hold=False)
    kept = getattr(_PASS, "lasting_layouts", None)
    if kept is None or len(kept) > _LAYOUTS_KEPT:
        kept = _PASS.lasting_layouts = {}
    return _scope("layouts", kept)


#: the most text layouts :func:`text_layouts` keeps from figure to figure (the 47 figures of
#: the default report have ≈ 500 different ones)
_LAYOUTS_KEPT = 20_000


def _layout_key(text, renderer) -> tuple | None:
    if text.get_wrap() or text.get_usetex():
        return None
    inner = getattr(renderer, "_renderer", None)  # a MixedModeRenderer's vector renderer
    return (text.get_text(), tuple(text.get_fontproperties().__dict__.values()),
            text.get_rotation(), text.get_rotation_mode(), text.get_horizontalalignment(),
            text.get_verticalalignment(), text._multialignment, text.get_linespacing(),
            text.get_parse_math(), text.get_figure(root=True).dpi, type(renderer),
            type(inner))


def marker_copies():
    """Within one figure: a marker copied (``MarkerStyle(other_marker)``) without a deep copy.

    Each new Tick copies the first tick's properties (``Axis._copy_tick_props``), and each of
    its three lines copies the marker with ``copy.deepcopy`` of the marker's state, which
    reaches through the bound ``_marker_function`` into a deep copy of the whole source
    marker again: about fifty ``deepcopy`` calls a line, a tenth of a report figure's Python
    calls. The copy here is equal value for value: what cannot change is shared (strings,
    numbers, enums, the identity transform, the marker's paths, which no marker or line ever
    modifies: a marker's path is replaced, never written to), an ``Affine2D`` is copied (it is
    mutable: ``rotated()`` changes the copy's own), the marker function is bound to the copy
    (the deep copy bound it to a copy of the source: the same function of the same state),
    anything else is deep-copied as before."""
    from matplotlib.markers import MarkerStyle

    method = MarkerStyle._set_marker
    if not getattr(method, "_jointlab_memo", False):

        def set_marker(self, marker):
            if getattr(_PASS, "markers", False) and isinstance(marker, MarkerStyle):
                self.__dict__ = _marker_state(marker.__dict__, self, MarkerStyle)
            else:
                method(self, marker)

        set_marker._jointlab_memo = True
        set_marker.__wrapped__ = method
        MarkerStyle._set_marker = set_marker
    return _scope("markers", True)


def _marker_state(state: dict, new, marker_class) -> dict:
    """A copy of a MarkerStyle's ``__dict__`` for the marker ``new`` (:func:`marker_copies`)."""
    from matplotlib.path import Path
    from matplotlib.transforms import Affine2D, IdentityTransform

    out = {}
    for key, value in state.items():
        if isinstance(value, _SHARED) or (isinstance(value, Path)
                                          and key in ("_path", "_alt_path")):
            out[key] = value
        elif type(value) is Affine2D:
            out[key] = Affine2D(value.get_matrix())  # a copy of the matrix
        elif type(value) is IdentityTransform:
            out[key] = value
        elif isinstance(value, MethodType) and isinstance(value.__self__, marker_class):
            out[key] = MethodType(value.__func__, new)
        else:
            out[key] = copy.deepcopy(value)
    return out


#: marker state shared by a copy: immutable values
_SHARED = (str, int, float, bool, type(None), enum.Enum)


def tick_clones():
    """Within one figure: Ticks copied from a Tick made by matplotlib.

    Every Tick of an axis is made alike (``Axis._get_tick``: the axis' tick parameters, the
    rcParams, the axes' tick transforms) and then styled from the axis' first Tick; making
    one (three Line2D and two Text objects, each through all its property setters) was the
    costliest single item of a report figure. Here the first Tick made for an axis and kind
    (major/minor) is kept untouched as a prototype, and every Tick asked for is a copy of it
    (:func:`_cloned_tick`: the same state, its mutable parts copied) as long as what a Tick
    is made from is the same: equal tick parameters, the very same rcParams values and tick
    transforms (a spine moved elsewhere gives a new transform: a new prototype). The axes of
    a figure whose spines stand where matplotlib puts them (their tick transforms are the
    axes' own grid transform) share the prototype: a copy then gets the other axes and the
    transforms a Tick made there gets (:func:`_moved_to`). Only plain rectilinear x/y axes;
    anything the copy does not know makes the Tick the usual way."""
    from matplotlib.axis import Axis

    method = Axis._get_tick
    if not getattr(method, "_jointlab_memo", False):

        def get_tick(axis, major):
            made = getattr(_PASS, "protos", None)
            inputs = None if made is None else _tick_inputs(axis, major)
            if inputs is None:
                return method(axis, major)
            own = made.get((id(axis), major))
            if own is not None and _same_inputs(own[1], inputs, own=True):
                return _cloned_tick(own[2]) or method(axis, major)
            plain = _plain_spines(inputs)
            other = made.get((type(axis), major)) if plain else None
            if other is not None and _same_inputs(other[1], inputs, own=False):
                tick = _cloned_tick(other[2])
                return method(axis, major) if tick is None else \
                    _moved_to(tick, axis, inputs, made)
            kept = made[(id(axis), major)] = (axis, inputs, method(axis, major))
            if plain:
                made[(type(axis), major)] = kept
            return _cloned_tick(kept[2]) or method(axis, major)

        get_tick._jointlab_memo = True
        get_tick.__wrapped__ = method
        Axis._get_tick = get_tick
    return _scope("protos", {})


def _tick_inputs(axis, major) -> tuple | None:
    """What ``Axis._get_tick`` makes a Tick from (None: an axis whose Ticks are not copied):
    the tick parameters, the rcParams' values, the figure, the axes' tick transforms."""
    import matplotlib
    from matplotlib.axis import XAxis, XTick, YAxis, YTick

    axes = getattr(axis, "axes", None)
    kind = type(axis)
    if kind not in (XAxis, YAxis) or axis._tick_class is not (XTick if kind is XAxis else
                                                             YTick) \
            or getattr(axes, "name", None) != "rectilinear":
        return None
    where = axes.get_xaxis_transform if kind is XAxis else axes.get_yaxis_transform
    figure = axes.get_figure(root=False)
    return (dict(axis._major_tick_kw if major else axis._minor_tick_kw),
            list(dict.values(matplotlib.rcParams)), (figure, figure.dpi_scale_trans),
            (where("tick1"), where("tick2"), where("grid")))


def _plain_spines(inputs) -> bool:
    """Whether both spines of the axis stand where matplotlib puts them (its tick transforms
    are then the axes' grid transform itself)."""
    tick1, tick2, grid = inputs[3]
    return tick1 is grid and tick2 is grid


def _same_inputs(kept: tuple, now: tuple, *, own: bool) -> bool:
    """Whether a Tick made from ``now`` is made as one from ``kept`` (``own``: on the same
    axes, its tick transforms compared too)."""
    import operator

    try:
        same_kw = bool(kept[0] == now[0])
    except (ValueError, TypeError):  # an array-valued parameter: not compared
        return False
    return (same_kw and len(kept[1]) == len(now[1])
            and all(map(operator.is_, kept[1], now[1]))
            and all(map(operator.is_, kept[2], now[2]))
            and (not own or all(map(operator.is_, kept[3], now[3]))))


def _moved_to(tick, axis, inputs, made: dict):
    """``tick`` (a copy of a prototype made on other axes of the figure, :func:`_same_inputs`
    but for the axes) as made on ``axis``: its axes, the lines' transform (the grid transform,
    :func:`_plain_spines`) and its labels' (``XTick.__init__``: the axes' text transforms at
    the tick's pad, made once per axis and pad in the figure's ``made``: the Ticks of an axis
    share their labels' transforms anyway, each new one takes the first one's)."""
    from matplotlib.axis import XAxis

    axes = axis.axes
    tick.__dict__["_axes"] = axes  # the Artist.axes setter refuses to move an artist
    grid = inputs[3][2]
    for line in (tick.tick1line, tick.tick2line, tick.gridline):
        line._transform = grid
    pad = tick._pad
    kept = made.get(("labels", id(axis), pad))
    if kept is None:
        text1, text2 = ((axes.get_xaxis_text1_transform, axes.get_xaxis_text2_transform)
                        if type(axis) is XAxis else
                        (axes.get_yaxis_text1_transform, axes.get_yaxis_text2_transform))
        kept = made[("labels", id(axis), pad)] = (axis, text1(pad)[0], text2(pad)[0])
    tick.label1._transform, tick.label2._transform = kept[1], kept[2]
    return tick


#: a Tick's parts, each copied with it
_TICK_PARTS = ("tick1line", "tick2line", "gridline", "label1", "label2")


def _cloned_tick(proto):
    """A new Tick equal to ``proto`` (made by matplotlib, never used), or None when some of
    its state is of a kind :func:`_cloned_artist` does not copy."""
    tick = _cloned_artist(proto, keep=_TICK_PARTS)
    if tick is None:
        return None
    for name in _TICK_PARTS:
        part = _cloned_artist(getattr(proto, name))
        if part is None:
            return None
        tick.__dict__[name] = part
    return tick


def _cloned_artist(artist, keep=()):
    """A copy of ``artist``'s state: values matplotlib replaces rather than changes shared
    (numbers, strings, enums, tuples, transforms, markers, paths, functions, its axes and
    figure, the Artists named in ``keep``), lists, dicts, arrays and font properties copied,
    a new empty callback registry; None for anything else (a callback registered, a bbox
    patch, sticky edges...). A line's data is marked stale, so that it recomputes its own
    arrays and path from its data."""
    state = {}
    for key, value in artist.__dict__.items():
        kind = _COPY.get(type(value)) or _copy_kind(type(value))
        if kind == "artist" and (key in ("_axes", "_parent_figure") or key in keep):
            pass
        elif kind == "callbacks":
            if value.callbacks or value._signals != ["pchanged"]:
                return None
            value = type(value)(signals=["pchanged"])
        elif kind == "copy":
            value = value.copy()
        elif kind != "share":
            return None
        state[key] = value
    new = object.__new__(type(artist))
    new.__dict__ = state
    if "_invalidx" in state:  # a Line2D
        new._invalidx = new._invalidy = True
    return new


#: how :func:`_cloned_artist` copies a value, by its type (filled by :func:`_copy_kind`)
_COPY: dict[type, str] = {}


def _copy_kind(kind: type) -> str:
    import types

    import numpy as np
    from matplotlib.artist import Artist
    from matplotlib.cbook import CallbackRegistry
    from matplotlib.font_manager import FontProperties
    from matplotlib.markers import MarkerStyle
    from matplotlib.path import Path
    from matplotlib.transforms import TransformNode

    if issubclass(kind, _SHARED + (TransformNode, MarkerStyle, Path, types.FunctionType)) \
            or kind is tuple:
        how = "share"
    elif kind in (list, dict, np.ndarray, FontProperties):
        how = "copy"
    elif kind is CallbackRegistry:
        how = "callbacks"
    elif issubclass(kind, Artist):
        how = "artist"
    else:
        how = "other"
    _COPY[kind] = how
    return how


def cheap_setters():
    """Within one figure: an empty ``Artist.set()`` returned at once, and the clip box an axis
    gives itself and its Ticks made once per call.

    Every Tick's ``_apply_params`` (each ``set_tick_params``: every axes' ``grid()`` when it is
    created) calls ``set()`` on its five parts, most often with nothing to set: matplotlib
    then normalises the empty arguments and loops over none, which changes nothing and
    returns ``[]``, as here. ``Axis.set_clip_path`` (each new axes and each reset of its
    Ticks) clips itself, each Tick and each grid line to the axes' patch, and for a rectangle
    each makes the same box (the unit box through the rectangle's transform as it stands) of
    new transforms; here they share one, as Ticks copied from the first share its clip box
    anyway (``Axis._copy_tick_props``)."""
    from matplotlib.artist import Artist
    from matplotlib.axis import Axis

    method = Artist.set
    if not getattr(method, "_jointlab_memo", False):

        def set_(self, **kwargs):
            if not kwargs and getattr(_PASS, "setters", False):
                return []
            return method(self, **kwargs)

        functools.update_wrapper(set_, method)  # its signature and docstring, as matplotlib's
        set_._jointlab_memo = True
        Artist.set = set_
    clip = Artist.set_clip_path
    if not getattr(clip, "_jointlab_memo", False):
        axis_clip = Axis.set_clip_path

        def set_axis_clip(axis, path, transform=None):
            if not getattr(_PASS, "setters", False):
                return axis_clip(axis, path, transform)
            with _scope("clips", {}):
                return axis_clip(axis, path, transform)

        def set_clip(artist, path, transform=None):
            from matplotlib.patches import Rectangle
            from matplotlib.transforms import Bbox, TransformedBbox

            boxes = getattr(_PASS, "clips", None)
            if boxes is None or transform is not None or type(path) is not Rectangle:
                return clip(artist, path, transform)
            kept = boxes.get(id(path))
            if kept is None:  # what Artist.set_clip_path makes for a rectangle
                kept = boxes[id(path)] = (path, TransformedBbox(Bbox.unit(),
                                                                path.get_transform()))
            artist.clipbox = kept[1]
            artist._clippath = None
            artist.pchanged()
            artist.stale = True

        for wrapper, wrapped in ((set_axis_clip, axis_clip), (set_clip, clip)):
            wrapper._jointlab_memo = True
            wrapper.__wrapped__ = wrapped
        Axis.set_clip_path = set_axis_clip
        Artist.set_clip_path = set_clip
    return _scope("setters", True)


def bbox_unions():
    """Within one figure: ``Bbox.union`` from one array of all the boxes' corners.

    matplotlib's takes each box's ``xmin``, ``xmax``, ``ymin`` and ``ymax``, each a numpy
    reduction over the box's points, then the reduction over those: ten small numpy calls a
    box, a few percent of a report figure (the layout unites every axes' parts, every
    spine's extent...). The result is the same floats: the least and greatest of the same
    coordinates (a NaN as in numpy's own)."""
    from matplotlib.transforms import BboxBase

    method = BboxBase.__dict__["union"].__func__
    if not getattr(method, "_jointlab_memo", False):

        def union(bboxes):
            if not getattr(_PASS, "unions", False) or not len(bboxes):
                return method(bboxes)
            return _union(bboxes)

        union._jointlab_memo = True
        union.__wrapped__ = method
        BboxBase.union = staticmethod(union)
    return _scope("unions", True)


def _union(bboxes):
    import numpy as np
    from matplotlib.transforms import Bbox

    corners = np.array([box.get_points() for box in bboxes], dtype=float)
    xs, ys = corners[:, :, 0], corners[:, :, 1]
    return Bbox([[xs.min(), ys.min()], [xs.max(), ys.max()]])


def flat_ticks():
    """Within one draw: an axis' ticks drawn as one line per part instead of Tick by Tick.

    matplotlib draws each Tick as its own group of five artists (grid line, two tick marks,
    two labels; each line a full ``Line2D.draw``): a fifth of a report figure's drawing. Here
    (``Axis.draw`` as matplotlib's, :func:`_draw_ticks`) the grid lines of an axis are one
    line (the segments apart, as separate subpaths), each side's tick marks one marker line
    at all locations, and the labels are drawn as before, when every Tick has the same
    properties (a new Tick copies the first one's); else Tick by Tick. The picture is the
    same: the same segments, marks and texts with the same styles; only their grouping in
    the SVG differs (the grid lines of one axis are clipped to the axes and the labels lie
    outside them, so drawing all grid lines before the labels hides nothing)."""
    from matplotlib import artist
    from matplotlib.axis import Axis

    method = Axis.draw
    if not getattr(method, "_jointlab_memo", False):
        flat = artist.allow_rasterization(_draw_axis)  # as matplotlib's own draw is

        def draw(axis, renderer):
            if not getattr(_PASS, "flat", False) or \
                    getattr(getattr(axis, "axes", None), "name", None) != "rectilinear":
                return method(axis, renderer)  # polar ticks turn one by one: left as they are
            return flat(axis, renderer)

        draw._jointlab_memo = True
        draw._supports_rasterization = True
        draw.__wrapped__ = method
        Axis.draw = draw
    return _scope("flat", True)


def _draw_axis(axis, renderer) -> None:
    """matplotlib's ``Axis.draw`` (3.8-3.11) with the ticks drawn by :func:`_draw_ticks`."""
    import matplotlib.axis

    if not axis.get_visible():
        return
    renderer.open_group(matplotlib.axis.__name__, gid=axis.get_gid())
    ticks = axis._update_ticks()
    tlb1, tlb2 = axis._get_ticklabel_bboxes(ticks, renderer)
    _draw_ticks(ticks, renderer)
    axis._update_label_position(renderer)
    axis.label.draw(renderer)
    axis._update_offset_text_position(tlb1, tlb2)
    axis.offsetText.set_text(axis.major.formatter.get_offset())
    axis.offsetText.draw(renderer)
    renderer.close_group(matplotlib.axis.__name__)
    axis.stale = False


#: the most ticks of one axis drawn as one line (fewer than the 128 vertices from which
#: matplotlib simplifies a path, so the segments stay exactly as drawn one by one)
_FLAT_MAX = 40


def _draw_ticks(ticks, renderer) -> None:
    parts = ("gridline", "tick1line", "tick2line")
    lines = {part: [getattr(t, part) for t in ticks] for part in parts}
    if (not ticks or len(ticks) > _FLAT_MAX or not all(t.get_visible() for t in ticks)
            or not all(_uniform(lines[p]) for p in parts)
            or any(t.get_gid() or t.get_url() for t in ticks)):
        for tick in ticks:
            tick.draw(renderer)
        return
    for part in parts:
        if lines[part][0].get_visible():
            _joined(lines[part]).draw(renderer)
    for tick in ticks:
        tick.label1.draw(renderer)
        tick.label2.draw(renderer)
        tick.stale = False


def _line_style(line) -> tuple:
    m = line._marker
    return (line.get_visible(), line._transform, line._clippath, line.clipbox, line._clipon,
            tuple(m.get_transform().get_matrix().ravel()),
            line._alpha, line._color, line._linewidth, line._linestyle, line._dash_pattern,
            line._gapcolor, m.get_marker(), m.get_fillstyle(), line._markersize,
            line._markeredgewidth, line._markeredgecolor, line._markerfacecolor,
            line._markerfacecoloralt, line._antialiased, line.get_gid(), line.get_url(),
            line.get_snap(), tuple(line.get_path_effects()), line.get_sketch_params(),
            line.get_rasterized(), line.get_agg_filter(), line._drawstyle,
            line._dashcapstyle, line._dashjoinstyle, line._solidcapstyle,
            line._solidjoinstyle, line.get_markevery(), type(line))


def _uniform(lines) -> bool:
    first = _line_style(lines[0])
    try:
        return all(_line_style(line) == first for line in lines[1:])
    except (ValueError, TypeError):  # an array-valued property: not compared, not joined
        return False


def _joined(lines):
    """One Line2D with the data of ``lines`` (all styled alike, :func:`_uniform`) one after the
    other, a NaN row between them (a new subpath), styled as the first: a copy of the first
    (:func:`_cloned_artist`) with the joined data, neither id nor link of its own (a new
    Line2D through all its setters, then styled from the first, was a fifth of the draw)."""
    import numpy as np

    first = lines[0]
    gap = np.full((1, 2), np.nan)
    xy = np.concatenate([part for line in lines for part in (line.get_xydata(), gap)][:-1])
    joined = _cloned_artist(first)
    if joined is None:
        return _new_joined(first, xy)
    joined.set_data(xy[:, 0], xy[:, 1])
    joined._gid = joined._url = None
    return joined


def _new_joined(first, xy):
    """:func:`_joined` for a line whose state :func:`_cloned_artist` does not copy."""
    from matplotlib.lines import Line2D

    joined = Line2D(xy[:, 0], xy[:, 1])
    joined.update_from(first)
    joined.set_figure(first.get_figure(root=False))
    joined.set_antialiased(first.get_antialiased())
    joined.set_snap(first.get_snap())
    joined.set_markevery(first.get_markevery())
    return joined
