"""Log loading (sysid.data): every malformed input of the foundation issue, and the good paths.

Each malformed case asserts the exception type and that the message names what is wrong (file,
column, line or key) and how to fix it; the input file is left byte-identical.
"""

from __future__ import annotations

import gzip
import hashlib
import math

import numpy as np
import pytest

from sysid.data import Log, load_log
from sysid.errors import DataError, UnitError

GOOD = "t,omega_m,tau_m\n" + "".join(f"{0.001 * k:.3f},{1 + 0.1 * k:.3f},{0.01 * k:.4f}\n"
                                     for k in range(10))


def write(tmp_path, name, content: str | bytes):
    path = tmp_path / name
    if isinstance(content, str):
        content = content.encode()
    path.write_bytes(content)
    return path


def digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def load_bad(path, **kw):
    """Load, expect a DataError, and check the file is unchanged."""
    before = digest(path) if path.is_file() else None
    with pytest.raises(DataError) as info:
        load_log(path, kind=kw.pop("kind", "friction_steps"), **kw)
    if before is not None:
        assert digest(path) == before
    return str(info.value)


# ---------------------------------------------------------------------------------------------
# good inputs


def test_good_csv_loads_in_si(tmp_path):
    log = load_log(write(tmp_path, "a.csv", GOOD), kind="friction_steps")
    assert log.n_samples == 10
    assert log.signals == ("t", "omega_m", "tau_m")
    assert log.sample_time == pytest.approx(0.001)
    assert log["omega_m"][3] == pytest.approx(1.3)
    assert len(log.sha256) == 64


def test_column_mapping_and_unit_conversion(tmp_path):
    text = "time_ms,speed_rpm,torque_mNm,extra\n" + "".join(
        f"{k},{60.0},{5.0 * k},x\n" for k in range(5))
    log = load_log(write(tmp_path, "m.csv", text), kind="friction_steps",
                   columns={"t": "time_ms", "omega_m": "speed_rpm", "tau_m": "torque_mNm"},
                   units={"t": "ms", "omega_m": "rpm", "tau_m": "mN*m"})
    assert log["t"][1] == pytest.approx(1e-3)
    assert log["omega_m"][0] == pytest.approx(2 * math.pi)  # 60 rpm = 1 rev/s
    assert log["tau_m"][2] == pytest.approx(0.010)
    assert log.columns["omega_m"] == "speed_rpm"
    assert log.units["omega_m"] == "rpm"


def test_degrees_and_middle_dot_units(tmp_path):
    text = "t,theta_s,tau_l\n0,1,100\n0.001,2,200\n0.002,3,300\n"
    log = load_log(write(tmp_path, "d.csv", text), kind="elastomer",
                   units={"theta_s": "deg", "tau_l": "mN·m"})
    assert log["theta_s"][0] == pytest.approx(math.pi / 180)
    assert log["tau_l"][2] == pytest.approx(0.3)


def test_current_converted_with_k_t(tmp_path):
    text = "t,omega_m,i_m\n0,1,2\n0.001,1,3\n0.002,1,4\n"
    log = load_log(write(tmp_path, "i.csv", text), kind="friction_steps", k_t=0.0335)
    assert log["tau_m"] == pytest.approx(np.array([2, 3, 4]) * 0.0335)


def test_current_without_k_t_is_an_error(tmp_path):
    text = "t,omega_m,i_m\n0,1,2\n0.001,1,3\n"
    msg = load_bad(write(tmp_path, "i.csv", text))
    assert "k_t = <N·m/A>" in msg and "[drive.motor]" in msg  # the project-file spelling


def test_gzip_csv(tmp_path):
    log = load_log(write(tmp_path, "a.csv.gz", gzip.compress(GOOD.encode())),
                   kind="friction_steps")
    assert log.n_samples == 10


def test_semicolon_comma_decimal_file_is_parsed(tmp_path):
    text = "t;omega_m;tau_m\n0;1,5;0,25\n0,001;1,75;0,5\n0,002;2,0;0,75\n"
    log = load_log(write(tmp_path, "s.csv", text), kind="friction_steps")
    assert log["omega_m"] == pytest.approx([1.5, 1.75, 2.0])
    assert log["t"] == pytest.approx([0, 0.001, 0.002])


def test_semicolon_dot_decimal_file_is_parsed(tmp_path):
    text = "t;omega_m;tau_m\n0;1.5;0.25\n0.001;1.75;0.5\n0.002;2.0;0.75\n"
    log = load_log(write(tmp_path, "s.csv", text), kind="friction_steps")
    assert log["tau_m"] == pytest.approx([0.25, 0.5, 0.75])


def test_comment_header_block_is_skipped(tmp_path):
    log = load_log(write(tmp_path, "c.csv", "# logged by firmware 1.2\n# 1 kHz\n" + GOOD),
                   kind="friction_steps")
    assert log.n_samples == 10


def test_from_arrays_validates():
    log = Log.from_arrays(t=[0, 1, 2], signals={"omega_m": [1, 2, 3], "tau_m": [0, 0, 0]})
    assert log["omega_m"][2] == 3
    with pytest.raises(DataError, match="different lengths"):
        Log.from_arrays(t=[0, 1, 2], signals={"omega_m": [1, 2]})
    with pytest.raises(DataError, match="omega_m"):
        Log.from_arrays(t=[0, 1, 2], signals={"omega_n": [1, 2, 3]})


def test_log_arrays_are_read_only(tmp_path):
    log = load_log(write(tmp_path, "a.csv", GOOD), kind="friction_steps")
    with pytest.raises(ValueError):
        log["omega_m"][0] = 5.0


# ---------------------------------------------------------------------------------------------
# malformed inputs: each names file, column/line and the fix


def test_missing_file(tmp_path):
    msg = load_bad(tmp_path / "nope.csv")
    assert "nope.csv" in msg and "does not exist" in msg


def test_directory_instead_of_file(tmp_path):
    msg = load_bad(tmp_path)
    assert "is a directory" in msg


def test_empty_file(tmp_path):
    msg = load_bad(write(tmp_path, "e.csv", ""))
    assert "e.csv" in msg and "empty" in msg


def test_header_only(tmp_path):
    msg = load_bad(write(tmp_path, "h.csv", "t,omega_m,tau_m\n"))
    assert "no data rows" in msg and "h.csv" in msg


def test_binary_garbage(tmp_path):
    data = bytes(np.random.default_rng(1).integers(0, 256, 2000, dtype=np.uint8))
    msg = load_bad(write(tmp_path, "b.csv", data))
    assert "not a CSV log" in msg


def test_bad_gzip(tmp_path):
    msg = load_bad(write(tmp_path, "b.csv.gz", b"\x1f\x8b not really gzip"))
    assert "gzip" in msg


def test_ragged_rows(tmp_path):
    text = "t,omega_m,tau_m\n0,1,2\n0.001,1\n0.002,1,2,3\n"
    msg = load_bad(write(tmp_path, "r.csv", text))
    assert "ragged" in msg and "line 3 has 2" in msg and "line 4 has 4" in msg


def test_missing_required_column_lists_requirements(tmp_path):
    text = "t,speed,tau_m\n0,1,2\n0.001,1,2\n"
    msg = load_bad(write(tmp_path, "m.csv", text))
    assert "omega_m" in msg and "requires t, omega_m, tau_m" in msg
    assert "speed" in msg  # the file's columns are listed


def test_missing_mapped_column_suggests(tmp_path):
    msg = load_bad(write(tmp_path, "m.csv", GOOD), columns={"omega_m": "omega_n"})
    assert "omega_n" in msg and "did you mean 'omega_m'" in msg


def test_non_numeric_cells(tmp_path):
    text = GOOD + "0.010,abc,1\n"
    msg = load_bad(write(tmp_path, "n.csv", text))
    # no cell content is quoted (issue 12)
    assert "'omega_m'" in msg and "non-numeric" in msg and "line 12" in msg and "abc" not in msg


@pytest.mark.parametrize("cell,label", [("nan", "NaN"), ("", "NaN"), ("inf", "infinite")])
def test_nan_and_inf_raise_by_default(tmp_path, cell, label):
    lines = GOOD.splitlines()
    parts = lines[5].split(",")
    parts[2] = cell
    lines[5] = ",".join(parts)
    msg = load_bad(write(tmp_path, "x.csv", "\n".join(lines) + "\n"))
    assert "'tau_m'" in msg and label in msg and "line 6" in msg and "nan_policy" in msg


def test_nan_run_reported_as_range(tmp_path):
    lines = GOOD.splitlines()
    for i in (4, 5, 6):
        parts = lines[i].split(",")
        parts[1] = "nan"
        lines[i] = ",".join(parts)
    msg = load_bad(write(tmp_path, "x.csv", "\n".join(lines) + "\n"))
    assert "3 NaN" in msg and "lines 5–7" in msg


def test_nan_policy_interpolate(tmp_path):
    text = "t,omega_m,tau_m\n0,1,0\n0.001,nan,0\n0.002,3,0\n"
    log = load_log(write(tmp_path, "x.csv", text), kind="friction_steps",
                   nan_policy="interpolate")
    assert log["omega_m"][1] == pytest.approx(2.0)
    assert any("interpolated 1" in w for w in log.warnings)


def test_nan_policy_drop(tmp_path):
    text = "t,omega_m,tau_m\n0,1,0\n0.001,nan,0\n0.002,3,0\n0.003,4,0\n"
    log = load_log(write(tmp_path, "x.csv", text), kind="friction_steps",
                   nan_policy="drop", sampling_tolerance=2.0)
    assert log.n_samples == 3
    assert any("dropped 1" in w for w in log.warnings)


def test_time_not_increasing(tmp_path):
    text = "t,omega_m,tau_m\n0,1,0\n0.002,1,0\n0.001,1,0\n0.003,1,0\n"
    msg = load_bad(write(tmp_path, "x.csv", text), sampling_tolerance=10)
    assert "not strictly increasing" in msg and "line 4" in msg


def test_duplicated_time_stamps(tmp_path):
    text = "t,omega_m,tau_m\n0,1,0\n0.001,1,0\n0.001,1,0\n0.002,1,0\n"
    msg = load_bad(write(tmp_path, "x.csv", text))
    assert "duplicated time stamps" in msg and "line 4" in msg


def test_non_uniform_sampling_reports_spread(tmp_path):
    text = "t,omega_m,tau_m\n0,1,0\n0.001,1,0\n0.002,1,0\n0.004,1,0\n0.005,1,0\n"
    msg = load_bad(write(tmp_path, "x.csv", text))
    assert "non-uniform sampling" in msg and "spread" in msg and "resample = true" in msg


def test_resampling_only_when_asked(tmp_path):
    text = "t,omega_m,tau_m\n0,0,0\n0.001,1,0\n0.002,2,0\n0.004,4,0\n0.005,5,0\n"
    log = load_log(write(tmp_path, "x.csv", text), kind="friction_steps", resample=True)
    assert np.allclose(np.diff(log.t), 0.001)
    assert log["omega_m"] == pytest.approx(log.t * 1000)
    assert any("resampled" in w for w in log.warnings)


def test_static_kinds_accept_irregular_sampling(tmp_path):
    text = "t,theta_s,tau_l\n0,0,0\n0.001,1,1\n0.005,2,2\n"
    assert load_log(write(tmp_path, "x.csv", text), kind="stiffness").n_samples == 3


def test_unit_with_wrong_dimension(tmp_path):
    with pytest.raises(UnitError) as info:
        load_log(write(tmp_path, "a.csv", GOOD), kind="friction_steps",
                 units={"omega_m": "N*m"})
    msg = str(info.value)
    assert "a.csv" in msg and "'omega_m'" in msg and "N*m" in msg and "rad/s" in msg


def test_unknown_unit(tmp_path):
    with pytest.raises(UnitError, match="not a known unit"):
        load_log(write(tmp_path, "a.csv", GOOD), kind="friction_steps",
                 units={"omega_m": "furlongs_per_blink"})


def test_unknown_kind_lists_kinds(tmp_path):
    msg = load_bad(write(tmp_path, "a.csv", GOOD), kind="fricton_steps")
    assert "did you mean 'friction_steps'" in msg and "graybox" in msg


def test_unknown_signal_in_mapping(tmp_path):
    msg = load_bad(write(tmp_path, "a.csv", GOOD), columns={"omega": "omega_m"})
    assert "'omega' is not a canonical signal" in msg


def test_duplicate_header_names(tmp_path):
    msg = load_bad(write(tmp_path, "a.csv", "t,omega_m,omega_m,tau_m\n0,1,1,1\n0.001,1,1,1\n"))
    assert "duplicated column names omega_m" in msg


def test_uniform_sample_time_is_shared_by_dynamic_fits():
    """One check (Log.uniform_sample_time) serves the IDIM, elastomer and gray-box fits."""
    log = Log.from_arrays(t=[0, 0.001, 0.002, 0.004], signals={"omega_m": [0, 1, 2, 3]})
    with pytest.raises(DataError, match="the elastomer fit needs a uniform grid"):
        log.uniform_sample_time(fit="the elastomer fit")
    with pytest.raises(DataError, match="at least 10 samples"):
        log.uniform_sample_time(fit="the IDIM", min_samples=10)
    even = Log.from_arrays(t=[0, 0.001, 0.002, 0.003], signals={"omega_m": [0, 1, 2, 3]})
    assert even.uniform_sample_time(fit="x") == pytest.approx(0.001)
