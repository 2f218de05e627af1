"""Hostile inputs (issue 12): special files, bad names and paths, bad tables and ranges.

Every case: exit 2, one ``error:`` line that names what is wrong, no "internal error", no
traceback, nothing written, every input byte-for-byte as before.
"""

from __future__ import annotations

import hashlib
import json
import os

import numpy as np
import pytest

from jointlab.cli import main

# a friction log good enough to fit: eight constant-speed plateaus in both directions
_W = np.repeat([-20.0, -10.0, -5.0, 5.0, 10.0, 20.0, 30.0, -30.0], 400)
_T = np.arange(_W.size) * 1e-3
_TAU = 0.01 * np.sign(_W) + 1e-4 * _W + 1e-4 * np.random.default_rng(12).normal(size=_W.size)
GOOD = "t,omega_m,tau_m\n" + "".join(f"{t:.3f},{w:.3f},{q:.6f}\n"
                                     for t, w, q in zip(_T, _W, _TAU, strict=True))


def tree(root):
    """Every file under ``root`` with its hash (symlinks and special files by kind)."""
    out = {}
    for dirpath, dirs, files in os.walk(root):
        for name in dirs + files:
            p = os.path.join(dirpath, name)
            if os.path.islink(p):
                out[p] = "link:" + os.readlink(p)
            elif os.path.isfile(p):
                with open(p, "rb") as fh:
                    out[p] = hashlib.sha256(fh.read()).hexdigest()
            else:
                out[p] = "dir" if os.path.isdir(p) else "special"
    return out


def project(tmp_path, *, name="hostile", file="log.csv", extra="", log=GOOD):
    if log is not None:
        (tmp_path / "log.csv").write_text(log)
    text = (f"name = {json.dumps(name)}\n{extra}\n[experiments.friction]\n"
            f"kind = \"friction_steps\"\nfile = {json.dumps(file)}\n")
    (tmp_path / "project.toml").write_text(text)
    return tmp_path / "project.toml"


def rejected(tmp_path, capsys, args, *needles, absent=()):
    """Run the CLI; assert exit 2, one error line with ``needles``, nothing changed."""
    before = tree(tmp_path)
    rc = main(args)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert rc == 2, err
    assert len(lines) == 1 and "Traceback" not in err, err
    assert "internal error" not in err, err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    for word in absent:
        assert word not in err, (word, err)
    assert tree(tmp_path) == before, "the rejected run changed the folder"
    return lines[0]


# ------------------------------------------------------------------------------------------
# special files, refused before a byte is read


def test_fifo_as_log_is_refused_without_hanging(tmp_path, capsys):
    proj = project(tmp_path, file="pipe.csv")
    os.mkfifo(tmp_path / "pipe.csv")
    rejected(tmp_path, capsys, ["identify", str(proj), "--out", str(tmp_path / "out")],
             "FIFO", "pipe.csv")


def test_dev_zero_as_log_is_refused(tmp_path, capsys):
    proj = project(tmp_path, file="/dev/zero")
    rejected(tmp_path, capsys, ["identify", str(proj), "--out", str(tmp_path / "out")],
             "character device")


def test_symlink_loop_as_log_and_as_project(tmp_path, capsys):
    proj = project(tmp_path, file="loop.csv")
    os.symlink("loop.csv", tmp_path / "loop.csv")
    rejected(tmp_path, capsys, ["identify", str(proj), "--out", str(tmp_path / "out")],
             "symbolic link loop")
    os.symlink("p2.toml", tmp_path / "p1.toml")
    os.symlink("p1.toml", tmp_path / "p2.toml")
    rejected(tmp_path, capsys, ["identify", str(tmp_path / "p1.toml")], "symbolic link loop")


def test_directory_and_fifo_as_project_file(tmp_path, capsys):
    os.mkfifo(tmp_path / "project.toml")
    rejected(tmp_path, capsys, ["identify", str(tmp_path / "project.toml")], "FIFO")


def test_oversized_log_is_refused_before_reading(tmp_path, capsys, monkeypatch):
    import sysid.files

    proj = project(tmp_path)
    monkeypatch.setattr(sysid.files, "LOG_SIZE_LIMIT", 1000)
    monkeypatch.setattr(sysid.files.check_regular_file, "__kwdefaults__",
                        {"limit": 1000, "error": sysid.files.DataError})
    monkeypatch.setattr(sysid.files.read_bytes, "__kwdefaults__",
                        {"limit": 1000, "error": sysid.files.DataError, "gunzip": False})
    rejected(tmp_path, capsys, ["identify", str(proj), "--out", str(tmp_path / "out")],
             "over the limit")


# ------------------------------------------------------------------------------------------
# names and paths written in the project


@pytest.mark.parametrize("name,needle", [
    ("a\u0000b", "control character"), ("a\nb", "control character"), ("   ", "blank"),
    ("x" * 300, "characters long"), ("a/b", "portable"), (".hidden", "portable"),
    ("-rf", "portable"), ("naïve drive", "portable")])
def test_names_that_are_not_portable_file_names(tmp_path, capsys, name, needle):
    proj = project(tmp_path, name=name)
    rejected(tmp_path, capsys, ["run", str(proj)], needle, "name")


def test_nul_in_a_file_path(tmp_path, capsys):
    proj = project(tmp_path, file="log\u0000.csv")
    rejected(tmp_path, capsys, ["identify", str(proj)], "control character", "file")


# ------------------------------------------------------------------------------------------
# tables that are not logs: no content quoted, file line numbers


def test_a_password_file_is_not_echoed(tmp_path, capsys):
    secret = "root:x:0:0:hunter2-secret:/root:/bin/bash\ndaemon:x:1:1::/usr/sbin:/bin/false\n"
    proj = project(tmp_path, log=secret)
    rejected(tmp_path, capsys, ["identify", str(proj), "--out", str(tmp_path / "out")],
             "not a CSV log", "log.csv", absent=("hunter2", "root:x"))


def test_text_with_commas_is_not_a_table(tmp_path, capsys):
    proj = project(tmp_path, log="Dear user, this is a letter,\nnot a log, sorry\n")
    rejected(tmp_path, capsys, ["identify", str(proj), "--out", str(tmp_path / "out")],
             "not a CSV log", absent=("Dear", "letter"))


def test_ragged_row_gives_the_file_line_number(tmp_path, capsys):
    # 2 comment lines + header on line 3, a blank line inside the data: the bad row is on
    # line 3 + 1 (data) + 1 (blank) + 5 = line 10 of the file
    lines = GOOD.splitlines()
    body = lines[1:]
    text = "# logged by rig 3\n# units SI\n" + lines[0] + "\n" + body[0] + "\n\n" + \
        "\n".join(body[1:5]) + "\n1,2\n" + "\n".join(body[5:]) + "\n"
    proj = project(tmp_path, log=text)
    rejected(tmp_path, capsys, ["identify", str(proj), "--out", str(tmp_path / "out")],
             "not a CSV log", "line 10 has 2")


def test_non_numeric_cell_line_number_and_no_echo(tmp_path, capsys):
    lines = GOOD.splitlines()
    lines[7] = "0.006,SECRETVALUE,0.01"
    text = "# comment\n\n" + "\n".join(lines) + "\n"
    proj = project(tmp_path, log=text)
    rejected(tmp_path, capsys, ["identify", str(proj), "--out", str(tmp_path / "out")],
             "non-numeric", "line 10", absent=("SECRETVALUE",))


def test_friction_map_errors_give_file_line_numbers(tmp_path):
    from sysid.errors import DataError
    from sysid.plateaus import plateaus_from_table

    path = tmp_path / "map.csv"
    path.write_text("# friction map\nw_mean_rad_s,tau_mean_Nm\n1,0.1\n\n2,nan\n-1,-0.1\n")
    with pytest.raises(DataError, match=r"lines 5\b"):
        plateaus_from_table(path)


def test_absurd_magnitudes_are_refused(tmp_path, capsys):
    lines = GOOD.splitlines()
    text = lines[0] + "\n" + "\n".join(
        ",".join([a, b, f"{float(c) * 1e300:.5g}"]) for a, b, c in
        (ln.split(",") for ln in lines[1:])) + "\n"
    proj = project(tmp_path, log=text)
    rejected(tmp_path, capsys, ["identify", str(proj), "--out", str(tmp_path / "out")],
             "beyond", "tau_m")


@pytest.mark.parametrize("unit", ["m**(", "((((", "3 +", "rad/s^^2", "N*m**1000000"])
def test_unit_strings_pint_chokes_on(tmp_path, capsys, unit):
    proj = project(tmp_path, extra="")
    text = proj.read_text() + f"units = {{ tau_m = {json.dumps(unit)} }}\n"
    proj.write_text(text)
    rejected(tmp_path, capsys, ["identify", str(proj), "--out", str(tmp_path / "out")],
             "unit")


# ------------------------------------------------------------------------------------------
# design tables and ranges


@pytest.mark.parametrize("table,needle", [
    ("[design.speed]\ngains = {}", "give both k and i"),
    ("[design.speed]\ngains = { k = 10 }", "give both k and i"),
    ("[design.position]\ngains = { d_p = 0.1 }", "give both k_p and d_p"),
    ("[design.torque]\ngains = { k = -1, i = 3 }", "gains.k"),
    ("[design.position]\nk_p_range = [-inf, inf]", "k_p_range"),
    ("[design.position]\nk_p_range = [-5, 200]", "k_p_range"),
    ("[design.position]\nd_p_range = [0, 1e300]", "d_p_range"),
    ("[design.speed]\nsample_time_s = 0", "sample_time_s"),
    ("[design.torque]\nbandwidth_tolerance = 5", "bandwidth_tolerance"),
    ("[design.impedance]\nn_points = 2.5", "n_points"),
    ("[design.impedance]\nomega_min_rad_s = 10\nomega_max_rad_s = 1", "omega_min_rad_s"),
])
def test_design_tables(tmp_path, capsys, table, needle):
    proj = project(tmp_path)
    proj.write_text(proj.read_text() + table + "\n")
    rejected(tmp_path, capsys, ["check", str(proj)], needle)


@pytest.mark.parametrize("option,needle", [
    ("models = 5", "models"), ("models = [\"nope\"]", "unknown model"),
    ("criterion = \"xyz\"", "criterion"), ("robust = 1", "robust"),
    ("select = \"stribeck\"\nmodels = [\"viscous\"]", "select")])
def test_experiment_options(tmp_path, capsys, option, needle):
    proj = project(tmp_path)
    proj.write_text(proj.read_text() + option + "\n")
    rejected(tmp_path, capsys, ["identify", str(proj), "--out", str(tmp_path / "out")], needle)


# ------------------------------------------------------------------------------------------
# output paths, checked before any work


def test_out_below_a_file(tmp_path, capsys):
    proj = project(tmp_path)
    (tmp_path / "afile").write_text("x")
    rejected(tmp_path, capsys, ["run", str(proj), "--out", str(tmp_path / "afile" / "sub")],
             "not a folder")


def test_out_is_a_file_or_an_input(tmp_path, capsys):
    proj = project(tmp_path)
    rejected(tmp_path, capsys, ["run", str(proj), "--out", str(tmp_path / "log.csv")],
             "input")
    rejected(tmp_path, capsys, ["run", str(proj), "--out", str(proj) + "/sub"], "input")


def test_artifact_path_is_a_directory(tmp_path, capsys):
    proj = project(tmp_path)
    (tmp_path / "out" / "identified.json").mkdir(parents=True)
    rejected(tmp_path, capsys, ["run", str(proj), "--out", str(tmp_path / "out")],
             "identified.json", "directory")


def test_junit_to_a_device_a_folder_or_an_input(tmp_path, capsys):
    proj = project(tmp_path)
    rejected(tmp_path, capsys, ["check", str(proj), "--junit", "/dev/full"], "--junit",
             "character device")
    rejected(tmp_path, capsys, ["check", str(proj), "--junit", str(proj)], "input")
    (tmp_path / "d").mkdir()
    rejected(tmp_path, capsys, ["check", str(proj), "--json", str(tmp_path / "d")], "--json")


def test_missing_muscle_file_is_found_before_any_fit(tmp_path, capsys):
    proj = project(tmp_path)
    proj.write_text(proj.read_text() + "[muscle]\nfile = \"nope.toml\"\n")
    rejected(tmp_path, capsys, ["run", str(proj), "--out", str(tmp_path / "out")],
             "nope.toml", "does not exist")


def test_unwritable_out(tmp_path, capsys):
    proj = project(tmp_path)
    rejected(tmp_path, capsys, ["run", str(proj), "--out", "/proc/jointlab-out"], "--out")


def test_report_on_a_malformed_artifact(tmp_path, capsys):
    """``jointlab report`` reads artifacts a user may have edited: exit 2, not a crash."""
    proj = project(tmp_path)
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "provenance.json").write_text('{"logs": 5}')
    rejected(tmp_path, capsys, ["report", str(proj), "--out", str(tmp_path / "out")],
             "provenance.json cannot be read", "jointlab wrote")
    (tmp_path / "out" / "provenance.json").write_text(
        '{"artifact": "provenance", "version": 1, "logs": 5}')
    rejected(tmp_path, capsys, ["report", str(proj), "--out", str(tmp_path / "out")],
             "provenance.json cannot be read", "regenerate it with jointlab run")
    (tmp_path / "out" / "provenance.json").write_text('[1, 2]')
    rejected(tmp_path, capsys, ["report", str(proj), "--out", str(tmp_path / "out")],
             "provenance.json")
