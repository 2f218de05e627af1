"""Virtual muscles and bio-inspired control (``muscle.json``), when configured: stiffness and
viscosity against angle (Figs. 2.6–2.9), spline knots (Table 2.5), stiffness nodes (Table 2.4,
Fig. 2.14), the NLP result (optimal setup, Section 3.3), stiffness surfaces (Figs. 3.11, 3.13)
and controller simulations (Figs. 3.2, 3.8, 4.9)."""

from __future__ import annotations

from reports.figures import muscle as fig
from reports.figures.generic import draw_plot_spec, is_plot_spec
from reports.sections import (
    Builder,
    Section,
    fmt,
    heading,
    kv_table,
    note,
    records_table,
)

TABLES = {"spline_knots": "Spline knots and RMS error against the Gaussian (Table 2.5)",
          "node_table_2_4": "Stiffness nodes (Table 2.4)"}


def section(artifacts: dict, b: Builder) -> Section:
    sec = Section("muscle", "Virtual muscles and bio-inspired control")
    data = artifacts.get("muscle")
    if not isinstance(data, dict) or not data:
        sec.available = False
        sec.blocks.append(note("muscle.json was not found: virtual muscles are not configured "
                               "for this project, or `jointlab muscle` was not run.", "info"))
        return sec
    for key, value in data.items():
        sec.blocks += blocks_for(str(key), value, b)
    return sec


def blocks_for(key: str, value, b: Builder) -> list[dict]:
    title = key.replace("_", " ")
    if key in ("curves", "plots") and isinstance(value, dict):
        out = [heading(title)]
        for name, spec in value.items():
            out.append(b.figure(fig.draw_curves, spec, figure=_fig(spec),
                                caption=_caption(spec, name)))
        return out
    if key == "surfaces" and isinstance(value, dict):
        out = [heading("stiffness surfaces")]
        for name, spec in value.items():
            out.append(b.figure(fig.draw_surface, spec, size=(5.6, 3.8), figure=_fig(spec),
                                caption=_caption(spec, name)))
        return out
    if key in ("simulations", "controllers") and isinstance(value, dict):
        out = [heading("controller simulations")]
        for name, spec in value.items():
            n = len(spec.get("panels") or []) if isinstance(spec, dict) else 1
            out.append(b.figure(fig.draw_simulation, spec, nrows=max(n, 1), sharex=True,
                                size=(6.4, 1.7 * max(n, 1) + 0.6), figure=_fig(spec),
                                caption=_caption(spec, name)))
        return out
    if key == "node_prediction" and isinstance(value, dict):
        out = [heading("node prediction (Section 2.3.4)")]
        out.append(b.figure(fig.draw_node_errors, value, ncols=2, size=(7.0, 3.0),
                            figure="Fig. 2.14",
                            caption="Mean prediction error of the node positions against the "
                                    "Gaussian force-length curve: (a) quadratic, (b) spline"))
        kv = kv_table(value, "Node prediction summary")
        if kv:
            out.append(kv)
        return out
    return [heading(title)] + generic(key, value, b)


def generic(key: str, value, b: Builder) -> list[dict]:
    """A list of records → a table; a dict → scalars as a table and nested pieces recursively;
    a plot spec → a figure."""
    caption = TABLES.get(key, key.replace("_", " "))
    if is_plot_spec(value):
        return [b.figure(draw_plot_spec, value, figure=_fig(value), caption=_caption(value, key))]
    if isinstance(value, list):
        t = records_table(value, caption)
        return [t] if t else [note(f"{key}: {fmt(value)}")]
    if isinstance(value, dict):
        out = []
        kv = kv_table(value, caption)
        if kv:
            out.append(kv)
        for k, v in value.items():
            if isinstance(v, dict) and not ({"min", "max"} <= v.keys()) or \
                    isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
                out += generic(f"{key}: {k}", v, b)
        return out
    return [note(f"{key}: {fmt(value)}")]


def _fig(spec) -> str | None:
    return str(spec["figure"]) if isinstance(spec, dict) and spec.get("figure") else None


def _caption(spec, name) -> str:
    if isinstance(spec, dict):
        return str(spec.get("caption") or spec.get("title") or name)
    return str(name)
