"""README's "What it reproduces" table against the default run's artifacts.

tests/data/report_artifacts.json holds the real artifacts of ``jointlab run`` on the default
project (tests/data/trim_artifacts.py): the numbers the README quotes must be the numbers the
run gives (the Fig. 5.14 row said 59 rad/s after the default project's d_p range became ≤ 3, which
gives 65 rad/s)."""

from __future__ import annotations

import json
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REAL = json.loads((ROOT / "tests" / "data" / "report_artifacts.json").read_text())


def _row(startswith: str) -> str:
    rows = [ln for ln in (ROOT / "README.md").read_text().splitlines()
            if ln.startswith(f"| {startswith}")]
    assert len(rows) == 1, startswith
    return rows[0]


def test_fig_5_14_row_quotes_the_default_run():
    cmp_ = REAL["design"]["impedance_comparison"]
    row = _row("Fig. 5.14")
    ours = row.split("|")[2]
    first = re.search(r"(\d+) / (\d+) rad/s", ours)
    assert first, row
    assert int(first.group(1)) == round(cmp_["pd_above_bio_until_rad_s"])
    assert int(first.group(2)) == round(cmp_["bio_controllable_until_rad_s"])


def test_table_2_5_row_quotes_the_default_run():
    """The spline RMS per m against Table 2.5's printed LMS column: the row says which m beat
    the thesis, and quotes the numbers of the m that do not."""
    knots = REAL["muscle"]["muscle"]["spline_knots"]
    row = _row("Table 2.5")
    beaten = [k["m"] for k in knots if k["rms"] <= k["rms_printed_table_2_5"]]
    assert f"beaten for m = {', '.join(map(str, beaten))}" in row
    for k in knots:
        if k["m"] in beaten:
            continue
        ours, printed = k["rms"], k["rms_printed_table_2_5"]
        assert f"m = {k['m']} {100 * (ours / printed - 1):.1f} % above" in row
        assert f"{ours:.5f} vs {printed:.5f}" in row
