"""muscle.toml: strict reading (unknown keys by name, ProjectError with file and key path)."""

import pytest

from design.muscle.config import (
    MuscleConfig,
    default_muscle_config_path,
    load_muscle_config,
    parse_muscle_config,
)
from sysid.errors import ProjectError


def test_default_config_ships_and_loads():
    path = default_muscle_config_path()
    assert path.name == "muscle.toml" and path.parent.name == "defaults" and path.exists()
    cfg = load_muscle_config(path)
    assert isinstance(cfg, MuscleConfig)
    assert cfg.spline.m == (4, 6, 8, 10)
    assert (cfg.node_prediction.c1_values * cfg.node_prediction.w_values**2
            * cfg.node_prediction.l_off_values**2) == 4356       # Section 2.3.4
    assert load_muscle_config() == cfg
    assert cfg.to_dict()["spline"]["m"] == [4, 6, 8, 10]


def test_unknown_key_is_rejected_with_suggestion(tmp_path):
    f = tmp_path / "m.toml"
    f.write_text("[spline]\nrandom_start = 3\n")
    with pytest.raises(ProjectError, match=r"m.toml.*'random_start'.*did you mean "
                                           r"'random_starts'"):
        load_muscle_config(f)
    f.write_text("[optimal]\nn_angles = 3\n")
    with pytest.raises(ProjectError, match="did you mean 'optimal_setup'"):
        load_muscle_config(f)


@pytest.mark.parametrize("text, match", [
    ("[spline]\nm = [4, 5]\n", "even"),
    ("[spline]\nm = 4\n", r"spline\.m must be a non-empty list"),
    ("[optimal_setup]\nn_angles = 2.5\n", r"optimal_setup\.n_angles must be an integer"),
    ("[optimal_setup]\nsmoothing = -1\n", r"optimal_setup\.smoothing must be > 0"),
    ("[optimal_setup]\ninclude_table_3_5_start = 1\n", "true or false"),
    ("[curves]\nalpha_min = 1.0\nalpha_max = 0.0\n", "alpha_max"),
    ("[curves]\ncoactivations = [0.5, 1.5]\n", r"\[0, 1\]"),
    ("[node_prediction]\nspline = \"splin\"\n", "did you mean 'table_2_5'|not one of"),
    ("[node_prediction]\nspline_m = 12\n", "spline_m"),
])
def test_bad_values_name_the_key(tmp_path, text, match):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ProjectError, match=match):
        load_muscle_config(f)


def test_missing_and_invalid_files(tmp_path):
    with pytest.raises(ProjectError, match="does not exist"):
        load_muscle_config(tmp_path / "nope.toml")
    f = tmp_path / "broken.toml"
    f.write_text("[spline\n")
    with pytest.raises(ProjectError, match="not valid TOML"):
        load_muscle_config(f)


def test_empty_smoothing_study_is_allowed():
    cfg = parse_muscle_config({"optimal_setup": {"smoothing_study": []}}, file="x.toml")
    assert cfg.optimal_setup.smoothing_study == ()


def test_continuation_and_table_3_4_start_keys():
    cfg = parse_muscle_config({"optimal_setup": {"continuation": [0.005, 0.002],
                                                 "include_table_3_4_start": True}},
                              file="x.toml")
    assert cfg.optimal_setup.continuation == (0.005, 0.002)
    assert cfg.optimal_setup.include_table_3_4_start is True
    assert parse_muscle_config({"optimal_setup": {"continuation": []}},
                               file="x.toml").optimal_setup.continuation == ()
    with pytest.raises(ProjectError, match=r"optimal_setup\.continuation\[0\] must be > 0"):
        parse_muscle_config({"optimal_setup": {"continuation": [0.0]}}, file="x.toml")


def test_packaged_config_equals_its_dataset_copy_and_the_dataclass_defaults():
    """datasets/thesis_drive/muscle.toml is a copy of the packaged default, and the dataclass
    defaults are the packaged values (an empty muscle.toml runs the same analysis)."""
    path = default_muscle_config_path()
    copy = path.parents[2] / "datasets" / "thesis_drive" / "muscle.toml"
    assert copy.read_text() == path.read_text()
    packaged = load_muscle_config(path).to_dict()
    empty = parse_muscle_config({}, file="x.toml").to_dict()
    packaged.pop("source"), empty.pop("source")
    assert packaged == empty


def test_coarse_angles_is_off_or_at_least_two():
    cfg = parse_muscle_config({"optimal_setup": {"coarse_angles": 0}}, file="x.toml")
    assert cfg.optimal_setup.coarse_angles == 0
    with pytest.raises(ProjectError, match=r"coarse_angles = 1 must be 0 \(off\) or at least 2"):
        parse_muscle_config({"optimal_setup": {"coarse_angles": 1}}, file="x.toml")
    with pytest.raises(ProjectError, match="refine_best"):
        parse_muscle_config({"optimal_setup": {"refine_best": 0}}, file="x.toml")
