"""Memos of work matplotlib repeats while one report figure is laid out and drawn.

matplotlib recomputes the same things many times per figure: an axis' ticks each time the axis
*or a sibling* is measured or drawn (:func:`ticks_once`), a text's layout (its lines' extents
and offsets) each time the text is measured or drawn (:func:`text_layouts`). Each memo is one
lasting wrapper of the matplotlib method (:func:`_wrap_once`) that calls it straight through
unless the calling thread is inside the memo's context, so threads drawing figures at once, a
pass that raises, or matplotlib used anywhere else never see a result kept for another figure.

May import: matplotlib and the standard library.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable, Iterator

#: the memos of the figure being drawn, per thread (``ticks``, ``layouts``: key -> result)
_PASS = threading.local()


def _wrap_once(cls, name: str, slot: str, key: Callable) -> None:
    """``cls.name`` memoised in ``_PASS.<slot>`` while that is a dict (else called through):
    ``key(self, *args)`` is the memo's key, None for a call that is not kept. The memo holds
    ``self`` with the result, so that a key made of ``id(self)`` is never reused."""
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
            kept = done[k] = (self, method(self, *args))
        return kept[1]

    memo._jointlab_memo = True
    memo.__wrapped__ = method
    setattr(cls, name, memo)


@contextlib.contextmanager
def _memo(slot: str) -> Iterator[None]:
    outer = getattr(_PASS, slot, None)
    setattr(_PASS, slot, {})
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
    the axes' size)."""
    from matplotlib.axis import Axis

    _wrap_once(Axis, "_update_ticks", "ticks", lambda axis: id(axis))
    return _memo("ticks")


def text_layouts():
    """Within one figure: a text's layout computed once for all texts alike.

    ``Text._get_layout`` (the extents and offsets of a text's lines, without its position) is
    computed each time a text is measured (the layout's measuring pass: tick labels 2–4 times,
    as siblings of a shared axis) and again when it is drawn, and the same tick label strings
    come back on every axes of a figure; each time it looks the font up again and asks the
    renderer for the metrics. Its result depends only on what the key holds: the string, the
    font properties, rotation and alignments, line spacing, math parsing, the figure's dpi
    and the renderer's kind (the layout pass and the SVG have renderers of the same kind at
    the same dpi). Wrapped text (its lines depend on the text's place) and TeX are not kept."""
    from matplotlib.text import Text

    _wrap_once(Text, "_get_layout", "layouts", _layout_key)
    return _memo("layouts")


def _layout_key(text, renderer) -> tuple | None:
    if text.get_wrap() or text.get_usetex():
        return None
    inner = getattr(renderer, "_renderer", None)  # a MixedModeRenderer's vector renderer
    return (text.get_text(), tuple(text.get_fontproperties().__dict__.values()),
            text.get_rotation(), text.get_rotation_mode(), text.get_horizontalalignment(),
            text.get_verticalalignment(), text._multialignment, text.get_linespacing(),
            text.get_parse_math(), text.get_figure(root=True).dpi, type(renderer),
            type(inner))
