"""The CLI on bad input: exit 2, one ``error:`` line, no traceback, no artifact, inputs intact."""

from __future__ import annotations

import gzip
import hashlib
import subprocess
import sys

import pytest

from jointlab.cli import main

GOOD = "t,omega_m,tau_m\n" + "".join(f"{0.001 * k:.3f},{1 + 0.1 * k:.3f},{0.01 * k:.4f}\n"
                                     for k in range(10))

BAD_LOGS = {
    "empty": "",
    "header_only": "t,omega_m,tau_m\n",
    "binary": bytes(range(256)) * 4,
    "ragged": "t,omega_m,tau_m\n0,1,2\n0.001,1\n",
    "missing_column": "t,speed,tau_m\n0,1,2\n0.001,1,2\n",
    "non_numeric": GOOD + "0.010,abc,1\n",
    "nan": GOOD.replace("1.500,", "nan,"),
    "inf": GOOD.replace("1.500,", "inf,"),
    "not_increasing": "t,omega_m,tau_m\n0,1,0\n0.002,1,0\n0.001,1,0\n",
    "duplicated_time": "t,omega_m,tau_m\n0,1,0\n0.001,1,0\n0.001,1,0\n0.002,1,0\n",
    "non_uniform": "t,omega_m,tau_m\n0,1,0\n0.001,1,0\n0.002,1,0\n0.004,1,0\n",
    "bad_gzip": b"\x1f\x8bnot gzip at all",
}


def make_project(tmp_path, log_name: str, content, extra: str = ""):
    log = tmp_path / log_name
    log.write_bytes(content if isinstance(content, bytes) else content.encode())
    proj = tmp_path / "project.toml"
    proj.write_text(f'name = "bad"\n[experiments.friction]\nkind = "friction_steps"\n'
                    f'file = "{log_name}"\n{extra}')
    return proj, log


def snapshot(*paths):
    return {p: hashlib.sha256(p.read_bytes()).hexdigest() for p in paths if p.is_file()}


def run_cli(args, capsys):
    rc = main(args)
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


def assert_one_error_line(err: str, *needles: str):
    lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


@pytest.mark.parametrize("case", sorted(BAD_LOGS))
def test_bad_log_through_cli(tmp_path, capsys, case):
    name = "log.csv.gz" if case == "bad_gzip" else "log.csv"
    proj, log = make_project(tmp_path, name, BAD_LOGS[case])
    before = snapshot(proj, log)
    out = tmp_path / "out"
    rc, _, err = run_cli(["identify", str(proj), "--out", str(out)], capsys)
    assert rc == 2
    assert_one_error_line(err, "log.csv")
    assert not out.exists() or not any(out.iterdir())  # no artifact, not even a partial one
    assert snapshot(proj, log) == before


def test_missing_log_file_through_cli(tmp_path, capsys):
    proj = tmp_path / "project.toml"
    proj.write_text('name = "x"\n[experiments.f]\nkind = "friction_steps"\nfile = "none.csv"\n')
    rc, _, err = run_cli(["identify", str(proj), "--out", str(tmp_path / "out")], capsys)
    assert rc == 2
    assert_one_error_line(err, "none.csv", "does not exist")


def test_directory_as_log_through_cli(tmp_path, capsys):
    (tmp_path / "logs").mkdir()
    proj = tmp_path / "project.toml"
    proj.write_text('name = "x"\n[experiments.f]\nkind = "friction_steps"\nfile = "logs"\n')
    rc, _, err = run_cli(["identify", str(proj)], capsys)
    assert rc == 2
    assert_one_error_line(err, "is a directory")


def test_bad_unit_through_cli(tmp_path, capsys):
    proj, log = make_project(tmp_path, "log.csv", GOOD, 'units = { omega_m = "N*m" }\n')
    rc, _, err = run_cli(["identify", str(proj), "--out", str(tmp_path / "out")], capsys)
    assert rc == 2
    assert_one_error_line(err, "omega_m", "N*m")


def test_project_typo_through_cli(tmp_path, capsys):
    proj, _ = make_project(tmp_path, "log.csv", GOOD, 'fille = "x.csv"\n')
    before = snapshot(proj)
    rc, _, err = run_cli(["identify", str(proj)], capsys)
    assert rc == 2
    assert_one_error_line(err, "unknown key 'fille'", "did you mean 'file'?")
    assert snapshot(proj) == before


def test_unknown_kind_through_cli(tmp_path, capsys):
    proj = tmp_path / "project.toml"
    proj.write_text('name = "x"\n[experiments.f]\nkind = "frictionsteps"\nfile = "a.csv"\n')
    rc, _, err = run_cli(["design", str(proj)], capsys)
    assert rc == 2
    assert_one_error_line(err, "frictionsteps", "friction_steps")


def test_missing_project_through_cli(tmp_path, capsys):
    rc, _, err = run_cli(["check", str(tmp_path / "nope.toml")], capsys)
    assert rc == 2
    assert_one_error_line(err, "nope.toml")


def test_usage_errors_are_one_line(capsys):
    rc, _, err = run_cli(["identify"], capsys)
    assert rc == 2
    assert_one_error_line(err, "Missing argument")
    rc, _, err = run_cli(["frobnicate"], capsys)
    assert rc == 2
    assert_one_error_line(err, "frobnicate")


def test_help_lists_every_verb(capsys):
    rc, out, _ = run_cli(["--help"], capsys)
    assert rc == 0
    for verb in ("run", "identify", "design", "check", "report", "muscle", "datasets"):
        assert verb in out
    rc, out, _ = run_cli(["datasets", "--help"], capsys)
    assert rc == 0 and "generate" in out


@pytest.mark.slow  # a console-script subprocess, ~4 s CPU (issue 23)
def test_console_script_has_no_traceback(tmp_path):
    """The installed entry point, as a user runs it."""
    proj, log = make_project(tmp_path, "log.csv.gz", gzip.compress(b"t,omega_m\n0,1\n0.001,1\n"))
    result = subprocess.run([sys.executable, "-m", "jointlab.cli", "identify", str(proj)],
                            capture_output=True, text=True, cwd=tmp_path)
    assert result.returncode == 2
    assert result.stderr.startswith("error:") or "\nerror:" in result.stderr
    assert "Traceback" not in result.stderr
    assert "tau_m" in result.stderr  # the missing column is named
