"""Fig. 5.14: impedance envelopes of the bio-inspired strategy against PD and the elbow model
without the drive, with the elastomer passivity bound."""

import json
import math
import types

import numpy as np
import pytest

from design.bio.fastmuscle import LinearisedJoint
from design.bio.impedance import bio_linear_gains, impedance_comparison
from design.muscle.model import elbow
from sysid.firmware import Cascade
from sysid.models import DriveModel


@pytest.fixture(scope="module")
def comp():
    return impedance_comparison(DriveModel.thesis(), cascade=Cascade())


def test_frequencies_next_to_the_thesis(comp):
    """With the 5e-3 kg·m² lever (a choice from a scan of the unknown lever inertia, see
    docs/bio_control.md) the linearised comparison gives 59 and 307 rad/s; the grid has 120
    log points over 0.1..1e4 rad/s (ratio 1.1 between points), so ±15 % around the thesis's
    60 and 300 rad/s is within two grid points."""
    assert comp.pd_above_bio_until_rad_s == pytest.approx(60.0, rel=0.15)
    assert comp.bio_controllable_until_rad_s == pytest.approx(300.0, rel=0.15)


def test_artifact_keys_and_thesis_numbers(comp):
    d = comp.to_dict()
    json.dumps(d)
    for key in ("pd_above_bio_until_rad_s", "bio_controllable_until_rad_s", "omega", "pd_min",
                "pd_max", "bio_min", "bio_max", "elbow_min", "elbow_max",
                "elastomer_passivity_bound"):
        assert key in d
    assert d["thesis"] == {"pd_above_bio_until_rad_s": 60.0,
                           "bio_controllable_until_rad_s": 300.0}
    assert d["figure"] == "Fig. 5.14"


def test_envelope_ordering_and_definitions(comp):
    comp = _arrays(comp)
    w = comp.omega
    assert np.all(comp.pd_max >= comp.pd_min) and np.all(comp.bio_max >= comp.bio_min)
    # definitions: PD max above bio max at every grid frequency up to the reported one
    f = comp.pd_above_bio_until_rad_s
    assert f is not None and np.all(comp.pd_max[w <= f] > comp.bio_max[w <= f])
    g = comp.bio_controllable_until_rad_s
    ratio = comp.bio_max / comp.bio_min
    assert ratio[w == g][0] > math.sqrt(2) and np.all(ratio[w > g] <= math.sqrt(2))
    # at high frequency every envelope is the load-side inertia J s (within 1 %)
    J = DriveModel.thesis().J_l + comp.settings.lever_inertia
    np.testing.assert_allclose(comp.bio_max[-1], J * w[-1], rtol=0.01)
    np.testing.assert_allclose(comp.pd_max[-1], J * w[-1], rtol=0.01)


def _arrays(comp):
    """The comparison's curves as numpy arrays (the record holds tuples)."""
    keys = ("omega", "pd_min", "pd_max", "bio_min", "bio_max", "elbow_min", "elbow_max")
    return types.SimpleNamespace(**{**comp.__dict__, **{k: np.array(getattr(comp, k))
                                                        for k in keys}})


def test_bio_linear_gains_reflex_and_muscles():
    """K_c = K_int + c_p,α c_p (t1 + t2)/2 and B_c = B_int + c_p,α c_d (t1 + t2)/2."""
    e = elbow()
    lin = LinearisedJoint(e)
    c = lin.coefficients(-0.3, 0.0)
    K, B = bio_linear_gains(e, alpha0=-0.3, coactivation=0.4)
    slope = 0.5 * (abs(c.t[0]) + abs(c.t[1]))
    assert K == pytest.approx(c.stiffness((0.4, 0.4)) + 50 * 0.05 * slope, rel=1e-9)
    assert B > 50 * 0.001 * slope
    K1, _ = bio_linear_gains(e, alpha0=-0.3, coactivation=1.0)
    assert K1 == pytest.approx(c.stiffness((1.0, 1.0)))   # Renshaw saturation: no reflex


def test_elbow_model_without_drive(comp):
    """Elbow envelope: |J s + B + K_eff/s| follows 1/ω at low frequency (stiffness-dominated)."""
    comp = _arrays(comp)
    w = comp.omega
    lo = w < 1.0
    slope = np.polyfit(np.log(w[lo]), np.log(comp.elbow_max[lo]), 1)[0]
    assert slope == pytest.approx(-1.0, abs=0.05)


def test_rigid_model_is_rejected():
    from sysid.errors import DataError

    with pytest.raises(DataError, match="elastic drive model"):
        impedance_comparison(DriveModel.thesis(model="rigid"))
