"""Data provenance: files, hashes, sample counts, units, loader warnings, the project file."""

from __future__ import annotations

from reports.sections import Section, cell, details, fmt, items, note, table


def section(artifacts: dict) -> Section:
    sec = Section("provenance", "Data provenance")
    prov = artifacts.get("provenance")
    if not isinstance(prov, dict):
        sec.available = False
        sec.blocks.append(note("provenance.json was not found: the logs behind this report are "
                               "not documented. It is written by `jointlab identify PROJECT`.",
                               "warning"))
        return sec
    sec.blocks.append(table(["", ""], [["project file", fmt(prov.get("project"))],
                                        ["identification run", fmt(prov.get("date"))]],
                            "Run"))
    logs = [lg for lg in prov.get("logs") or [] if isinstance(lg, dict)]
    rows, hashes = [], []
    for lg in logs:
        sha = str(lg.get("sha256") or "")
        rows.append([fmt(lg.get("experiment")), fmt(lg.get("role")), fmt(lg.get("file")),
                     fmt(lg.get("kind")), cell(fmt(lg.get("n_samples")), "num"),
                     cell(fmt(lg.get("sample_time_s")), "num"),
                     cell(fmt(lg.get("duration_s")), "num"),
                     cell(sha[:12] + "…" if len(sha) > 12 else sha or "—", "hash")])
        if sha:
            hashes.append([fmt(lg.get("file")), cell(sha, "hash")])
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
    for lg in logs:
        cols = lg.get("columns") if isinstance(lg.get("columns"), dict) else {}
        units = lg.get("units") if isinstance(lg.get("units"), dict) else {}
        parts = []
        for canon in list(cols) + [u for u in units if u not in cols]:
            col = str(cols.get(canon, canon))
            unit = str(units.get(canon, "SI"))
            parts.append(f"{canon} ← {col} [{unit}]" if col != str(canon)
                         else f"{canon} [{unit}]")
        if parts:
            crow.append([fmt(lg.get("file")), cell(" · ".join(parts), "mapping")])
    if crow:
        sec.blocks.append(table(["file", "signal ← file column [unit in file]"], crow,
                                "Column mapping and units (converted to SI on loading)"))
    warns = [f"{lg.get('file')}: {w}" for lg in logs for w in (lg.get("warnings") or [])]
    sec.blocks.append(items(warns, "Warnings raised while loading", "warning") if warns
                      else note("No warnings were raised while loading the logs."))
    if prov.get("project_text"):
        sec.blocks.append({"type": "pre", "caption": f"Project file {prov.get('project', '')}",
                           "text": str(prov["project_text"])})
    return sec
