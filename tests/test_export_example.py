"""issue 24 on the second project, with its filters: datasets/examples/encoder_resonance/
project_notched.toml is the example with the speed PI and the 170 Hz notch that `jointlab tune
--loop speed --filters` gives on its sweep, pasted from tuned.toml unchanged (b/a included).
The project reader takes the pasted table, `check` passes (the measured margins included, which
the example's own project.toml fails), `jointlab export` compiles under the issue's gcc flags
and equals the Python reference sample by sample with the notch in the loop, its closed loops
equal the reference in the twin and the verified loops in the check's model and pass the specs,
and `check --firmware` passes on the untouched export and fails on an edited gain."""

from __future__ import annotations

import json
import shutil
import tomllib

import pytest

from conftest import REPO
from design.drive.filters import notch
from design.firmware_c.closedloop import FLOAT32_BOUND
from jointlab import pipeline
from jointlab.cli import main
from jointlab.design_steps import loop_specs

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")

EXAMPLE = REPO / "datasets" / "examples" / "encoder_resonance"
NOTCHED = EXAMPLE / "project_notched.toml"


@pytest.fixture(scope="module")
def example(tmp_path_factory):
    """The example folder copied (the project files read their log beside them), identified
    with the notched project (its sweep is the example's), and exported (float32)."""
    folder = tmp_path_factory.mktemp("enc") / "enc"
    shutil.copytree(EXAMPLE, folder)
    path = folder / NOTCHED.name
    assert main(["identify", str(path), "--out", str(folder / "ident")]) == 0
    ident = folder / "ident" / "identified.json"
    fw = folder / "fw"
    assert main(["export", str(path), "--out", str(fw), "--identified", str(ident)]) == 0
    return path, ident, fw


def test_the_pasted_tuned_table_is_read_as_the_notch_it_names():
    """The [design.speed] filters entry carries b, a as tuned.toml wrote them; the reader takes
    them because they are the notch's own coefficients (the parameters' design at 1 ms)."""
    table = tomllib.loads(NOTCHED.read_text(encoding="utf-8"))["design"]["speed"]
    (entry,) = table["filters"]
    sspec, _, _ = loop_specs(pipeline.load(NOTCHED))
    (f,) = sspec.filters
    assert (f.type, f.f_hz, f.depth_db, f.width_hz) == ("notch", 170.26, 17.9, 19.7)
    assert f.b == tuple(entry["b"]) and f.a == tuple(entry["a"])
    want = notch(170.26, depth_db=17.9, width_hz=19.7, sample_time_s=1e-3)
    assert f.b == want.b and f.a == want.a
    # everything but the speed PI and its notch is the example's own project
    base = tomllib.loads((EXAMPLE / "project.toml").read_text(encoding="utf-8"))
    mine = tomllib.loads(NOTCHED.read_text(encoding="utf-8"))
    for key in ("drive", "experiments"):
        assert mine[key] == base[key], key
    assert mine["design"]["torque"] == base["design"]["torque"]
    assert {k: v for k, v in table.items() if k not in ("gains", "filters")} == {
        k: v for k, v in base["design"]["speed"].items() if k != "gains"}


def test_check_passes_with_the_measured_margins(example, capsys):
    path, ident, _ = example
    capsys.readouterr()
    assert main(["check", str(path), "--identified", str(ident)]) == 0
    out = capsys.readouterr().out
    for row in ("gain_margin (measured)", "modulus_margin (measured)",
                "phase_margin (measured)"):
        line = next(x for x in out.splitlines() if row in x)
        assert line.rstrip().endswith("PASS"), line


def test_export_compiles_and_equals_the_reference_with_the_notch(example):
    """export.json: compiled (no sil_note), every open-loop case within 1e-5 of the Python
    reference's peak with the notch in the speed loop, the closed loops like for like, the
    verified steps' specs met in the check's model; the header carries the notch's b/a."""
    _, _, fw = example
    data = json.loads((fw / "export.json").read_text())
    assert data["sil_note"] == "" and data["checks_passed"] is True
    sil = {c["name"]: c for c in data["sil"]}
    assert len(sil) == 15
    for name, c in sil.items():
        assert c["passed"] and c["relative_error"] <= FLOAT32_BOUND, (name, c["relative_error"])
    speed = sil["speed step, C in the check's model against the verified loop"]
    assert speed["overshoot"] <= 0.20 and speed["settling_time_s"] <= 0.100
    # check reports the discrete speed step's overshoot 0.1993 with these gains and the notch
    assert speed["overshoot"] == pytest.approx(0.1993, abs=5e-4)
    # tune left the overshoot at its bound (0.1993 <= 0.20); in the full twin, whose Coulomb
    # friction the feed-forward on the averaged speed estimate cancels late, C and Python
    # reference alike overshoot a little more -- the twin beyond the check's model, not the C
    twin = sil["speed step, closed around the twin"]
    over_c = max(twin["c"]) / 30.0 - 1.0
    assert over_c == pytest.approx(max(twin["reference"]) / 30.0 - 1.0, abs=1e-5)
    assert over_c == pytest.approx(0.2055, abs=5e-4)
    torque = sil["torque step, C cascade in the check's model against the verified loop"]
    assert torque["settling_time_s"] <= 0.7 and torque["overshoot"] <= 0.6
    header = (fw / "jointlab_ctrl.h").read_text()
    entry = tomllib.loads(NOTCHED.read_text())["design"]["speed"]["filters"][0]
    assert "#define JL_SPEED_N_FILTERS 1 " in header
    def lit(v: float) -> str:   # a negative literal is parenthesised (a safe macro)
        return f"({v!r})" if v < 0 else repr(v)

    for n in range(3):
        assert f"#define JL_SPEED_F0_B{n} {lit(entry['b'][n])} " in header
    assert f"#define JL_SPEED_F0_A1 {lit(entry['a'][1])} " in header
    assert f"#define JL_SPEED_F0_A2 {lit(entry['a'][2])} " in header
    assert "#define JL_SPEED_K 0.0019493573670151044 " in header


def test_check_firmware_passes_untouched_and_fails_on_an_edited_gain(example, tmp_path,
                                                                      capsys):
    path, ident, fw = example
    assert main(["check", str(path), "--identified", str(ident), "--firmware", str(fw)]) == 0
    edited = tmp_path / "fw"
    shutil.copytree(fw, edited)
    h = edited / "jointlab_ctrl.h"
    text = h.read_text()
    old = "#define JL_SPEED_I 0.3295313845471265 "
    assert old in text
    h.write_text(text.replace(old, "#define JL_SPEED_I 0.33 "))
    capsys.readouterr()
    assert main(["check", str(path), "--identified", str(ident), "--firmware",
                 str(edited)]) == 1
    assert "JL_SPEED_I is 0.33 in jointlab_ctrl.h, 0.3295313845471265 in the project" in (
        capsys.readouterr().out + capsys.readouterr().err)


@pytest.mark.slow
def test_the_variant_is_what_tune_gives(tmp_path):
    """Re-making the variant as the docs say: `jointlab tune project.toml --loop speed
    --filters` on the example gives the gains and the notch project_notched.toml carries."""
    folder = tmp_path / "enc"
    shutil.copytree(EXAMPLE, folder)
    assert main(["identify", str(folder / "project.toml"), "--out", str(folder / "id")]) == 0
    assert main(["tune", str(folder / "project.toml"), "--loop", "speed", "--filters",
                 "--identified", str(folder / "id" / "identified.json"), "--out",
                 str(folder / "tuned")]) == 0
    tuned = tomllib.loads((folder / "tuned" / "tuned.toml").read_text())["design"]["speed"]
    mine = tomllib.loads(NOTCHED.read_text())["design"]["speed"]
    assert tuned["gains"]["k"] == pytest.approx(mine["gains"]["k"], rel=1e-6)
    assert tuned["gains"]["i"] == pytest.approx(mine["gains"]["i"], rel=1e-6)
    assert tuned["filters"] == mine["filters"]


@pytest.mark.slow
def test_q31_export_with_the_notch(example, tmp_path):
    """`jointlab export --numeric q31` of the variant: the notch in fixed point, every
    open-loop case within the bound derived from its scaling, the closed loops within 1e-5."""
    path, ident, _ = example
    fw = tmp_path / "q31"
    assert main(["export", str(path), "--out", str(fw), "--identified", str(ident),
                 "--numeric", "q31"]) == 0
    data = json.loads((fw / "export.json").read_text())
    names = {s["name"] for s in data["scaling"]["signals"]}
    assert {"f_speed0_y", "f_speed0_z1", "f_speed0_z2"} <= names
    for c in data["sil"]:
        assert c["passed"], (c["name"], c["relative_error"], c["bound"])
    assert main(["check", str(path), "--identified", str(ident), "--firmware", str(fw)]) == 0
