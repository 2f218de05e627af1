"""The log formats rigs write (docs/formats.md): the bundled examples in datasets/formats hold one
twin record as CSV, Parquet, MATLAB v5 and v7.3, HDF5 and ROS 2 MCAP; through the same
columns/units mapping they load to the same log, bit for bit, and so give the same fit."""

from __future__ import annotations

import io
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from jointlab import identify_steps
from jointlab.pipeline import LoadedExperiment
from jointlab.project import load_project
from sysid.data import load_log
from sysid.errors import DataError, ProjectError
from sysid.formats import detect_format

REPO = Path(__file__).resolve().parents[1]
FORMATS = REPO / "datasets" / "formats"
PROJECT = FORMATS / "project.toml"
EXPERIMENTS = ("csv", "parquet", "mat_v5", "mat_v73", "hdf5", "mcap")


@pytest.fixture(scope="module")
def project():
    return load_project(PROJECT)


@pytest.fixture(scope="module")
def logs(project):
    return {name: project.load(exp, exp.files[0]) for name, exp in project.experiments.items()}


def test_every_format_is_bundled(project):
    assert tuple(project.experiments) == EXPERIMENTS
    assert [detect_format(e.files[0]) for e in project.experiments.values()] == [
        "csv", "parquet", "mat", "mat", "hdf5", "mcap"]


def test_all_formats_load_the_same_log(logs):
    ref = logs["csv"].frame
    # rpm -> rad/s and i_m · k_t -> tau_m applied through the same mapping
    assert ref["omega_m_ref"].abs().max() == pytest.approx(30.0, rel=1e-8)  # the 30 rad/s plateau
    for name, log in logs.items():
        assert list(log.frame.columns) == list(ref.columns), name
        for col in ref.columns:
            np.testing.assert_array_equal(log.frame[col].to_numpy(), ref[col].to_numpy(),
                                          err_msg=f"{name}: {col}")
        assert log.warnings == ()


def test_all_formats_give_identical_fits(project, logs):
    """Section 5.2.2 friction fit on each format: same parameters, errors and model choice
    (same numbers in, same deterministic fit out)."""
    fits = {}
    for name, exp in project.experiments.items():
        item = LoadedExperiment(exp, (logs[name],), ())
        fits[name] = identify_steps.STEPS[exp.kind](project, item, lambda _: None, {})
    ref = fits["csv"]
    f_vd = ref.models["coulomb_viscous"]["F_vd"].value
    assert f_vd == pytest.approx(1.49e-4, rel=0.05)  # Table 5.7's F_vd
    for name, fit in fits.items():
        assert fit.selected.model == ref.selected.model, name
        for model, entry in ref.models.items():
            for v in entry.params:
                got = fit.models[model][v.name]
                assert got.value == pytest.approx(v.value, rel=1e-12, abs=0), (name, v.name)
                assert got.stderr == pytest.approx(v.stderr, rel=1e-9), (name, v.name)


def test_format_key_overrides_the_extension(tmp_path):
    shutil.copy(FORMATS / "friction.parquet", tmp_path / "log.bin")
    text = PROJECT.read_text().split("[experiments.csv]")[0] + (
        '[experiments.f]\nkind = "friction_steps"\nfile = "log.bin"\nformat = "parquet"\n'
        'columns = { t = "time_s", omega_m = "speed_rpm", i_m = "current_A" }\n'
        'units = { omega_m = "rpm" }\n')
    (tmp_path / "p.toml").write_text(text)
    proj = load_project(tmp_path / "p.toml")
    exp = proj.experiments["f"]
    log = proj.load(exp, exp.files[0])
    assert log.n_samples == 8000
    (tmp_path / "p.toml").write_text(text.replace('"parquet"', '"parket"'))
    with pytest.raises(ProjectError, match="did you mean 'parquet'"):
        load_project(tmp_path / "p.toml")


def test_missing_signal_suggests_the_dataset_path():
    with pytest.raises(DataError, match=r"rig/motor/speed_rpm"):
        load_log(FORMATS / "friction.h5", kind="friction_steps", k_t=0.033,
                 columns={"t": "rig/time_s", "omega_m": "rig/motor/speed_rp",
                          "i_m": "rig/motor/current_A"})


def test_damaged_binary_logs_name_the_file(tmp_path):
    for name in ("friction.parquet", "friction_v5.mat", "friction.h5", "friction.mcap"):
        bad = tmp_path / name
        bad.write_bytes((FORMATS / name).read_bytes()[:4000])
        with pytest.raises(DataError, match=str(bad)):
            load_log(bad, kind="friction_steps", k_t=0.033,
                     columns={"t": "time_s", "omega_m": "speed_rpm", "i_m": "current_A"})


def test_signals_of_different_lengths_are_refused(tmp_path):
    import h5py

    path = tmp_path / "r.h5"
    with h5py.File(path, "w") as fh:
        fh["t"] = np.arange(10) * 1e-3
        fh["omega_m"] = np.ones(10)
        fh["tau_m"] = np.ones(9)
    with pytest.raises(DataError, match="different lengths"):
        load_log(path, kind="friction_steps")


def test_nan_in_parquet_reports_the_sample(tmp_path):
    frame = pd.DataFrame({"t": np.arange(20) * 1e-3, "omega_m": np.ones(20),
                          "tau_m": np.ones(20)})
    frame.loc[7, "tau_m"] = np.nan
    path = tmp_path / "r.parquet"
    frame.to_parquet(path)
    with pytest.raises(DataError, match="line 8"):
        load_log(path, kind="friction_steps")
    log = load_log(path, kind="friction_steps", nan_policy="interpolate")
    assert log["tau_m"][7] == 1.0


def test_matlab_matrix_columns_are_signals(tmp_path):
    import scipy.io

    data = np.column_stack([np.arange(50) * 1e-3, np.sin(np.arange(50)), np.cos(np.arange(50))])
    buf = io.BytesIO()
    scipy.io.savemat(buf, {"data": data})
    (tmp_path / "m.mat").write_bytes(buf.getvalue())
    log = load_log(tmp_path / "m.mat", kind="friction_steps",
                   columns={"t": "data(:,1)", "omega_m": "data(:,2)", "tau_m": "data(:,3)"})
    np.testing.assert_array_equal(log["tau_m"], np.cos(np.arange(50)))


def test_regenerated_examples_hold_the_same_numbers(tmp_path, logs):
    from jointlab.format_examples import write_examples

    write_examples(tmp_path)
    shutil.copy(PROJECT, tmp_path / "project.toml")
    proj = load_project(tmp_path / "project.toml")
    for name in ("csv", "mcap", "mat_v73"):
        exp = proj.experiments[name]
        pd.testing.assert_frame_equal(proj.load(exp, exp.files[0]).frame, logs[name].frame)
