"""run_muscle_analyses: the muscle.json contract (acceptance keys) and the thesis figures."""

import json
import math

import pytest

from design.muscle.analysis import run_muscle_analyses
from design.muscle.config import load_muscle_config, parse_muscle_config

SMALL = {
    "spline": {"m": [4, 6], "random_starts": 6},
    "node_prediction": {"c1_values": 2, "w_values": 2, "l_off_values": 5, "n_grid": 801},
    "optimal_setup": {"n_angles": 2, "max_iter": 60, "smoothing_study": [],
                      "surface_angles": 3},
    "curves": {"n_points": 11},
}


def _check_contract(d):
    json.dumps(d, allow_nan=False)
    for item in d["spline_knots"]:
        assert set(item) >= {"m", "knots", "rms"}
        assert item["rms"] <= item["rms_table_2_5"]          # Table 2.5 matched or beaten
    assert d["node_table_2_4"]["ratio"] == 1.5
    assert d["node_table_2_4"]["alpha"] == pytest.approx(0.05, abs=1e-12)
    assert set(d["node_prediction"]) >= {"mean_error_quadratic", "mean_error_spline",
                                         "combinations"}
    opt = d["optimal_setup"]
    for key in ("L_off", "w_L0", "K_p"):
        assert len(opt[key]) == 4
    assert opt["max_stiffness_zero_torque_alpha0"] == pytest.approx(2.5 / math.pi, abs=1e-12)
    assert opt["unreachable_penalty"] == 1.0
    # the brute-force grid never beats the exact (continuous-activation) evaluation
    bf = d["brute_force"]
    assert bf["objective_found"] >= bf["exact_objective_found"] - 1e-9
    assert bf["objective_table_3_5"] >= bf["exact_objective_table_3_5"] - 1e-9
    assert d["nlp"]["status"] and d["nlp"]["iterations"] > 0
    check = d["closed_form_check"]
    assert check["eq_2_14"] < 1e-10 and check["eq_3_5"] < 1e-12
    assert all(check["curves"][c]["stiffness_max_abs_diff"] < 1e-10
               for c in ("quadratic", "gaussian", "spline"))


def test_small_run_writes_the_contract_keys():
    cfg = parse_muscle_config(SMALL, file="small.toml")
    msgs = []
    d = run_muscle_analyses(cfg, progress=msgs.append).to_dict()
    _check_contract(d)
    assert d["node_prediction"]["combinations"] == 200
    assert msgs and all(isinstance(m, str) for m in msgs)
    # fig. 2.7 data: the elbow's stiffness at full co-activation and alpha = 0 is 21 N m/rad
    curves = d["elbow_curves"]
    assert len(curves["stiffness"]) == len(curves["coactivation"])


@pytest.mark.slow
def test_default_run_matches_the_thesis_claims():
    """The default configuration: 4356 node combinations (Section 2.3.4), all four m of
    Table 2.5, the NLP on 7 angles. Takes ~10 s on one core."""
    d = run_muscle_analyses(load_muscle_config()).to_dict()
    _check_contract(d)
    assert d["node_prediction"]["combinations"] == 4356
    assert [k["m"] for k in d["spline_knots"]] == [4, 6, 8, 10]
    # the NLP matches or beats Table 3.5 on E (unreachable bins charged 1, Section 3.3)
    assert d["optimal_setup"]["objective"] <= d["optimal_setup"]["objective_table_3_5"]
    # 7 angles: exact E 105.75, grid 108.57 (docs/muscles.md) against Table 3.5's 175.53 and
    # the 111.05 of the earlier independent-start formulation; seeds 1-3 give 105.52-107.39.
    # IPOPT is deterministic, but another casadi/MUMPS build may land in a neighbouring local
    # optimum: the bound 108 lies above the answers of four seeds and 3 below 111.05.
    assert d["optimal_setup"]["n_angles"] == 7
    assert d["optimal_setup"]["objective_table_3_5"] == pytest.approx(175.528, abs=1e-3)
    assert d["optimal_setup"]["objective"] < 108.0
    assert d["brute_force"]["objective_found"] < 111.0
    # warm-started continuation and smoothing study are there and cheap
    assert [c["smoothing"] for c in d["nlp"]["continuation"]] == [0.003, 0.001]
    assert d["nlp"]["smoothing_study"][0]["smoothing"] == 0.1
    assert all(c["iterations"] < 150 for c in d["nlp"]["continuation"])
    assert d["nlp"]["coarse_angles"] == 4 and len(d["nlp"]["coarse"]) == 4
