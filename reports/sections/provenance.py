"""Data provenance: files, hashes, sample counts, units, loader warnings, the project file.

Draws a :class:`sysid.run_artifacts.ProvenanceArtifact` (or None: not run). May import:
:mod:`reports.sections`, :mod:`sysid.run_artifacts`.
"""

from __future__ import annotations

from reports.sections import Section, cell, details, fmt, items, note, table
from sysid.run_artifacts import ProvenanceArtifact


def section(prov: ProvenanceArtifact | None) -> Section:
    sec = Section("provenance", "Data provenance")
    if prov is None:
        sec.available = False
        sec.blocks.append(note("provenance.json was not found: the logs behind this report are "
                               "not documented. It is written by `jointlab identify PROJECT`.",
                               "warning"))
        return sec
    sec.blocks.append(table(["", ""], [["project file", fmt(prov.project)],
                                        ["identification run", fmt(prov.date)]], "Run"))
    rows, hashes = [], []
    for lg in prov.logs:
        sha = lg.sha256
        rows.append([fmt(lg.experiment), fmt(lg.role), fmt(lg.file), fmt(lg.kind),
                     cell(fmt(lg.n_samples), "num"), cell(fmt(lg.sample_time_s), "num"),
                     cell(fmt(lg.duration_s), "num"),
                     cell(sha[:12] + "…" if len(sha) > 12 else sha or "—", "hash")])
        if sha:
            hashes.append([fmt(lg.file), cell(sha, "hash")])
    if rows:
        sec.blocks.append(table(["experiment", "role", "file", "kind", "samples",
                                 "sample time [s]", "duration [s]", "SHA-256 (start)"], rows,
                                f"{len(rows)} log files"))
        if hashes:
            sec.blocks.append(details("Full SHA-256 of every log file",
                                      [table(["file", "SHA-256"], hashes, "")]))
    else:
        sec.blocks.append(note("provenance.json lists no log files.", "warning"))
    crow = []
    for lg in prov.logs:
        parts = []
        for canon in list(lg.columns) + [u for u in lg.units if u not in lg.columns]:
            col = lg.columns.get(canon, canon)
            unit = lg.units.get(canon, "SI")
            parts.append(f"{canon} ← {col} [{unit}]" if col != canon else f"{canon} [{unit}]")
        if parts:
            crow.append([fmt(lg.file), cell(" · ".join(parts), "mapping")])
    if crow:
        sec.blocks.append(table(["file", "signal ← file column [unit in file]"], crow,
                                "Column mapping and units (converted to SI on loading)"))
    warns = [f"{lg.file}: {w}" for lg in prov.logs for w in lg.warnings]
    sec.blocks.append(items(warns, "Warnings raised while loading", "warning") if warns
                      else note("No warnings were raised while loading the logs."))
    if prov.project_text:
        sec.blocks.append({"type": "pre", "caption": f"Project file {prov.project}",
                           "text": prov.project_text})
    return sec
