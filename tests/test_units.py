"""Units of real logs: the table of docs/data.md, close matches, parser failures, encoder counts
and the unit-hint rule (a column named like a unit must be given that unit)."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from jointlab.cli import main
from jointlab.project import load_project
from sysid.data import load_log
from sysid.errors import ProjectError, UnitError
from sysid.plateaus import plateaus_from_table
from sysid.units import SPELLINGS, hint_problem, parse, scale_to_si, unit_hint

DOC = Path(__file__).resolve().parents[1] / "docs" / "data.md"


def doc_table() -> list[tuple[str, str, str, str]]:
    """Rows (spelling, meaning, SI unit, factor text) of the unit table in docs/data.md."""
    rows = []
    for line in DOC.read_text(encoding="utf-8").splitlines():
        m = re.fullmatch(r"\| `([^`]+)` \| (.+) \| `([^`]+)` \| ([^|]+) \|", line.strip())
        if m:
            rows.append((m.group(1), m.group(2), m.group(3), m.group(4).strip()))
    return rows


def factor_value(text: str) -> float:
    """'π/180', '2π/4096', '0.001' -> float (the exact factor the table states)."""
    expr = text.replace("2π", "2*pi").replace("π", "pi")
    return float(eval(expr, {"__builtins__": {}}, {"pi": math.pi}))  # noqa: S307 - table text


def test_doc_table_is_the_code_table():
    assert [(s, si) for s, _, si, _ in doc_table()] == [(s, si) for s, _, si, _ in SPELLINGS]


@pytest.mark.parametrize("spelling,meaning,si,factor", doc_table(), ids=lambda v: str(v))
def test_every_table_row_and_alias_converts_to_its_si_factor(spelling, meaning, si, factor):
    # SI factors are exact decimal or π multiples; pint multiplies a few doubles (rel. 1e-15)
    expected = factor_value(factor)
    for unit in [spelling, *re.findall(r"`([^`]+)`", meaning)]:
        got = scale_to_si(unit, si, what="test", counts_per_rev=4096)
        assert math.isclose(got, expected, rel_tol=1e-12), (unit, got, expected)


def test_the_spellings_of_the_issue_have_their_plain_meaning():
    assert scale_to_si("Nm", "N*m") == 1.0
    assert math.isclose(scale_to_si("mNm", "N*m"), 1e-3)
    assert math.isclose(scale_to_si("Ncm", "N*m"), 1e-2)
    assert math.isclose(scale_to_si("rpm", "rad/s"), math.pi / 30)
    assert math.isclose(scale_to_si("deg/s", "rad/s"), math.pi / 180)
    assert math.isclose(scale_to_si("mA", "A"), 1e-3)
    assert math.isclose(scale_to_si("%", "1"), 1e-2)
    assert math.isclose(scale_to_si("counts", "rad", counts_per_rev=2000), math.pi / 1000)


@pytest.mark.parametrize("typo,expected", [("rmp", "rpm"), ("mNM", "mNm"), ("Degs", "deg"),
                                           ("mnm", "mNm"), ("Ncn", "Ncm")])
def test_unknown_unit_lists_close_matches(typo, expected):
    with pytest.raises(UnitError) as info:
        scale_to_si(typo, "rad/s" if expected in ("rpm", "deg") else "N*m")
    assert f"did you mean {expected!r}" in str(info.value) or repr(expected) in str(info.value)


@pytest.mark.parametrize("text", ["*", "m**", "(", "1/", "m^", "$", "==", "m/", "deg[", "#",
                                  "m**2**", ")", "]"])
def test_pint_parser_failures_become_unit_errors(text):
    # pint raises AssertionError / tokenize.TokenError on some of these
    with pytest.raises(UnitError, match="unit"):
        parse(text)


def test_wrong_dimension_suggests_a_spelling_of_the_right_dimension():
    with pytest.raises(UnitError) as info:
        scale_to_si("nm", "N*m", what="signal tau_m")  # pint: nm is a nanometre
    assert "did you mean 'Nm'" in str(info.value)
    with pytest.raises(UnitError, match="expected a unit convertible to 'rad/s'"):
        scale_to_si("Hz", "rad/s")


def test_counts_need_counts_per_rev():
    with pytest.raises(UnitError, match="counts_per_rev"):
        scale_to_si("counts", "rad")
    assert math.isclose(scale_to_si("counts/ms", "rad/s", counts_per_rev=4096),
                        2 * math.pi / 4096 * 1e3)


@pytest.mark.parametrize("column,unit", [
    ("defl_deg", "deg"), ("defl_DEG", "deg"), ("speed_rpm", "rpm"), ("speed_RPM", "rpm"),
    ("torque_mNm", "mNm"), ("i_mA", "mA"), ("time_ms", "ms"), ("w_degps", "deg/s"),
    ("tau_Nm", "Nm"), ("theta_mrad", "mrad"), ("enc_counts", "counts"), ("angle [deg]", "deg"),
    ("speed (rpm)", "rpm"), ("w_deg_s", "deg/s"), ("w_deg_per_s", "deg/s"), ("t_us", "us"),
    ("u [%]", "%"), ("duty_pct", "%"), ("theta_m", None), ("q_m_m", None), ("t_s", None),
    ("F_motor_N", None), ("deg", None), ("omega", None)])
def test_unit_hints_in_column_names(column, unit):
    hint = unit_hint(column)
    assert (hint[0] if hint else None) == unit


@pytest.mark.parametrize("column,signal,si", [("tau_meas_ATI_Nm", "tau_l", "N*m"),
                                              ("w_mean_rad_s", "omega_m", "rad/s"),
                                              ("defl_rad", "theta_s", "rad"), ("t_s", "t", "s")])
def test_si_hints_need_no_unit(column, signal, si):
    assert hint_problem(column, signal, si, table="[experiments.x]") is None


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def spring_log(tmp_path, k=2.5, name="spring.csv"):
    """A static spring test in degrees: tau = k·theta with theta in rad, written in deg."""
    theta = np.linspace(-0.05, 0.05, 41)
    lines = ["t_s,defl_deg,tau_Nm"] + [f"{0.01 * i:.2f},{np.degrees(x):.10g},{k * x:.10g}"
                                       for i, x in enumerate(theta)]
    return write(tmp_path, name, "\n".join(lines) + "\n")


def test_hint_without_unit_is_an_error_naming_column_and_fix(tmp_path):
    path = spring_log(tmp_path)
    columns = {"t": "t_s", "theta_s": "defl_deg", "tau_l": "tau_Nm"}
    with pytest.raises(UnitError) as info:
        load_log(path, kind="stiffness", columns=columns, experiment="[experiments.spring]")
    msg = str(info.value)
    assert "'defl_deg'" in msg and "'theta_s'" in msg and "degrees" in msg
    assert 'units = { theta_s = "deg" }' in msg and "[experiments.spring]" in msg
    assert 'units = { theta_s = "rad" }' in msg
    # with the unit given the torsion is in rad; an explicit "rad" is taken at its word
    log = load_log(path, kind="stiffness", columns=columns, units={"theta_s": "deg"})
    assert np.allclose(log["theta_s"], np.linspace(-0.05, 0.05, 41), rtol=1e-9)
    log = load_log(path, kind="stiffness", columns=columns, units={"theta_s": "rad"})
    assert math.isclose(log["theta_s"].max(), np.degrees(0.05), rel_tol=1e-9)


def test_hint_of_the_wrong_kind_is_an_error(tmp_path):
    path = write(tmp_path, "w.csv", "t,speed_deg,tau_m\n0,1,0\n0.001,1,0\n0.002,1,0\n")
    with pytest.raises(UnitError, match=r"looks like degrees, which is not a unit of omega_m"):
        load_log(path, kind="friction_steps", columns={"omega_m": "speed_deg"})


def test_counts_with_counts_per_rev_per_signal(tmp_path):
    path = write(tmp_path, "c.csv", "t,pos_counts,tau_m,omega_m\n0,0,0,0\n0.001,1024,0,1\n"
                                    "0.002,2048,0,1\n")
    columns = {"theta_m": "pos_counts"}
    with pytest.raises(UnitError, match="counts_per_rev"):
        load_log(path, kind="graybox", columns=columns, units={"theta_m": "counts"})
    log = load_log(path, kind="graybox", columns=columns, units={"theta_m": "counts"},
                   counts_per_rev={"theta_m": 4096})
    assert np.allclose(log["theta_m"], [0, np.pi / 2, np.pi])


PROJECT = """name = "units"
[drive]
model = "rigid"
gear_ratio = 1
[experiments.spring]
kind = "stiffness"
file = "spring.csv"
columns = {{ t = "t_s", theta_s = "defl_deg", tau_l = "tau_Nm" }}
models = ["linear"]
{extra}
"""


def run_cli(args, capsys):
    rc = main(args)
    captured = capsys.readouterr()
    return rc, captured.err


def test_cli_deg_column_without_unit_exits_2_naming_column_and_fix(tmp_path, capsys):
    """Issue 10: a column defl_deg mapped with no unit was read as radians (57x too soft)."""
    spring_log(tmp_path)
    proj = write(tmp_path, "project.toml", PROJECT.format(extra=""))
    rc, err = run_cli(["identify", str(proj), "--out", str(tmp_path / "out")], capsys)
    lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert rc == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert "'defl_deg'" in lines[0] and 'units = { theta_s = "deg" }' in lines[0]
    assert "[experiments.spring]" in lines[0]
    assert not (tmp_path / "out" / "identified.json").exists()


def test_cli_deg_column_with_unit_identifies_the_stiffness(tmp_path, capsys):
    import json

    spring_log(tmp_path, k=2.5)
    proj = write(tmp_path, "project.toml",
                 PROJECT.format(extra='units = { theta_s = "deg" }'))
    rc, err = run_cli(["identify", str(proj), "--out", str(tmp_path / "out")], capsys)
    assert rc == 0, err
    from sysid.identified import IdentifiedArtifact

    ident = IdentifiedArtifact.from_dict(
        json.loads((tmp_path / "out" / "identified.json").read_text()))
    value = next(p.value for p in ident["spring"].models["linear"].params
                 if p.name.startswith("k"))
    assert math.isclose(value, 2.5, rel_tol=1e-6)  # exact data: only rounding of %.10g


def test_project_counts_per_rev_number_or_table(tmp_path):
    base = 'name = "c"\n[experiments.g]\nkind = "graybox"\nfile = "g.csv"\n'
    exp = load_project(write(tmp_path, "a.toml", base + "counts_per_rev = 4096\n")
                       ).experiments["g"]
    assert exp.counts_per_rev == 4096.0
    exp = load_project(write(tmp_path, "b.toml", base + "counts_per_rev = { theta_m = 500 }\n")
                       ).experiments["g"]
    assert exp.counts_per_rev == {"theta_m": 500.0}
    with pytest.raises(ProjectError, match="theta_n.*not a canonical signal; did you mean"):
        load_project(write(tmp_path, "c.toml", base + "counts_per_rev = { theta_n = 500 }\n"))
    with pytest.raises(ProjectError, match="must be > 0"):
        load_project(write(tmp_path, "d.toml", base + "counts_per_rev = 0\n"))


def test_dotted_experiment_name_is_explained_with_the_quoting_fix(tmp_path, capsys):
    text = ('name = "d"\n[experiments.spring4_0.5Nm_test37]\nkind = "stiffness"\n'
            'file = "x.csv"\n')
    proj = write(tmp_path, "project.toml", text)
    with pytest.raises(ProjectError) as info:
        load_project(proj)
    msg = str(info.value)
    assert "[experiments.spring4_0.5Nm_test37]" in msg and "nested tables" in msg
    assert '[experiments."spring4_0.5Nm_test37"]' in msg
    rc, err = run_cli(["check", str(proj)], capsys)
    assert rc == 2 and '[experiments."spring4_0.5Nm_test37"]' in err
    # quoted, it is one experiment, and messages about it write the name quoted
    proj.write_text(text.replace("spring4_0.5Nm_test37", '"spring4_0.5Nm_test37"')
                    .replace('kind = "stiffness"', 'kind = "stiffness"\nfille = 1'))
    with pytest.raises(ProjectError, match=r'\[experiments\."spring4_0\.5Nm_test37"\]'):
        load_project(proj)


def test_plateau_table_messages_use_project_keys(tmp_path):
    path = write(tmp_path, "map.csv", "w_mean_rpm,torque\n10,0.1\n20,0.2\n")
    with pytest.raises(UnitError) as info:
        plateaus_from_table(path, columns={"omega": "w_mean_rpm", "tau": "torque"},
                            table="[experiments.drive1]")
    assert 'units = { omega_m = "rpm" } to [experiments.drive1]' in str(info.value)
    with pytest.raises(Exception) as info:
        plateaus_from_table(path, columns={"omega": "w_mean_rpm"}, units={"omega": "rpm"},
                            table="[experiments.drive1]")
    msg = str(info.value)
    assert 'columns = { tau_m = "<column>" } in [experiments.drive1]' in msg
    assert "columns={" not in msg


def test_scaled_unit_reads_a_torque_in_percent_of_nominal(tmp_path):
    # EPOS data recorder: torque in % of the nominal 9.84 mN·m (the bundled RViM raw files)
    path = write(tmp_path, "epos.csv", "ms;rpm;torque [%]\n0;10;50\n10;10;52\n20;10;51\n")
    columns = {"t": "ms", "omega_m": "rpm", "tau_m": "torque [%]"}
    with pytest.raises(UnitError, match=r"looks like percent, which is not a unit of tau_m"):
        load_log(path, kind="friction_steps", columns=columns,
                 units={"t": "ms", "omega_m": "rpm"})
    log = load_log(path, kind="friction_steps", columns=columns,
                   units={"t": "ms", "omega_m": "rpm", "tau_m": "9.84e-5 N*m"})
    assert np.allclose(log["tau_m"], np.array([50, 52, 51]) * 9.84e-5, rtol=1e-12)
    assert np.allclose(log["omega_m"], 10 * math.pi / 30) and np.allclose(log.t, [0, 0.01, 0.02])
    for bad in ("-9.84e-5 N*m", "0 N*m"):
        with pytest.raises(UnitError, match="factor > 0"):
            scale_to_si(bad, "N*m")


@pytest.mark.parametrize("column", ["data(:,1)", "x(2)", "log[3]", "q(:, 2)"])
def test_index_brackets_are_not_unit_hints(column):
    """A MATLAB matrix column ``data(:,1)`` or an index ``x(2)`` announces no unit (found when the
    .mat reader met the unit-hint rule)."""
    from sysid.units import unit_hint

    assert unit_hint(column) is None


def test_si_logs_do_not_build_the_unit_registry():
    """pint and its registry cost ≈ 0.45 s of CPU at start-up: the default project's logs are
    all in SI, so loading them must not import pint (a unit equal to the SI unit is factor 1);
    the first other unit builds the registry."""
    import subprocess
    import sys

    code = ("import sys\n"
            "from jointlab import pipeline\n"
            "from jointlab.project import load_project\n"
            "from jointlab.paths import DEFAULT_PROJECT\n"
            "pipeline.load_logs(load_project(DEFAULT_PROJECT))\n"
            "assert 'pint' not in sys.modules, 'pint imported for SI logs'\n"
            "from sysid.units import scale_to_si\n"
            "assert scale_to_si('rad/s', 'rad/s') == 1.0\n"
            "assert 'pint' not in sys.modules\n"
            "assert abs(scale_to_si('rpm', 'rad/s') - 3.141592653589793 / 30) < 1e-15\n"
            "assert 'pint' in sys.modules\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
