"""Identification: per experiment of ``identified.json`` the selected model and why, the
figures (Figs. 5.6, 5.3, 5.7), parameter tables with standard errors, fit statistics,
correlations, identifiability warnings and validation fits.

Draws the typed objects of :mod:`sysid.identified` (the lmfit style: a report of a result
object); ``identified.json`` is read once, by :func:`reports.html.typed_identified`, into the
:class:`~sysid.identified.IdentifiedArtifact` this section gets. Imports
:mod:`reports.sections` and :mod:`reports.figures.identification`.

May import: :mod:`reports.figures`, :mod:`reports.sections` and the standard library.
"""

from __future__ import annotations

from collections.abc import Mapping

from reports.figures import identification as fig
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
    table,
)

KIND_TITLES = {"friction_steps": "motor-side friction (Section 5.2.2)",
               "gearbox_clamp": "gearbox stiffness (clamped output)",
               "elastomer": "elastomer coupling model, ECM (Section 5.1.2)",
               "graybox": "gray-box drive model (Section 5.2.3)",
               "idim": "inverse dynamic identification (IDIM-LS)"}


def section(artifacts: dict, b: Builder) -> Section:
    """``artifacts["identified"]``: an :class:`~sysid.identified.IdentifiedArtifact` or None
    (read once by :func:`reports.artifacts.typed`)."""
    sec = Section("identification", "Identification")
    ident = artifacts.get("identified")
    if ident is None or not ident.experiments:
        sec.available = False
        sec.blocks.append(note("identified.json was not found: identification was not run. "
                               "Run `jointlab identify PROJECT`.", "warning"))
        return sec
    for name, experiment in ident.experiments.items():
        sec.blocks += experiment_blocks(name, experiment, b)
    return sec


def experiment_blocks(name: str, experiment, b: Builder) -> list[dict]:
    kind = experiment.kind
    out = [heading(f"{name} — {KIND_TITLES.get(kind, kind)}")]
    models = experiment.models
    selected = experiment.selected.model
    reason = experiment.selected.reason
    lead = f"selected {selected}"   # the selection's reason often opens with its own verdict
    why = reason[len(lead):].lstrip(" .:") if reason and reason.startswith(lead) else reason
    out.append(note(f"Selected model: {selected}" + (f" — {why}" if why else ".")))
    out += FIGURES.get(kind, _no_figures)(experiment, b)
    out.append(fit_table(models, selected))
    out += model_blocks(selected, models[selected], True)
    others = [m for m in models if m != selected]
    if others:
        inner = [blk for m in others for blk in model_blocks(m, models[m], False)]
        out.append(details(f"Parameters of the other {len(others)} model(s): "
                           + ", ".join(map(str, others)), inner))
    validation = getattr(experiment, "validation", ())
    if validation:
        out.append(validation_table(validation, f"Validation of {name}"))
    return out


def _panel(i: int) -> str:
    """The thesis's panel letter of the i-th record of a two-panel figure (Figs. 5.3, 5.7)."""
    return "(a)" if i == 0 else "(b)" if i == 1 else ""


def _no_figures(experiment, b: Builder) -> list[dict]:
    return []


def _friction_figures(experiment, b: Builder) -> list[dict]:
    return [b.figure(fig.draw_friction, experiment, figure="Fig. 5.6(b)",
                     caption="Friction characteristic: plateau means (eq. (5.7)) and the fitted "
                             "models (eqs. (5.8), (5.9)); selected in black")]


def _stiffness_figures(experiment, b: Builder) -> list[dict]:
    return [b.figure(fig.draw_stiffness, experiment,
                     caption="Gearbox stiffness: output torque against gearbox torsion with the "
                             "linear and cubic models")]


def _elastomer_figures(experiment, b: Builder) -> list[dict]:
    out = []
    figs = []
    for i, loop in enumerate(experiment.loops):
        figs.append(b.figure(fig.draw_hysteresis, loop, figure=f"Fig. 5.3{_panel(i)}",
                             size=(4.6, 3.4),
                             caption="ECM hysteresis loop, measured (grey) and ECM model "
                                     f"(black dashed): {loop.file}"))
    if figs:
        out.append({"type": "figures", "blocks": figs})
    else:
        out.append(b.figure(fig.draw_hysteresis, None, figure="Fig. 5.3",
                            caption="ECM hysteresis loops"))
    nsig = experiment.frequency_response.n_sigma
    out.append(b.figure(fig.draw_frequency_response, experiment, nrows=2, sharex=True,
                        size=(6.4, 4.4),
                        caption="ECM(jω) of eq. (5.1) with the fitted parameters and its "
                                f"uncertainty band ({fmt(nsig)} σ from the parameter "
                                "covariance); green: the frequency band excited by the "
                                "identification records"))
    return out


def _graybox_figures(experiment, b: Builder) -> list[dict]:
    out = []
    for i, run in enumerate(experiment.validation):
        if not run.signals:
            continue
        n = len(run.signals)
        out.append(b.figure(fig.draw_validation, run, nrows=n, sharex=True,
                            size=(6.4, 1.9 * n + 0.6), figure=f"Fig. 5.7{_panel(i)}",
                            caption=f"Gray-box validation on {run.file}: measured (grey) and "
                                    "simulated (black dashed)"))
    if not out:
        files = ", ".join(run.file for run in experiment.validation)
        out.append(missing(
            "Fig. 5.7: Gray-box validation overlays — not available: "
            + (f"the validation records ({files}) store no time series." if files else
               "the experiment has no validation records; add validation logs to it.")))
    return out


#: kind -> the figures of that kind of experiment
FIGURES = {"friction_steps": _friction_figures, "gearbox_clamp": _stiffness_figures,
           "elastomer": _elastomer_figures, "graybox": _graybox_figures}


def _criterion(fit) -> str:
    extra = fit.extra
    if extra.get("criterion"):
        return f"{str(extra['criterion']).upper()} {fmt(extra.get('criterion_value'))}"
    if extra.get("bic") is not None:
        return f"BIC {fmt(extra['bic'])}"
    return "—"


def fit_table(models: dict, selected) -> dict:
    rows = []
    for m, r in models.items():
        rows.append([cell(f"{m} ✔ selected" if m == selected else m,
                          "selected" if m == selected else ""),
                     "; ".join(f"{k}: {fmt(v, 3)} %" for k, v in r.fit_percent.items()) or "—",
                     "; ".join(f"{k}: {fmt(v)}" for k, v in r.residual_rms.items()) or "—",
                     _criterion(r), fmt(r.n_samples), fmt(r.status), fmt(r.iterations)])
    return table(["model", "fit", "residual RMS", "criterion", "points", "status",
                  "iterations"], rows, "Fit statistics (fit = 100·(1 − ‖y − ŷ‖/‖y − ȳ‖))")


def model_blocks(name: str, r, is_selected: bool) -> list[dict]:
    out = []
    rows = []
    for p in r.params:
        rel = p.relative_stderr
        rel = None if rel is None else 100 * rel
        rows.append([p.name, cell(fmt(p.value), "num"), cell(fmt(p.stderr), "num"),
                     cell(f"{fmt(rel, 3)} %" if rel is not None else "—",
                          "num warn" if rel is not None and rel > 50 else "num"),
                     fmt(p.unit), f"[{fmt(p.lower)}, {fmt(p.upper)}]",
                     cell("AT BOUND", "fail") if p.at_bound else ""])
    tag = " (selected)" if is_selected else ""
    out.append(table(["parameter", "value", "std. error", "rel. error", "unit", "bounds",
                      "bound"], rows, f"Parameters of {name}{tag}"))
    corr = r.correlation
    names = [p.name for p in r.params]
    if is_selected and corr is not None and len(names) > 1:
        crow = []
        for i, row in enumerate(corr.tolist()):
            cells = [names[i]]
            for j, c in enumerate(row):
                c = None if c != c else c  # NaN: a held parameter has no correlation
                hi = c is not None and i != j and abs(c) > 0.95
                cells.append(cell(fmt(c, 3), "num warn" if hi else "num"))
            crow.append(cells)
        out.append(table([""] + names, crow, f"Parameter correlations of {name}"))
    if r.diagnostics:
        out.append(items(list(r.diagnostics), f"Identifiability warnings for {name}",
                         "warning"))
    return out


def validation_table(records, caption: str) -> dict:
    """One row per validation record: its fit per output (or the single fit of an IDIM
    cross test)."""
    rows = []
    for rec in records:
        fp = rec.fit_percent
        rows.append([fmt(rec.file), "; ".join(f"{k}: {fmt(v, 3)} %" for k, v in fp.items())
                     if isinstance(fp, Mapping) else fmt(fp)])
    return table(["file", "fit"], rows, caption)
