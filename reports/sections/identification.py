"""Identification: per experiment of ``identified.json`` the selected model and why, the
figures (Figs. 5.6, 5.3, 5.7), parameter tables with standard errors, fit statistics,
correlations, identifiability warnings and validation fits."""

from __future__ import annotations

from reports.figures import identification as fig
from reports.figures.generic import draw_plot_spec, is_plot_spec
from reports.sections import (
    Builder,
    Section,
    cell,
    details,
    fmt,
    heading,
    items,
    missing,
    note,
    records_table,
    table,
)

KIND_TITLES = {"friction_steps": "motor-side friction (Section 5.2.2)",
               "gearbox_clamp": "gearbox stiffness (clamped output)",
               "elastomer": "elastomer coupling model, ECM (Section 5.1.2)",
               "graybox": "gray-box drive model (Section 5.2.3)",
               "idim": "inverse dynamic identification (IDIM-LS)"}


def section(artifacts: dict, b: Builder) -> Section:
    sec = Section("identification", "Identification")
    ident = artifacts.get("identified")
    if not isinstance(ident, dict) or not ident:
        sec.available = False
        sec.blocks.append(note("identified.json was not found: identification was not run. "
                               "Run `jointlab identify PROJECT`.", "warning"))
        return sec
    for name, entry in ident.items():
        if not isinstance(entry, dict):
            sec.blocks.append(heading(f"{name}"))
            sec.blocks.append(note(f"entry {name!r} is not an object; skipped.", "warning"))
            continue
        sec.blocks += experiment_blocks(name, entry, b)
    return sec


def experiment_blocks(name: str, entry: dict, b: Builder) -> list[dict]:
    kind = str(entry.get("kind", "unknown kind"))
    out = [heading(f"{name} — {KIND_TITLES.get(kind, kind)}")]
    models = entry.get("models") if isinstance(entry.get("models"), dict) else {}
    sel = entry.get("selected")
    selected = sel.get("model") if isinstance(sel, dict) else sel
    if selected:
        reason = sel.get("reason") if isinstance(sel, dict) else None
        out.append(note(f"Selected model: {selected}." + (f" {reason}" if reason else "")))
    elif models:
        out.append(note("No model selection is recorded for this experiment.", "warning"))
    out += kind_figures(kind, entry, b)
    for src in [entry] + [m for m in models.values() if isinstance(m, dict)]:
        plots = (src.get("extra") or {}).get("plots") if src is not entry else src.get("plots")
        if isinstance(plots, dict):
            for pname, spec in plots.items():
                if is_plot_spec(spec):
                    out.append(b.figure(draw_plot_spec, spec, caption=str(
                        spec.get("caption", pname)), figure=spec.get("figure")))
    if models:
        out.append(fit_table(models, selected))
        if selected in models:
            out += model_blocks(selected, models[selected], True)
        others = [m for m in models if m != selected]
        if others:
            inner = [blk for m in others for blk in model_blocks(m, models[m], False)]
            if selected in models:
                out.append(details(f"Parameters of the other {len(others)} model(s): "
                                   + ", ".join(map(str, others)), inner))
            else:
                out += inner
    else:
        out.append(note("No fitted models are stored for this experiment.", "warning"))
    val = entry.get("validation")
    if isinstance(val, list) and val:
        out.append(validation_table(val, f"Validation of {name}"))
    return out


def kind_figures(kind: str, entry: dict, b: Builder) -> list[dict]:
    out = []
    if kind == "friction_steps" or fig.friction_points(entry) is not None:
        out.append(b.figure(fig.draw_friction, entry, figure="Fig. 5.6(b)",
                            caption="Friction characteristic: plateau means (eq. (5.7)) and "
                                    "the fitted models (eqs. (5.8), (5.9)); selected in black"))
    if kind == "gearbox_clamp":
        out.append(b.figure(fig.draw_stiffness, entry,
                            caption="Gearbox stiffness: output torque against gearbox torsion "
                                    "with the linear and cubic models"))
    if kind == "elastomer":
        loops = fig.hysteresis_loops(entry)
        if loops:
            figs = []
            for i, lp in enumerate(loops):
                sub = "(a)" if i == 0 else "(b)" if i == 1 else ""
                figs.append(b.figure(fig.draw_hysteresis, lp, figure=f"Fig. 5.3{sub}",
                                     size=(4.6, 3.4),
                                     caption="ECM hysteresis loop, measured (grey) and ECM "
                                             f"model (black dashed): {lp.get('label', i + 1)}"))
            out.append({"type": "figures", "blocks": figs})
        else:
            out.append(b.figure(fig.draw_hysteresis, {}, figure="Fig. 5.3",
                                caption="ECM hysteresis loops"))
        fr = _find(entry, "frequency_response")
        band = None
        for m in (entry.get("models") or {}).values():
            if isinstance(m, dict) and isinstance(m.get("extra"), dict):
                band = band or m["extra"].get("band_rad_s")
        if isinstance(fr, dict) and band and "band_rad_s" not in fr:
            fr = dict(fr, band_rad_s=band)
        nsig = fr.get("n_sigma") if isinstance(fr, dict) else None
        out.append(b.figure(fig.draw_frequency_response, fr or {}, nrows=2, sharex=True,
                            size=(6.4, 4.4),
                            caption="ECM(jω) of eq. (5.1) with the fitted parameters and its "
                                    f"uncertainty band ({fmt(nsig) + ' σ' if nsig else 'band'}"
                                    " from the parameter covariance); green: the frequency "
                                    "band excited by the identification records"))
    if kind == "graybox":
        records = [v for v in entry.get("validation") or [] if isinstance(v, dict)]
        listed = records
        if not any(fig.validation_signals(r)[1] for r in records):
            sel = (entry.get("models") or {}).get(_selected(entry)) or {}
            records = [v for v in sel.get("validation") or [] if isinstance(v, dict)]
        drawn = False
        for i, rec in enumerate(records):
            _, sig = fig.validation_signals(rec)
            if not sig:
                continue
            drawn = True
            sub = "(a)" if i == 0 else "(b)" if i == 1 else ""
            out.append(b.figure(fig.draw_validation, rec, nrows=len(sig), sharex=True,
                                size=(6.4, 1.9 * len(sig) + 0.6), figure=f"Fig. 5.7{sub}",
                                caption=f"Gray-box validation on {rec.get('file', i + 1)}: "
                                        "measured (grey) and simulated (black dashed)"))
        if not drawn:
            files = ", ".join(str(r.get("file")) for r in records or listed if r.get("file"))
            out.append(missing(
                "Fig. 5.7: Gray-box validation overlays — not available: the validation "
                f"records{' (' + files + ')' if files else ''} store fit percentages only, no "
                "time series. The figure needs, per record, \"t\" (list of n times, s) and "
                "\"signals\": {name: {\"measured\": [n], \"simulated\": [n]}} for theta_m "
                "and omega_m (Fig. 5.7 shows motor position and speed), decimated to ≤ 2000 "
                "samples."))
    return out


def _selected(entry):
    sel = entry.get("selected")
    return sel.get("model") if isinstance(sel, dict) else sel


def _find(entry: dict, key: str):
    if isinstance(entry.get(key), dict):
        return entry[key]
    models = entry.get("models") or {}
    for m in [_selected(entry)] + list(models):
        extra = (models.get(m) or {}).get("extra") or {}
        if isinstance(extra.get(key), dict):
            return extra[key]
    return None


def fit_table(models: dict, selected) -> dict:
    rows = []
    for m, r in models.items():
        if not isinstance(r, dict):
            continue
        fp = r.get("fit_percent") if isinstance(r.get("fit_percent"), dict) else {}
        rr = r.get("residual_rms") if isinstance(r.get("residual_rms"), dict) else {}
        extra = r.get("extra") if isinstance(r.get("extra"), dict) else {}
        crit = (f"{str(extra['criterion']).upper()} {fmt(extra.get('criterion_value'))}"
                if extra.get("criterion") else
                f"BIC {fmt(extra['bic'])}" if extra.get("bic") is not None else "—")
        rows.append([cell(f"{m} ✔ selected" if m == selected else m,
                          "selected" if m == selected else ""),
                     "; ".join(f"{k}: {fmt(v, 3)} %" for k, v in fp.items()) or "—",
                     "; ".join(f"{k}: {fmt(v)}" for k, v in rr.items()) or "—",
                     crit, fmt(r.get("n_samples")), fmt(r.get("status")),
                     fmt(r.get("iterations"))])
    return table(["model", "fit", "residual RMS", "criterion", "points", "status",
                  "iterations"], rows, "Fit statistics (fit = 100·(1 − ‖y − ŷ‖/‖y − ȳ‖))")


def model_blocks(name: str, r: dict, is_selected: bool) -> list[dict]:
    if not isinstance(r, dict):
        return []
    out = []
    params = r.get("params") if isinstance(r.get("params"), dict) else {}
    rows = []
    for pn, p in params.items():
        p = p if isinstance(p, dict) else {"value": p}
        v, se = p.get("value"), p.get("stderr")
        rel = (abs(se / v) * 100 if isinstance(se, int | float) and isinstance(v, int | float)
               and v else None)
        rows.append([pn, cell(fmt(v), "num"), cell(fmt(se), "num"),
                     cell(f"{fmt(rel, 3)} %" if rel is not None else "—",
                          "num warn" if rel is not None and rel > 50 else "num"),
                     fmt(p.get("unit", "")),
                     f"[{fmt(p.get('lower'))}, {fmt(p.get('upper'))}]",
                     cell("AT BOUND", "fail") if p.get("at_bound") else ""])
    tag = " (selected)" if is_selected else ""
    out.append(table(["parameter", "value", "std. error", "rel. error", "unit", "bounds",
                      "bound"], rows, f"Parameters of {name}{tag}"))
    corr = r.get("correlation")
    names = list(params)
    if is_selected and isinstance(corr, list) and len(corr) == len(names) > 1:
        crow = []
        for i, row in enumerate(corr):
            cells = [names[i]]
            for j, c in enumerate(row if isinstance(row, list) else []):
                hi = isinstance(c, int | float) and i != j and abs(c) > 0.95
                cells.append(cell(fmt(c, 3), "num warn" if hi else "num"))
            crow.append(cells)
        out.append(table([""] + names, crow, f"Parameter correlations of {name}"))
    diags = r.get("diagnostics")
    if isinstance(diags, list) and diags:
        out.append(items(diags, f"Identifiability warnings for {name}", "warning"))
    return out


def validation_table(records: list, caption: str) -> dict:
    rows = []
    for rec in records:
        if not isinstance(rec, dict):
            continue
        fp = rec.get("fit_percent") if isinstance(rec.get("fit_percent"), dict) else {}
        rows.append([fmt(rec.get("file")), "; ".join(f"{k}: {fmt(v, 3)} %" for k, v in fp.items())
                     or fmt(rec.get("fit_percent"))])
    return table(["file", "fit"], rows, caption) if rows else records_table(records, caption)
