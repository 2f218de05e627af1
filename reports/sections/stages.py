"""The "Stages" section: which stages ran, which were skipped and why (``stages.json``), and
what was identified (one row per experiment of ``identified.json``)."""

from __future__ import annotations

from reports.sections import Section, cell, fmt, items, note, table

#: report section id -> the stage whose artifact it shows
SECTION_STAGE = {"identification": "identify", "provenance": "identify", "design": "design",
                 "verdicts": "check", "muscle": "muscle"}

#: parameters shown per identified model (the rest is in the identification section)
_MAX_PARAMS = 6


def _identified_rows(identified) -> list[list]:
    """One row per experiment of the :class:`~sysid.identified.IdentifiedArtifact`: its kind,
    the selected model and the first parameters of its fit."""
    rows = []
    for name, experiment in identified.items():
        params = experiment.selected_fit.params
        shown = [f"{p.name} = {fmt(p.value)}" + (f" {p.unit}" if p.unit else "")
                 for p in params[:_MAX_PARAMS]]
        if len(params) > _MAX_PARAMS:
            shown.append(f"… ({len(params) - _MAX_PARAMS} more)")
        rows.append([fmt(name), fmt(experiment.kind), fmt(experiment.selected.model),
                     "; ".join(shown) or "—"])
    return rows


def section(artifacts: dict) -> Section:
    sec = Section("stages", "Stages")
    plan = artifacts.get("stages")
    if not isinstance(plan, dict) or not isinstance(plan.get("stages"), list):
        sec.available = False
        sec.blocks.append(note("stages.json was not found: this output folder was not made by "
                               "`jointlab run`, so which stages ran is not recorded."))
    else:
        rows = [[cell("RUN" if s.get("status") == "run" else "SKIPPED",
                      "pass" if s.get("status") == "run" else "na"),
                 fmt(s.get("name", "")), fmt(s.get("reason", ""))]
                for s in plan["stages"] if isinstance(s, dict)]
        tab = table(["status", "stage", "why"], rows, "The stages of `jointlab run`: each runs "
                    "when the project has what it needs, else it is skipped with what to add")
        tab["id"] = "stage-table"
        sec.blocks.append(tab)
        skipped = [f"{s.get('name')}: {s.get('reason')}" for s in plan["stages"]
                   if isinstance(s, dict) and s.get("status") != "run"]
        if skipped:
            sec.blocks.append(items(skipped, "Skipped stages and what to add"))
    identified = artifacts.get("identified")  # an IdentifiedArtifact (read_artifacts)
    if identified:
        sec.blocks.append(table(["experiment", "kind", "selected model", "parameters"],
                                _identified_rows(identified), "What was identified (selected "
                                "model of each experiment; details under Identification)"))
    else:
        sec.blocks.append(note("Nothing was identified (identified.json is absent)."))
    return sec


def mark_skipped(sections: list[Section], artifacts: dict) -> None:
    """A section whose stage ``jointlab run`` skipped says so, with the reason, instead of
    asking for the artifact to be made (its title gets " (skipped)")."""
    plan = artifacts.get("stages")
    if not isinstance(plan, dict):
        return
    skipped = {s.get("name"): s.get("reason", "") for s in plan.get("stages") or []
               if isinstance(s, dict) and s.get("status") == "skipped"}
    for sec in sections:
        stage = SECTION_STAGE.get(sec.id)
        if not sec.available and stage in skipped:
            sec.title = f"{sec.title} (skipped)"
            sec.blocks = [note(f"{stage} skipped by jointlab run: {skipped[stage]}.")]
