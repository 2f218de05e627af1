"""The "Firmware" section: the exported C (export.json) — digest, numeric type, the check it
was made under, its constants, the fixed-point scaling, and the C step against the Python step.

Draws a :class:`design.firmware_c.artifact.ExportArtifact` (read once by
:mod:`reports.artifacts`), or says how to make one. May import :mod:`design.firmware_c`,
:mod:`reports.figures.firmware` and :mod:`reports.sections`.
"""

from __future__ import annotations

from design.firmware_c.artifact import ExportArtifact
from design.firmware_c.spec import constants
from reports.figures.firmware import draw_c_step
from reports.sections import Section, cell, details, fmt, note, status_cell, table

#: the comparisons drawn as figures (the rest are in the table)
_DRAWN = ("speed step, C in the check's model against the verified loop",
          "torque step, C cascade in the check's model against the verified loop",
          "position step, C cascade in the check's model against the verified loop",
          "speed wind-up")


def section(artifacts: dict, b) -> Section:
    data: ExportArtifact | None = artifacts.get("export")
    s = Section(id="firmware", title="Firmware", optional=True)
    if data is None:
        s.available = False
        s.blocks.append(note("Not exported: `jointlab export PROJECT --out OUT` writes the "
                             "verified cascade as C99 (jointlab_ctrl.h, jointlab_ctrl.c) and "
                             "export.json (docs/firmware.md)."))
        return s
    s.blocks.append(table(["", ""], [
        ["digest", cell(data.digest, "hash")],
        ["numeric type", data.numeric],
        ["exported under the check", status_cell(data.checks_passed)],
        ["verdict", data.checks_verdict],
        ["gains", data.gains_note],
        *[[name, cell(sha, "hash")] for name, sha in data.files.items()]],
        "Export (jointlab check --firmware DIR recomputes the digest)"))
    s.blocks.append(details("Constants of jointlab_ctrl.h (the project's own values)", [table(
        ["macro", "value", "unit", "what"],
        [[c.name, cell(c.literal, "num"), c.unit, c.what] for c in constants(data.spec)],
        "")]))
    if data.scaling is not None:
        s.blocks.append(table(
            ["signal", "range", "unit", "QF", "LSB", "range from"],
            [[x.name, cell(fmt(x.range), "num"), x.unit, cell(str(x.frac_bits), "num"),
              cell(fmt(x.lsb, 3), "num"), x.source] for x in data.scaling.signals],
            f"Fixed-point scaling ({data.scaling.numeric}): value = raw 2^-QF"))
    if not data.sil:
        s.blocks.append(note(data.sil_note or "The export was not compiled.", "warning"))
        return s
    s.blocks.append(table(
        ["comparison", "against", "max |C - ref|", "relative", "allowed", "result"],
        [[c.name, c.what, cell(fmt(c.max_error, 3), "num"),
          cell(fmt(c.relative_error, 3), "num"), cell(fmt(c.bound, 3), "num"),
          status_cell(c.passed)] for c in data.sil],
        "The C step() against the Python step, sample by sample (relative: to the "
        "reference's peak)"))
    for c in data.sil:
        if c.overshoot is not None:
            s.blocks.append(table(["spec", "C in closed loop", "limit", "result"], [
                ["overshoot", fmt(c.overshoot), fmt(c.overshoot_max),
                 status_cell(c.overshoot <= c.overshoot_max)],
                ["settling time [s]", fmt(c.settling_time_s), fmt(c.settling_time_max_s),
                 status_cell(c.settling_time_s <= c.settling_time_max_s)]],
                f"{c.name}: the loop's specs"))
    for c in data.sil:
        if c.name in _DRAWN:
            s.blocks.append(b.figure(draw_c_step, c, caption=f"{c.name}: {c.what}", nrows=2,
                                     size=(6.4, 4.2), sharex=True))
    return s
