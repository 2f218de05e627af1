"""Fuzzing the CLI (issue 12): CSV dialects and values, project files and output paths.

One property over all of them: the exit status is 0, 1 or 2; never "internal error" and never a
traceback; on exit 2 exactly one ``error:`` line, no artifact written and every input unchanged.

The default run is fast (``JOINTLAB_FUZZ_EXAMPLES``, default 100 examples per property, three
properties); set it higher for a deeper run, e.g. ``JOINTLAB_FUZZ_EXAMPLES=5000``. Examples are
derandomized so that CI sees the same inputs each time; a deeper local run may set
``JOINTLAB_FUZZ_RANDOM=1`` to explore new ones.
"""

from __future__ import annotations

import gzip
import json
import os
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_hostile_inputs import GOOD, tree

from jointlab.cli import main

EXAMPLES = int(os.environ.get("JOINTLAB_FUZZ_EXAMPLES", "100"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, database=None,
                derandomize=not os.environ.get("JOINTLAB_FUZZ_RANDOM"),
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])  # capsys is read
                # (and so reset) in every example

SIGNALS = ["t", "omega_m", "tau_m", "omega_m_ref", "i_m", "theta_m", "x", "T", "omega"]
TOKENS = ["nan", "NaN", "inf", "-inf", "", "NA", "1e309", "-0", "1,5", "abc", "0x10", "1e-320",
          "   ", '"1.0"', "1.0.0", "++1", "∞", "\x00", "1e300"]


def check_cli(root: Path, args: list[str], capsys) -> int:
    """The property: run the CLI, check the exit status and, on 2, that nothing changed."""
    before = tree(root)
    rc = main(args)
    err = capsys.readouterr().err
    assert rc in (0, 1, 2), (rc, err)
    assert "internal error" not in err and "Traceback" not in err, err
    if rc == 2:
        assert len([ln for ln in err.splitlines() if ln.startswith("error:")]) == 1, err
        assert tree(root) == before, (err, set(tree(root)) ^ set(before))
    return rc


# ------------------------------------------------------------------------------------------
# CSV dialects and values

cell = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64).map(repr),
                 st.integers(-10 ** 20, 10 ** 20).map(str), st.sampled_from(TOKENS),
                 st.text(max_size=6))


@st.composite
def csv_logs(draw) -> bytes:
    """A log in some dialect: the good log transformed, or random rows under some header."""
    delimiter = draw(st.sampled_from([",", ";", "\t", "|", " "]))
    if draw(st.booleans()):
        rows = [ln.split(",") for ln in GOOD.splitlines()]
        decimal = draw(st.sampled_from([".", ","])) if delimiter in ";\t" else "."
        if decimal == ",":
            rows = [rows[0]] + [[c.replace(".", ",") for c in r] for r in rows[1:]]
        if draw(st.booleans()):  # damage a few cells
            for _ in range(draw(st.integers(1, 3))):
                i = draw(st.integers(1, len(rows) - 1))
                j = draw(st.integers(0, 2))
                rows[i][j] = draw(cell)
        if draw(st.booleans()):
            rows = rows[:draw(st.integers(1, len(rows)))]
    else:
        header = draw(st.lists(st.sampled_from(SIGNALS) | st.text(max_size=8), min_size=0,
                               max_size=5))
        body = draw(st.lists(st.lists(cell, min_size=0, max_size=5), max_size=12))
        rows = [header] + body
    if draw(st.booleans()):
        rows = [[f'"{c}"' for c in r] for r in rows]
    newline = draw(st.sampled_from(["\n", "\r\n", "\r"]))
    text = newline.join(delimiter.join(r) for r in rows)
    if draw(st.booleans()):
        text = "# exported by a rig\n#\n\n" + text
    if draw(st.booleans()):
        text += newline
    encoding = draw(st.sampled_from(["utf-8", "utf-8-sig", "latin-1", "utf-16"]))
    data = text.encode(encoding, errors="replace")
    if draw(st.integers(0, 9)) == 0:
        data = draw(st.binary(max_size=200))
    if draw(st.integers(0, 4)) == 0:
        data = gzip.compress(data, mtime=0)
    return data


@FUZZ
@given(log=csv_logs(), gz=st.booleans(), nan_policy=st.sampled_from(["raise", "drop",
                                                                      "interpolate"]))
def test_fuzz_csv_logs(log, gz, nan_policy, capsys):
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        name = "log.csv.gz" if gz else "log.csv"
        (root / name).write_bytes(log)
        (root / "project.toml").write_text(
            f'name = "fuzz"\n[experiments.friction]\nkind = "friction_steps"\n'
            f'file = "{name}"\nnan_policy = "{nan_policy}"\nresample = true\n')
        check_cli(root, ["identify", str(root / "project.toml"), "--out", str(root / "out")],
                  capsys)


# ------------------------------------------------------------------------------------------
# project files

number = st.one_of(st.floats(allow_nan=False, allow_infinity=True), st.integers(-10 ** 6, 10 ** 6),
                   st.sampled_from([0, -1, 1e-300, 1e300, 0.5, 2]))
toml_value = st.one_of(number, st.booleans(), st.text(max_size=10),
                       st.lists(number, max_size=3), st.just({}))


def toml_literal(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "inf" if v == float("inf") else "-inf" if v == float("-inf") else repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_literal(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {toml_literal(x)}" for k, x in v.items()) + " }"
    raise TypeError(v)  # pragma: no cover


LOG_PATHS = ["log.csv", "missing.csv", "", ".", "/dev/null", "log.csv/x", "m.toml"]
DESIGN_KEYS = {
    "speed": ["phase_margin_deg", "overshoot_max", "settling_time_max_s", "sample_time_s",
              "zero_rad_s", "gains"],
    "torque": ["bandwidth_rad_s", "bandwidth_tolerance", "sample_time_s", "load", "gains"],
    "position": ["k_p_range", "d_p_range", "sample_time_s", "gains"],
    "impedance": ["omega_min_rad_s", "omega_max_rad_s", "n_points"],
}
gains = st.dictionaries(st.sampled_from(["k", "i", "k_p", "d_p", "j"]), number, max_size=3)
EXPERIMENT_KEYS = {"models": st.lists(st.sampled_from(["viscous", "coulomb_viscous",
                                                       "stribeck", "nope"]), max_size=3),
                   "criterion": st.sampled_from(["bic", "aic", "x"]),
                   "robust": st.booleans() | st.integers(0, 1),
                   "units": st.dictionaries(st.sampled_from(["tau_m", "omega_m", "t", "zz"]),
                                            st.sampled_from(["mN*m", "rpm", "ms", "m**(", "kg",
                                                             "1e300*N*m", "", "deg/s"]),
                                            max_size=2),
                   "columns": st.dictionaries(st.sampled_from(["tau_m", "omega_m", "q"]),
                                              st.sampled_from(["tau_m", "torque", "", "t"]),
                                              max_size=2),
                   "sampling_tolerance": number, "nan_policy": st.sampled_from(
                       ["raise", "drop", "skip"])}


@st.composite
def projects(draw) -> str:
    name = draw(st.one_of(st.just("fuzz"), st.text(max_size=20),
                          st.text(alphabet="abc._-/ \x00\n", max_size=8)))
    lines = [f"name = {json.dumps(name)}"]
    for loop in draw(st.lists(st.sampled_from(list(DESIGN_KEYS)), unique=True, max_size=3)):
        lines.append(f"[design.{loop}]")
        for key in draw(st.lists(st.sampled_from(DESIGN_KEYS[loop]), unique=True, max_size=3)):
            value = draw(gains) if key == "gains" else draw(toml_value)
            lines.append(f"{key} = {toml_literal(value)}")
    lines += ["[experiments.friction]", 'kind = "friction_steps"',
              f"file = {json.dumps(draw(st.sampled_from(LOG_PATHS)))}"]
    for key in draw(st.lists(st.sampled_from(list(EXPERIMENT_KEYS)), unique=True, max_size=3)):
        lines.append(f"{key} = {toml_literal(draw(EXPERIMENT_KEYS[key]))}")
    if draw(st.booleans()):
        lines += ["[muscle]", f"file = {json.dumps(draw(st.sampled_from(['m.toml', 'none'])))}"]
    text = "\n".join(lines) + "\n"
    if draw(st.integers(0, 9)) == 0:  # raw damage
        i = draw(st.integers(0, len(text)))
        text = text[:i] + draw(st.text(max_size=5)) + text[i:]
    return text


@pytest.mark.slow  # 100 CLI runs, 15-30 s CPU (issue 23); test_fuzz_csv_logs stays fast
@FUZZ
@given(text=projects())
def test_fuzz_project_files(text, capsys):
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        (root / "log.csv").write_text(GOOD)
        (root / "m.toml").write_text("[curves]\nn_points = 3\n")
        (root / "project.toml").write_text(text, encoding="utf-8")
        check_cli(root, ["identify", str(root / "project.toml"), "--out", str(root / "out")],
                  capsys)


# ------------------------------------------------------------------------------------------
# output paths

@st.composite
def out_paths(draw):
    kind = draw(st.sampled_from(["new", "nested_new", "existing_dir", "file", "below_file",
                                 "input", "artifact_dir", "dangling_link", "loop", "text",
                                 "devnull", "long"]))
    return kind, draw(st.text(alphabet="ab\x01\n ", min_size=1, max_size=5))


def make_out(root: Path, kind: str, text: str) -> str:
    if kind == "new":
        return str(root / "out")
    if kind == "nested_new":
        return str(root / "a" / "b" / "c")
    if kind == "existing_dir":
        (root / "out").mkdir()
        (root / "out" / "identified.json").write_text("{}")
        return str(root / "out")
    if kind in ("file", "below_file"):
        (root / "f").write_text("x")
        return str(root / "f") + ("/sub" if kind == "below_file" else "")
    if kind == "input":
        return str(root / "log.csv")
    if kind == "artifact_dir":
        (root / "out" / "provenance.json").mkdir(parents=True)
        return str(root / "out")
    if kind == "dangling_link":
        os.symlink(root / "nowhere", root / "link")
        return str(root / "link")
    if kind == "loop":
        os.symlink("loop", root / "loop")
        return str(root / "loop")
    if kind == "devnull":
        return "/dev/null"
    if kind == "long":
        return str(root / ("x" * 300))
    return str(root / text)


@pytest.mark.slow  # 100 CLI runs, 15-30 s CPU (issue 23); test_fuzz_csv_logs stays fast
@FUZZ
@given(out=out_paths(), junit=st.booleans())
def test_fuzz_output_paths(out, junit, capsys):
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        (root / "log.csv").write_text(GOOD)
        (root / "project.toml").write_text(
            'name = "fuzz"\n[experiments.friction]\nkind = "friction_steps"\nfile = "log.csv"\n')
        path = make_out(root, *out)
        if junit:  # check: only the output path decides; stop before the loop evaluation
            (root / "project.toml").write_text(
                (root / "project.toml").read_text() + "[design.speed]\ngains = { k = 1 }\n")
            args = ["check", str(root / "project.toml"), "--junit", path]
        else:
            args = ["identify", str(root / "project.toml"), "--out", path]
        rc = check_cli(root, args, capsys)
        if junit:
            assert rc == 2
        assert not any(p.name.startswith(".jointlab-tmp-") for p in root.rglob("*"))
