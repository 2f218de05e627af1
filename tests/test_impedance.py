"""Impedance and passivity of the joint (design.impedance; thesis Section 5.3.4)."""

import numpy as np
import pytest

from design.impedance import ecm_impedance, impedance_analysis
from design.passivity import passivity_test
from design.plant import PIGains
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
    assert np.all(result.pd_min <= result.pd_max)
    assert result.passivity_intrinsic["passive"] and result.passivity_elastomer["passive"]
    # Fig. 5.14b: the PD range spans decades at low frequency and closes at high frequency
    assert result.pd_max[0] / result.pd_min[0] > 1e3
    assert result.pd_max[-1] / result.pd_min[-1] < 1.1
    assert result.controllable_up_to_rad_s is not None
    assert 30 < result.controllable_up_to_rad_s < 3e3
