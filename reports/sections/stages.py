"""The "Stages" section: which stages ran, which were skipped and why (``stages.json``), and
what was identified (one row per experiment of ``identified.json``).

Draws a :class:`sysid.run_artifacts.StagePlan` (or None: not made by ``jointlab run``) and the
:class:`sysid.identified.IdentifiedArtifact` (or None). May import: :mod:`reports.sections`,
:mod:`sysid`.
"""

from __future__ import annotations

from reports.sections import Section, cell, fmt, items, note, table
from sysid.identified import IdentifiedArtifact
from sysid.run_artifacts import StagePlan

#: report section id -> the stage whose artifact it shows
SECTION_STAGE = {"identification": "identify", "provenance": "identify", "design": "design",
                 "verdicts": "check", "muscle": "muscle"}

#: parameters shown per identified model (the rest is in the identification section)
_MAX_PARAMS = 6


def _identified_rows(identified: IdentifiedArtifact) -> list[list]:
    rows = []
    for name, exp in identified.items():
        params = exp.selected_fit.params
        shown = [f"{p.name} = {fmt(p.value)}" + (f" {p.unit}" if p.unit else "")
                 for p in params[:_MAX_PARAMS]]
        if len(params) > _MAX_PARAMS:
            shown.append(f"… ({len(params) - _MAX_PARAMS} more)")
        rows.append([fmt(name), fmt(exp.kind), fmt(exp.selected.model), "; ".join(shown) or "—"])
    return rows


def section(plan: StagePlan | None, identified: IdentifiedArtifact | None) -> Section:
    sec = Section("stages", "Stages")
    if plan is None:
        sec.available = False
        sec.blocks.append(note("stages.json was not found: this output folder was not made by "
                               "`jointlab run`, so which stages ran is not recorded."))
    else:
        rows = [[cell("RUN" if s.run else "SKIPPED", "pass" if s.run else "na"), fmt(s.name),
                 fmt(s.reason)] for s in plan.stages]
        tab = table(["status", "stage", "why"], rows, "The stages of `jointlab run`: each runs "
                    "when the project has what it needs, else it is skipped with what to add")
        tab["id"] = "stage-table"
        sec.blocks.append(tab)
        if plan.skipped:
            sec.blocks.append(items([f"{s.name}: {s.reason}" for s in plan.skipped],
                                    "Skipped stages and what to add"))
    if identified is not None and identified.experiments:
        sec.blocks.append(table(["experiment", "kind", "selected model", "parameters"],
                                _identified_rows(identified), "What was identified (selected "
                                "model of each experiment; details under Identification)"))
    else:
        sec.blocks.append(note("Nothing was identified (identified.json is absent)."))
    return sec


def mark_skipped(sections: list[Section], plan: StagePlan | None) -> None:
    """A section whose stage ``jointlab run`` skipped says so, with the reason, instead of
    asking for the artifact to be made (its title gets " (skipped)")."""
    if plan is None:
        return
    skipped = {s.name: s.reason for s in plan.skipped}
    for sec in sections:
        stage = SECTION_STAGE.get(sec.id)
        if not sec.available and stage in skipped:
            sec.title = f"{sec.title} (skipped)"
            sec.blocks = [note(f"{stage} skipped by jointlab run: {skipped[stage]}.")]
