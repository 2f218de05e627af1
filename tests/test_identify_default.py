"""`jointlab identify` on the bundled default project: the identification issue's must-shows.

Truth: the sidecar JSON of each bundled log (datasets/thesis_drive/*.json; Tables 5.2, 5.5, 5.7).
Each identifiable parameter within 3 σ̂ and within 2 % of the truth; the fitted ECM's frequency
response within 3 % over the band the records excite; J_g and J_l reported as not identifiable
from the motor-side outputs.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import REPO
from jointlab.cli import main
from sysid.models import ECM

BUNDLED = REPO / "datasets" / "thesis_drive"


@pytest.fixture(scope="module")
def identified(tmp_path_factory):
    out = tmp_path_factory.mktemp("identify")
    assert main(["identify", str(BUNDLED / "project.toml"), "--out", str(out)]) == 0
    return json.loads((out / "identified.json").read_text())["experiments"]


def truth(log: str) -> dict:
    return json.loads((BUNDLED / f"{log}.json").read_text())["truth"]


def assert_close(param: dict, true: float, name: str):
    err = abs(param["value"] - true)
    assert err < 0.02 * abs(true), f"{name}: {param['value']} vs {true} (> 2 %)"
    assert param["stderr"] is not None and err < 3 * param["stderr"], \
        f"{name}: error {err:.3g} > 3 σ̂ = {3 * param['stderr']:.3g}"


def selected_params(entry: dict) -> dict:
    return entry["models"][entry["selected"]["model"]]["params"]


def test_every_experiment_has_a_selected_model(identified):
    assert set(identified) == {"friction", "gearbox", "elastomer", "graybox", "sweep"}
    for name, entry in identified.items():
        assert entry["selected"]["model"] in entry["models"], name
        assert entry["selected"]["reason"], name


def test_friction_matches_truth(identified):
    """Section 5.2.2, eq. (5.9): F_vd, F_vs of the bundled friction steps."""
    entry = identified["friction"]
    assert entry["selected"]["model"] == "coulomb_viscous"
    true = truth("friction_steps")["friction"]
    for name in ("F_vd", "F_vs"):
        assert_close(selected_params(entry)[name], true[name], name)


def test_gearbox_matches_table_5_5(identified):
    """Section 5.2.1, Table 5.5: the cubic model k_FS1, k_FS3."""
    entry = identified["gearbox"]
    assert entry["selected"]["model"] == "cubic"
    true = truth("gearbox_clamp")["gearbox"]
    params = selected_params(entry)
    assert_close(params["k_fs1"], true["k_fs1"], "k_fs1")
    assert_close(params["k_fs3"], true["k_fs3"], "k_fs3")


def test_graybox_identifiable_parameters_match_truth(identified):
    """Section 5.2.3, Table 5.7: J_m, F_vd, F_vs from motor-side outputs."""
    true = truth("graybox_estimation")
    params = selected_params(identified["graybox"])
    assert_close(params["J_m"], true["J_m"], "J_m")
    assert_close(params["F_vd"], true["friction"]["F_vd"], "F_vd")
    assert_close(params["F_vs"], true["friction"]["F_vs"], "F_vs")


def test_graybox_reports_J_g_and_J_l_not_identifiable(identified):
    model = identified["graybox"]["models"]["two_mass"]
    text = " ".join(model["diagnostics"])
    for name in ("J_g", "J_l"):
        assert f"{name}: not identifiable" in text
    validation = identified["graybox"]["validation"]
    assert len(validation) == 2
    for record in validation:  # Fig. 5.7 overlays: measured and simulated outputs
        n = len(record["t"])
        assert 100 < n <= 2000
        for output in ("theta_m", "omega_m"):
            assert len(record["signals"][output]["measured"]) == n
            assert len(record["signals"][output]["simulated"]) == n
            assert record["fit_percent"][output] > 90.0


def test_ecm_frequency_response_within_3_percent_over_excited_band(identified):
    """Section 5.1.2, Table 5.2: |ECM(jω)| and its phase against the truth over the band."""
    model = identified["elastomer"]["models"]["ecm"]
    lo, hi = model["extra"]["band_rad_s"]
    assert 0.5 < lo < hi < 100  # the low/high-frequency records excite ~0.2–2 Hz
    fitted = ECM(**{k: model["params"][k]["value"] for k in ("k1", "k2", "k3", "d1", "d2")})
    true = ECM(**{k: v for k, v in truth("elastomer_low")["ecm"].items() if k != "type"})
    w = np.logspace(np.log10(lo), np.log10(hi), 200)
    rel = np.abs(fitted.frequency_response(w) / true.frequency_response(w) - 1)
    assert rel.max() < 0.03


def test_graybox_starts_from_the_friction_and_elastomer_fits_of_the_same_run(identified):
    """The gray-box step is handed the earlier fits (no refit): its start values are the
    friction experiment's coulomb_viscous F_vd, F_vs."""
    start = identified["graybox"]["start"]
    friction = identified["friction"]["models"]["coulomb_viscous"]["params"]
    assert start["friction_from"] == "friction experiment 'friction' (coulomb_viscous)"
    assert start["ecm_from"] == "elastomer experiment 'elastomer'"
    for name in ("F_vd", "F_vs"):
        assert start["values"][name] == friction[name]["value"]


def test_sweep_cross_check_converges_and_holds_what_the_frf_cannot_determine(identified):
    """docs/frequency_response.md, "Parametric cross-check": below the 1 kHz loop's Nyquist
    frequency the sweep sees the motor inertia, not the load side behind the elastomer (its
    mode ≈ 4.4e3 rad/s): J_l_frf and ecm_scale_frf are held at the design model's values
    (the free fit stopped at the 200-evaluation limit), the fit converges, J_m_frf matches the
    sweep's truth and the model explains the FRF to its noise."""
    entry = identified["sweep"]
    fit = entry["models"]["drive_seen"]
    assert fit["success"] is True and fit["status"] == "converged"
    assert fit["iterations"] < 50
    assert fit["extra"]["held"] == ["J_l_frf", "ecm_scale_frf"]
    params = fit["params"]
    # fitted, not held at the start (the design model's J_m: the gray-box fit's)
    assert params["J_m_frf"]["value"] != selected_params(identified["graybox"])["J_m"]["value"]
    assert_close(params["J_m_frf"], truth("speed_sweep")["J_m"], "J_m_frf")
    assert params["ecm_scale_frf"]["value"] == 1.0  # the elastomer fit's ECM, unscaled
    for name in ("J_l_frf", "ecm_scale_frf"):  # their σ if they were freed: far above 50 %
        assert params[name]["stderr"] > 100 * params[name]["value"]
        # and their diagnostic line says they were held (as the gray-box fit's held ones)
        (line,) = [d for d in fit["diagnostics"] if d.startswith(f"{name}: ")]
        rel = float(line.split("if it were fitted ")[1].split(" %")[0])
        assert rel > 1e4 and "held at its starting value" in line
    assert 0.8 < entry["chi2_per_line"] < 1.6  # 4/3 expected for σ² from 5 periods
    (held,) = [f for f in entry["findings"] if f.startswith("not determined")]
    assert "J_l_frf, ecm_scale_frf held at their start values" in held
