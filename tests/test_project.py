"""Project files (jointlab.project): validation with key paths and suggestions."""

from __future__ import annotations

import pytest

from jointlab.project import load_project
from sysid.errors import ProjectError

BASE = """
name = "demo"
[drive]
gear_ratio = 100
[drive.motor]
k_t = 0.0335
[experiments.friction]
kind = "friction_steps"
file = "logs/friction.csv"
"""


def project(tmp_path, text: str):
    path = tmp_path / "project.toml"
    path.write_text(text)
    return path


def error(tmp_path, text: str) -> str:
    with pytest.raises(ProjectError) as info:
        load_project(project(tmp_path, text))
    msg = str(info.value)
    assert "project.toml" in msg  # every error names the file
    return msg


def test_good_project_paths_relative_to_file(tmp_path):
    proj = load_project(project(tmp_path, BASE))
    exp = proj.experiments["friction"]
    assert exp.files == ((tmp_path / "logs" / "friction.csv").resolve(),)
    assert proj.drive.motor.k_t == pytest.approx(0.0335)
    assert proj.drive.gear_ratio == 100


def test_unknown_key_suggests(tmp_path):
    msg = error(tmp_path, BASE.replace('file = "logs', 'fille = "logs'))
    assert "unknown key 'fille' in [experiments.friction]; did you mean 'file'?" in msg


def test_unknown_top_level_key(tmp_path):
    msg = error(tmp_path, "nmae = 'x'\n" + BASE)
    assert "unknown key 'nmae'" in msg and "did you mean 'name'" in msg


def test_unknown_kind_lists_kinds(tmp_path):
    msg = error(tmp_path, BASE.replace('"friction_steps"', '"friction_step"'))
    assert "[experiments.friction].kind" in msg and "did you mean 'friction_steps'" in msg
    assert "graybox" in msg and "idim" in msg


def test_kind_specific_key_rejected_for_other_kind(tmp_path):
    msg = error(tmp_path, BASE + "relative_bounds = 0.2\n")
    assert "unknown key 'relative_bounds' in [experiments.friction]" in msg


def test_missing_file_key(tmp_path):
    msg = error(tmp_path, BASE.replace('file = "logs/friction.csv"', ""))
    assert "[experiments.friction] needs file" in msg


def test_wrong_type_names_key_path(tmp_path):
    msg = error(tmp_path, BASE.replace("gear_ratio = 100", 'gear_ratio = "100"'))
    assert "[drive].gear_ratio must be a number" in msg


def test_negative_number(tmp_path):
    msg = error(tmp_path, BASE.replace("k_t = 0.0335", "k_t = -1"))
    assert "[drive.motor].k_t must be > 0" in msg


def test_column_mapping_unknown_signal(tmp_path):
    msg = error(tmp_path, BASE + 'columns = { omega = "speed" }\n')
    assert "columns has 'omega', which is not a canonical signal" in msg and "omega_m" in msg


def test_design_gains_validated(tmp_path):
    msg = error(tmp_path, BASE + "[design.torque]\ngains = { k = 10, j = 300 }\n")
    assert "unknown key 'j' in [design.torque].gains" in msg and "allowed: i, k" in msg


def test_design_unknown_loop(tmp_path):
    msg = error(tmp_path, BASE + "[design.sped]\nphase_margin_deg = 45\n")
    assert "unknown key 'sped' in [design]" in msg and "did you mean 'speed'" in msg


def test_invalid_toml(tmp_path):
    msg = error(tmp_path, "name = \n")
    assert "not valid TOML" in msg


def test_missing_project_file(tmp_path):
    with pytest.raises(ProjectError, match="does not exist"):
        load_project(tmp_path / "none.toml")


def test_nan_policy_choice(tmp_path):
    msg = error(tmp_path, BASE + 'nan_policy = "interpolat"\n')
    assert "nan_policy" in msg and "did you mean 'interpolate'" in msg


def test_list_of_files_and_validation(tmp_path):
    text = BASE.replace('file = "logs/friction.csv"',
                        'file = ["a.csv", "b.csv"]\nvalidation = ["v.csv"]')
    exp = load_project(project(tmp_path, text)).experiments["friction"]
    assert [p.name for p in exp.files] == ["a.csv", "b.csv"]
    assert [p.name for p in exp.validation] == ["v.csv"]


@pytest.mark.parametrize("name", ["emps", "rvim_friction", "sea_spring"])
def test_bundled_real_projects_load(name):
    from conftest import REAL

    proj = load_project(REAL / name / "project.toml")
    for exp in proj.experiments.values():
        for path in exp.files + exp.validation:
            assert path.is_file(), path
