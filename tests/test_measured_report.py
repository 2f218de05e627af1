"""The report's measured frequency response section (issue 20 item 5): drawn from design.json's
measured verdict alone (Bode with band and line quality, Nyquist near -1 with discs, margins of
model and measurement side by side, the Nyquist conditions, the nonlinearity level)."""

from __future__ import annotations

import json

import control as ct
import pytest
from test_measured_margins import coupling, frf_of, parts

from design.drive.measured import measured_loop
from reports.sections import Builder
from reports.sections import frequency_response as frs
from sysid.serial import plain


def _design(verdict):
    return type("D", (), {"measured": {"sweep": verdict}})()


@pytest.mark.slow  # a measured check and its report section, ~3 s CPU (issue 23)
def test_section_shows_both_loops_the_margins_and_the_conditions():
    C, P = parts()
    v = measured_loop(frf_of(ct.series(P, coupling())), controller=C, plant_model=P,
                      loop="speed", experiment="sweep")
    b = Builder()
    s = frs.section({"design": _design(v), "identified": None}, b)
    b.render(workers=1)
    assert s.available
    figs = [blk for blk in s.blocks if blk["type"] == "figure"]
    assert len(figs) == 2 and all("<svg" in str(f["svg"]) for f in figs)
    tables = [blk for blk in s.blocks if blk["type"] == "table"]
    margins = next(t for t in tables if t["columns"][1] == "model C·P")
    gm = next(r for r in margins["rows"] if r[0] == "upper gain margin (dB)")
    assert float(gm[1]) > 9 > 6 > float(gm[2])        # model 9.7 dB, measured 5.9 dB
    conds = next(t for t in tables if t["columns"][0] == "condition")
    assert [r[0] for r in conds["rows"]] == [c.name for c in v.conditions]
    assert any("Nonlinearity level" in blk.get("text", "") for blk in s.blocks)
    json.dumps(plain(v.to_dict()))


def test_section_without_measurements_says_how_to_add_one():
    s = frs.section({"design": None, "identified": None}, Builder())
    assert not s.available
    assert "jointlab excite" in s.blocks[0]["text"]
