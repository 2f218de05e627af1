"""Impedance and passivity of the joint (design.drive.impedance; thesis Section 5.3.4)."""

import numpy as np
import pytest

from design.drive.impedance import ecm_impedance, impedance_analysis
from design.drive.passivity import passivity_test
from design.drive.plant import PIGains
from sysid.models import DriveModel

M = DriveModel.thesis()


def test_ecm_impedance_is_passive():
    """Eq. (5.1) with positive parameters: Re ECM(jω)/(jω) >= 0 (Kelvin-Voigt elements)."""
    assert passivity_test(ecm_impedance(M)).passive


@pytest.fixture(scope="module")
def result():
    return impedance_analysis(M, PIGains(0.00312, 0.312), PIGains(10, 300), n_points=60,
                              n_gains=3)


def test_envelopes_and_intrinsic(result):
    assert np.all(np.asarray(result.pd_min) <= np.asarray(result.pd_max))
    assert result.passivity_intrinsic.passive and result.passivity_elastomer.passive
    # Fig. 5.14b: the PD range spans decades at low frequency and closes at high frequency
    assert result.pd_max[0] / result.pd_min[0] > 1e3
    assert result.pd_max[-1] / result.pd_min[-1] < 1.1
    assert result.controllable_up_to_rad_s is not None
    assert 30 < result.controllable_up_to_rad_s < 3e3


@pytest.mark.parametrize("torque", [PIGains(10, 300), PIGains(3, 30), PIGains(1, 10),
                                    PIGains(20, 600)])
def test_stiffness_bound_undefined_because_of_torque_sensitivity_peak(torque):
    """Section 5.3.4 / footnote 9 (Vallery et al. 2007): |Z| <= |ECM/s| at every frequency up to
    the controllable one. On the thesis drive no k_p meets it: with imposed output motion the
    clamped torque loop's sensitivity S multiplies the elastomer impedance, and |S| > 1 around
    the torque crossover (Bode's integral). So at the smallest k_p the ratio |Z|/|ECM/s|
    peaks at max|S| (within 5 %: the J_L s, d_L and T k_p/s terms) at the frequency of the
    sensitivity peak (within 10 %: the 120-point grid spaces 10 % apart), for four torque designs
    (Table 5.8's and three others), and no k_p brings the worst ratio below 1."""
    r = impedance_analysis(M, PIGains(0.00312, 0.312), torque, n_points=120, n_gains=3)
    ms = r.torque_sensitivity_peak
    assert r.stiffness_bound_k_p is None and r.stiffness_bound_passive is None
    assert ms["value"] > 1.4
    assert r.stiffness_bound_ratio_smallest_k_p == pytest.approx(ms["value"], rel=0.05)
    assert r.stiffness_bound_ratio_omega_rad_s == pytest.approx(ms["omega_rad_s"], rel=0.1)
    assert r.stiffness_bound_best_ratio > 1.1
    assert "max|S_tau|" in r.stiffness_bound_note
    d = r.to_dict()
    assert d["stiffness_bound_k_p"] is None and d["stiffness_bound_note"]
