"""run_bio_analyses: the muscle.json contract (table_4_1, fig_4_9) and the figure labels."""

import json

import pytest

from design.bio.analysis import BioConfig, run_bio_analyses


@pytest.fixture(scope="module")
def light():
    return run_bio_analyses(config=BioConfig(include_chapter_3=False, include_drive=False,
                                           include_sensitivity=False))


def test_muscle_json_contract(light):
    d = light.to_dict()
    s = json.dumps(d, allow_nan=False)
    assert "NaN" not in s
    assert set(light.stability.table_4_1()) >= {"a2_low", "a2_high"}
    f49 = light.fig_4_9.fig_4_9()
    assert set(f49) >= {"stiffness_slow_load_mean", "stiffness_fast_load_mean",
                        "stiffness_reference"}
    assert f49["stiffness_reference"] == 3.0
    assert d["figures"][:3] == ["Table 4.1", "Fig. 4.2", "Fig. 4.9"]
    for c in d["claims"]:
        assert set(c) >= {"claim", "value", "threshold", "holds"}
    assert d["fig_4_9"]["integrator"]["method"].startswith("RK4")
    assert d["claims_holding"] <= d["claims_total"] == len(light.claims)


def test_progress_is_called():
    msgs = []
    run_bio_analyses(config=BioConfig(include_chapter_3=False, include_drive=False,
                                           include_sensitivity=False),
                     progress=msgs.append)
    assert len(msgs) == 2 and "Fig. 4.9" in msgs[1]
