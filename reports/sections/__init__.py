"""Report sections: each module turns one artifact into a :class:`Section` of blocks.

A block is a small dict that the template renders generically:

* ``{"type": "figure", "svg": Markup, "caption": str, "figure": "Fig. 5.6" | None}``
* ``{"type": "missing", "text": str}``      — a figure or table that is not available
* ``{"type": "table", "caption": str, "columns": [str], "rows": [[cell]]}`` where a cell is a
  string or ``{"text": str, "class": str}``
* ``{"type": "note", "text": str, "level": "info" | "warning"}``
* ``{"type": "list", "caption": str, "items": [str], "level": ...}``
* ``{"type": "pre", "caption": str, "text": str}``
* ``{"type": "heading", "text": str, "id": str}``
* ``{"type": "details", "summary": str, "blocks": [block], "open": bool}`` — collapsed
  (``<details>``) long material: raw tables, pole lists
* ``{"type": "claims", "caption": str, "items": [{"text", "holds", "value", "note"}]}`` —
  a pass/fail list

Only ``svg`` is :class:`markupsafe.Markup` (made by :func:`reports.figures.render_svg` from our
own drawing code); every other string — names, file names, columns, project text — is plain
text and autoescaped by Jinja2.

May import: :mod:`reports.figures`, markupsafe; a section module imports this one, its
figures module and the :mod:`sysid`/:mod:`design` types it draws.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

from markupsafe import Markup

from reports.figures import NoData, num, render_svg, reprefix


@dataclass
class Section:
    """One top-level report section (``<section id=...>``)."""

    id: str
    title: str
    blocks: list[dict] = field(default_factory=list)
    available: bool = True
    #: made by a command of its own (``jointlab export``): its absence is normal, so it is not
    #: listed in the page's "not in this report" line (the section itself says how to add it)
    optional: bool = False
    figure_numbers: list[str] = field(default_factory=list)


class Builder:
    """Makes blocks; numbers figures so that SVG element ids stay unique on the page.

    Figures are *deferred*: :meth:`figure` returns a placeholder block at once and
    :meth:`render` draws every figure afterwards, in ``workers`` forked processes when there
    are enough of them (each figure is an independent matplotlib ``Figure`` with a fixed id
    prefix and hash salt, so the SVG is the same byte for byte whichever process draws it),
    and fills the placeholders in place, in order.
    """

    def __init__(self, drawn: dict[str, tuple[tuple, tuple[str, str]]] | None = None):
        self.n_figures = 0
        self.problems: list[str] = []
        self._pending: list[tuple[dict, dict]] = []
        #: figures drawn earlier (:meth:`draw_pending`): key -> (signature, outcome)
        self._drawn = drawn or {}
        #: the part of the page being built (:meth:`part`) and its figures so far
        self._part, self._in_part = "page", 0

    @contextmanager
    def part(self, name: str) -> Iterator[None]:
        """Figures made inside are keyed ``name.i`` (their order within the part), not by their
        number on the page: a part's figures drawn ahead by whoever has its artifact (a worker
        of ``jointlab run``) are found again whatever comes before them on the page."""
        outer = self._part, self._in_part
        self._part, self._in_part = name, 0
        try:
            yield
        finally:
            self._part, self._in_part = outer

    def figure(self, draw: Callable, data, *, caption: str, figure: str | None = None,
               nrows: int = 1, ncols: int = 1, size=(6.4, 3.4), sharex=False) -> dict:
        """A figure block, or a ``missing`` block saying why it is not available (filled in by
        :meth:`render`)."""
        self.n_figures += 1
        self._in_part += 1
        block = {"type": "pending", "caption": caption, "figure": figure}
        job = dict(draw=draw, data=data, nrows=nrows, ncols=ncols, size=size, sharex=sharex,
                   prefix=f"f{self.n_figures}", key=f"{self._part}.{self._in_part}")
        name = getattr(draw, "__qualname__", type(draw).__name__)
        job["signature"] = (caption, figure, f"{draw.__module__}.{name}", nrows, ncols,
                            tuple(size), sharex)
        self._pending.append((block, job))
        return block

    def draw_pending(self, *, workers: int = 1) -> dict[str, tuple[tuple, tuple[str, str]]]:
        """Draw the pending figures now and return them (key -> (signature, outcome)) for a
        later Builder that makes the same figures from the same artifacts (``drawn``). Their
        element ids carry the key (the page number is not known yet); :meth:`render` gives them
        the page's."""
        pending, self._pending = self._pending, []
        jobs = [{**job, "prefix": _ahead_prefix(job["key"])} for _block, job in pending]
        outcomes = _draw_all(jobs, workers)
        return {job["key"]: (job["signature"], out)
                for job, out in zip(jobs, outcomes, strict=True)}

    def render(self, *, workers: int = 1) -> None:
        """Draw every pending figure (``workers`` > 1: in that many forked processes); a figure
        given as ``drawn`` with the same key and signature is taken as drawn."""
        pending, self._pending = self._pending, []
        earlier = [self._drawn.get(job["key"], (None, None)) for _block, job in pending]
        todo = [job for (_block, job), (sig, _out) in zip(pending, earlier, strict=True)
                if sig != job["signature"]]
        fresh = iter(_draw_all(todo, workers))
        outcomes = [_renumbered(out, job) if sig == job["signature"] else next(fresh)
                    for (_block, job), (sig, out) in zip(pending, earlier, strict=True)]
        for (block, _job), (kind, text) in zip(pending, outcomes, strict=True):
            caption, figure = block["caption"], block["figure"]
            label = f"{figure}: " if figure else ""
            block.clear()
            if kind == "svg":
                block.update(type="figure", svg=Markup(text), caption=caption, figure=figure)
            elif kind == "nodata":
                block.update(missing(f"{label}{caption} — not available ({text})."))
            else:
                self.problems.append(f"{caption}: {text}")
                block.update(missing(f"{label}{caption} — could not be drawn from the artifact "
                                     f"({text})."))


def _ahead_prefix(key: str) -> str:
    """The element-id prefix of a figure drawn ahead (:meth:`Builder.draw_pending`)."""
    return "ahead-" + key.replace(".", "-")


def _renumbered(outcome: tuple[str, str], job: dict) -> tuple[str, str]:
    """A figure drawn ahead with the ids of its place on the page (as if drawn there)."""
    kind, text = outcome
    return (kind, reprefix(text, _ahead_prefix(job["key"]), job["prefix"])) if kind == "svg" \
        else outcome


#: the jobs of the render in progress, inherited by forked workers (nothing is pickled but the
#: index and the SVG text)
_JOBS: list[dict] = []


def _draw(i: int) -> tuple[str, str]:
    job = _JOBS[i]
    draw, data, n = job["draw"], job["data"], job["nrows"] * job["ncols"]
    try:
        return "svg", render_svg(lambda axes: draw(axes if n > 1 else axes[0], data),
                                 nrows=job["nrows"], ncols=job["ncols"], size=job["size"],
                                 sharex=job["sharex"], prefix=job["prefix"])
    except NoData as exc:
        return "nodata", str(exc)
    except (ValueError, TypeError, KeyError, IndexError, ZeroDivisionError) as exc:
        return "problem", f"{type(exc).__name__}: {exc}"


def _worker_signals() -> None:
    """In a figure worker: the default SIGTERM (a forked worker inherits the caller's handler,
    which would print a traceback when the pool is terminated) and no SIGINT (Ctrl-C reaches
    the whole process group; the caller handles it and stops the pool)."""
    import signal

    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _draw_all(jobs: list[dict], workers: int) -> list[tuple[str, str]]:
    global _JOBS
    _JOBS = jobs
    try:
        if workers > 1 and len(jobs) > 2 * workers:
            import multiprocessing

            try:
                ctx = multiprocessing.get_context("fork")
            except ValueError:  # pragma: no cover - platforms without fork
                ctx = None
            if ctx is not None:
                try:
                    pool = ctx.Pool(workers, initializer=_worker_signals)
                except (AssertionError, OSError):  # e.g. inside a daemonic worker: draw here
                    pool = None
                if pool is not None:
                    try:
                        out = pool.map(_draw, range(len(jobs)), chunksize=1)
                    except BaseException:   # an error or Ctrl-C in the caller: stop them now
                        pool.terminate()
                        raise
                    pool.close()            # the normal end: let them exit, no SIGTERM
                    pool.join()
                    return out
        return [_draw(i) for i in range(len(jobs))]
    finally:
        _JOBS = []


def report_workers() -> int:
    """Processes drawing the report's figures: ``$JOINTLAB_REPORT_WORKERS``, else the number of
    CPUs (at most 4)."""
    import os

    env = os.environ.get("JOINTLAB_REPORT_WORKERS", "").strip()
    if env.isdigit() and int(env) >= 1:
        return int(env)
    return max(1, min(4, os.cpu_count() or 1))


def missing(text: str) -> dict:
    return {"type": "missing", "text": text}


def note(text: str, level: str = "info") -> dict:
    return {"type": "note", "text": text, "level": level}


def heading(text: str) -> dict:
    return {"type": "heading", "text": text, "id": slug(text)}


def details(summary: str, blocks: list, *, open_: bool = False) -> dict:
    """Collapsed long material (expanded when printing)."""
    return {"type": "details", "summary": str(summary), "blocks": [b for b in blocks if b],
            "open": bool(open_)}


def table(columns, rows, caption: str = "") -> dict:
    return {"type": "table", "columns": [str(c) for c in columns], "rows": rows,
            "caption": caption}


def items(values, caption: str = "", level: str = "info") -> dict:
    return {"type": "list", "items": [str(v) for v in values], "caption": caption,
            "level": level}


def slug(text: str) -> str:
    s = re.sub(r"[^a-z0-9]+", "-", str(text).lower()).strip("-")
    return s or "x"


def fmt(value, digits: int = 4) -> str:
    """A value for a table cell: numbers to ``digits`` significant digits, ``"inf"`` to ∞,
    lists joined, None to an em dash."""
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, str):
        if value in ("inf", "-inf"):
            return "∞" if value == "inf" else "−∞"
        return value
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "NaN"
        if math.isinf(value):
            return "∞" if value > 0 else "−∞"
        return f"{value:.{digits}g}"
    if isinstance(value, list | tuple):
        return ", ".join(fmt(v, digits) for v in value)
    if isinstance(value, dict):
        if {"min", "max"} <= value.keys():
            return f"{fmt(value['min'], digits)} … {fmt(value['max'], digits)}"
        return "; ".join(f"{k} = {fmt(v, digits)}" for k, v in value.items())
    return str(value)


def fmt_complex(value) -> str:
    """A pole given as ``[re, im]`` (stability.py's encoding) or a real number."""
    if isinstance(value, list | tuple) and len(value) == 2 and all(
            num(v) is not None for v in value):
        re_, im = num(value[0]), num(value[1])
        if im == 0:
            return fmt(re_)
        return f"{fmt(re_)} {'+' if im > 0 else '−'} {fmt(abs(im))}j"
    return fmt(value)


def cell(text: str, cls: str) -> dict:
    return {"text": text, "class": cls}


def status_cell(passed) -> dict:
    """Pass/fail with colour (class) AND a text label, never colour alone."""
    if passed is True:
        return cell("PASS", "pass")
    if passed is False:
        return cell("FAIL", "fail")
    return cell("n/a", "na")


def kv_table(data: dict, caption: str = "", *, skip=()) -> dict | None:
    """A two-column table of a dict's scalar (or short list) entries."""
    rows = []
    for k, v in data.items():
        if k in skip or isinstance(v, dict) and not ({"min", "max"} <= v.keys()):
            continue
        if isinstance(v, list) and (len(v) > 12 or any(isinstance(x, dict | list) for x in v)):
            continue
        rows.append([str(k), fmt(v)])
    return table(["quantity", "value"], rows, caption) if rows else None


def records_table(records: list, caption: str = "", *, max_rows: int = 200) -> dict | None:
    """A table of a list of flat dicts (columns: the union of keys, in first-seen order)."""
    recs = [r for r in records if isinstance(r, dict)]
    if not recs:
        return None
    cols: list[str] = []
    for r in recs:
        for k, v in r.items():
            if k not in cols and not (isinstance(v, list) and len(v) > 12):
                cols.append(k)
    rows = [[fmt(r.get(c)) for c in cols] for r in recs[:max_rows]]
    if len(recs) > max_rows:
        caption += f" (first {max_rows} of {len(recs)} rows)"
    return table(cols, rows, caption)
