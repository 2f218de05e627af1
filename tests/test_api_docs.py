"""docs/api.md: the public analysis API is importable from design and its examples run."""

import re
from pathlib import Path

import design

DOC = Path(__file__).resolve().parents[1] / "docs" / "api.md"


def test_api_names_importable_from_design():
    for name in ("analyse_loop", "passivity_test", "stability_region", "routh_table"):
        assert callable(getattr(design, name)) and name in design.__all__


def test_every_example_in_api_md_runs(capsys):
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(encoding="utf-8"), re.S)
    assert len(blocks) == 5
    for block in blocks:
        exec(compile(block, str(DOC), "exec"), {})
    out = capsys.readouterr().out
    assert "stable 1.119 9.504" in out
    assert "False real_part -0.01 ((0.0, inf),)" in out
    assert "('bounded', 'bounded', 'bounded', 'none')" in out
