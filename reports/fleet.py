"""The fleet report ``fleet.html``: self-contained like ``report.html`` (inline CSS and SVG, no
JavaScript, autoescaped Jinja2), from the fleet table and statistics of :mod:`jointlab.fleet`.

Sections: the acceptance table (errors, then failures, then passes; outliers marked), the
per-parameter distributions with their limits, the Mahalanobis distances against their χ²
limit, and the control charts with the drift statistic (EWMA or CUSUM, stated in the caption).

May import: :mod:`reports.figures`, :mod:`reports.html` (the Jinja2 environment).
"""

from __future__ import annotations

import math
from datetime import UTC, datetime

import numpy as np
from markupsafe import Markup

from reports.figures import render_svg as _render_svg
from reports.html import environment


def render_svg(draw, **kw) -> Markup:
    """Our own drawing code's SVG (matplotlib escapes its text), marked safe for the template."""
    return Markup(_render_svg(draw, **kw))


ORDER = {"error": 0, "fail": 1, "pass": 2}
COLOURS = {"pass": "#1f4e79", "fail": "#c0392b", "error": "#8e44ad"}
OUTLIER = "#d68910"


def _num(v) -> str:
    return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.3g}"


def _limits_band(ax, name: str, data: dict, orient: str = "h") -> None:
    lim = data["limits"]["params"].get(name)
    nominal = data["nominal"].get(name)
    if nominal is not None:
        ax.axhline(nominal, color="#555555", lw=0.9, ls="--", label="nominal (median)")
    if not lim:
        return
    lo, hi = lim["min"], lim["max"]
    if lim["relative"] is not None:
        nom = lim["nominal"] if lim["nominal"] is not None else nominal
        if nom is not None:
            lo = max(v for v in (lo, nom * (1 - lim["relative"])) if v is not None)
            hi = min(v for v in (hi, nom * (1 + lim["relative"])) if v is not None)
    for v in (lo, hi):
        if v is not None:
            ax.axhline(v, color="#c0392b", lw=1.0, label="acceptance limit" if v == lo else None)
    if lo is not None and hi is not None:
        ax.axhspan(lo, hi, color="#2e8b57", alpha=0.08, lw=0)


def _distributions(table, names: list[str], data: dict, outliers: set[str]):
    """One panel per parameter: each drive's estimate ±3σ̂, the median and the limits."""
    def draw(axes):
        for ax, name in zip(axes, names, strict=True):
            sub = table[table[name].notna()]
            x = np.arange(len(sub))
            se = sub[f"{name}.stderr"].fillna(0.0).to_numpy()
            for status, colour in COLOURS.items():
                m = (sub["status"] == status).to_numpy()
                if m.any():
                    ax.errorbar(x[m], sub[name].to_numpy()[m], yerr=3 * se[m], fmt="o", ms=4,
                                color=colour, capsize=2, lw=1, label=f"{status} (±3σ̂)")
            flag = sub["drive"].isin(outliers).to_numpy()
            if flag.any():
                ax.scatter(x[flag], sub[name].to_numpy()[flag], s=110, facecolors="none",
                           edgecolors=OUTLIER, linewidths=1.6, label="outlier", zorder=5)
            _limits_band(ax, name, data)
            ax.set_xticks(x, list(sub["drive"]), rotation=60, ha="right", fontsize=7)
            ax.set_ylabel(name, fontsize=8)
        axes[0].legend(loc="upper left", fontsize=7, ncols=3, bbox_to_anchor=(0, 1.35))
    return render_svg(draw, nrows=len(names), size=(6.8, 0.6 + 1.9 * len(names)),
                      prefix="distributions")


def _mahalanobis(table, outl) -> str:
    sub = table[table["mahalanobis_d2"].notna()]

    def draw(axes):
        ax = axes[0]
        d2 = sub["mahalanobis_d2"].to_numpy()
        colours = [OUTLIER if d in outl.flagged else "#1f4e79" for d in sub["drive"]]
        ax.bar(np.arange(len(sub)), np.maximum(d2, 1e-3), color=colours)
        ax.axhline(outl.threshold, color="#c0392b", lw=1.0,
                   label=f"χ²({len(outl.names)}) limit {outl.threshold:.3g}")
        ax.set_yscale("log")
        ax.set_xticks(np.arange(len(sub)), list(sub["drive"]), rotation=60, ha="right",
                      fontsize=7)
        ax.set_ylabel("Mahalanobis d²")
        ax.legend(loc="best", fontsize=7)
    return render_svg(draw, size=(6.6, 2.9), prefix="mahalanobis")


def _charts(charts) -> str:
    def draw(axes):
        for ax, chart in zip(axes, charts, strict=True):
            x = np.arange(len(chart.drives))
            ewma = chart.method.startswith("EWMA")
            if ewma:
                ax.plot(x, chart.values, "o", ms=3, color="#999999", label="drive value")
                ax.axhline(chart.centre, color="#555555", ls="--", lw=0.8)
            ax.plot(x, chart.statistic, "-", color="#1f4e79", lw=1.3,
                    label="EWMA" if ewma else "CUSUM C⁺ / −C⁻ (σ)")
            ax.plot(x, chart.lower, color="#c0392b", lw=0.9, label="control limit")
            ax.plot(x, chart.upper, color="#c0392b", lw=0.9)
            alarm = np.isin(np.array(chart.drives), chart.alarms)
            if alarm.any():
                ax.plot(x[alarm], np.array(chart.statistic)[alarm], "s", color="#c0392b",
                        ms=5, label="drift alarm")
            if ewma and chart.skipped:
                # outliers would squash the chart: clip them to the edge as triangles
                keep = ~np.isin(np.array(chart.drives), chart.skipped)
                vals = np.r_[np.array(chart.values)[keep], chart.lower, chart.upper]
                pad = 0.1 * (vals.max() - vals.min())
                lo, hi = vals.min() - pad, vals.max() + pad
                ax.set_ylim(lo, hi)
                for i in np.flatnonzero(~keep):
                    v = chart.values[i]
                    ax.plot(x[i], min(max(v, lo), hi), "^" if v > hi else "v" if v < lo
                            else "o", color=OUTLIER, ms=6, clip_on=False,
                            label="outlier (not counted)" if i == np.flatnonzero(~keep)[0]
                            else None)
            ax.set_xticks(x, list(chart.drives), rotation=60, ha="right", fontsize=7)
            ax.set_ylabel(chart.param, fontsize=8)
            ax.legend(loc="best", fontsize=6.5)
    return render_svg(draw, nrows=len(charts), size=(6.8, 0.4 + 1.9 * len(charts)),
                      prefix="charts")


def render_fleet(*, fleet, table, data: dict, charts, outliers) -> str:
    """The fleet report as one HTML string."""
    flagged = set(outliers.flagged) if outliers else set()
    rows = []
    for r in table.to_dict("records"):
        rows.append({"drive": r["drive"], "serial": r["serial"], "batch": r["batch"],
                     "date": r["date"], "status": r["status"], "outlier": r["outlier"],
                     "d2": _num(r["mahalanobis_d2"]), "reason": r["reason"] or "accepted",
                     "report": f"drives/{r['drive']}/report.html"
                     if r["status"] != "error" else None})
    rows.sort(key=lambda r: ORDER[r["status"]])  # stable: production order within a verdict
    number = iter(range(1, 1000))
    params = list(fleet.param_limits) or [c for c in table.columns if c.count(".") == 1
                                          and f"{c}.stderr" in table.columns]
    shown = [p for p in params if p in table.columns and table[p].notna().any()]
    dist = [{"svg": _distributions(table, shown, data, flagged), "number": next(number),
             "caption": f"{', '.join(shown)}: every drive's estimate with ±3σ̂ (its own "
                        "standard error), the fleet median (dashed) and the acceptance band "
                        "(red lines, green band)."}] if shown else []
    sections = [{"id": "distributions", "title": "Parameter distributions", "figures": dist,
                 "text": "", "missing": "no drive was identified"}]
    out_figs, out_text = [], "fewer than 4 identified drives: no outlier statistics"
    if outliers is not None:
        out_figs = [{"svg": _mahalanobis(table, outliers), "number": next(number),
                     "caption": "Mahalanobis distance d² of each drive's log-parameters from "
                                "the fleet median, with covariance B + Σᵢ (between-drive "
                                "spread + the drive's own identification covariance), against "
                                f"the χ²({len(outliers.names)}) quantile "
                                f"{fleet.outlier_quantile:g}; flagged drives in orange."}]
        out_text = ("Parameters: " + ", ".join(outliers.names) + ". A drive whose own "
                    "identification is noisy has a large Σᵢ and is not flagged for its noise.")
    sections.append({"id": "outliers", "title": "Outliers", "figures": out_figs,
                     "text": out_text, "missing": "no outlier statistics"})
    chart_figs = [{"svg": _charts(charts), "number": next(number),
                   "caption": f"Control charts in {fleet.order} order, {charts[0].method} "
                              "(centre and σ: median and MAD of the first half of the line; "
                              "outlier drives drawn but not counted). Drift alarms: "
                              + ("; ".join(f"{c.param}: {', '.join(c.alarms)}"
                                           for c in charts if c.alarms) or "none") + "."}
                  ] if charts else []
    sections.append({"id": "drift", "title": "Control charts", "figures": chart_figs,
                     "text": "", "missing": "fewer than 4 identified drives: no control charts"})
    lim = data["limits"]
    limits_text = (f"{len(lim['params'])} parameter limit(s), specs: "
                   f"{lim['specs'] if isinstance(lim['specs'], str) else ', '.join(lim['specs'])}"
                   f", {len(lim['checks'])} check limit(s)")
    return environment().get_template("fleet.html").render(
        title=fleet.name, n_drives=len(table), project=str(fleet.project.path),
        rendered_at=datetime.now(UTC).isoformat(timespec="seconds"), passed=data["passed"],
        summary=data["summary"], outlier_names=sorted(flagged), rows=rows,
        limits_text=limits_text, sections=sections, fleet_file=str(fleet.path),
        computed=", ".join(data["computed"]) or "nothing (every drive unchanged)")
