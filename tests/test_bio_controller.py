"""The bio-inspired controller, eqs. (4.3)-(4.10), one sample at a time with distinct gains."""

import pytest

from design.bio.controller import BioController, BioGains
from design.bio.fastmuscle import LinearisedJoint
from design.muscle.model import elbow
from sysid.errors import WorkbenchError


def _ctrl(**kw):
    g = BioGains(c_p=0.03, c_d=0.007, c_p_alpha=11.0, c_ff_alpha=0.013, c_p_k=0.05,
                 c_i_k=6.0, c_s=0.25, window_s=0.5, **kw)
    return BioController(elbow(), dt=1e-3, alpha_ref=-0.3, k_ref=3.0, gains=g), g


def test_first_sample_eqs_4_3_to_4_6():
    c, g = _ctrl()
    out = c.step(0.0, -0.35, 0.0, 0.0)
    e = -0.3 - (-0.35)                                        # eq. (4.4), no load: Δα = 0
    assert out.e_alpha == pytest.approx(e)
    assert out.delta_alpha == 0.0
    ff = abs(0.013 * -0.3)
    drive = abs(11.0 * 0.03 * e)                              # ė = 0 at the first sample
    # e > 0: M2 (the flexor, positive torque) gets the reflex, M1 only the feed-forward
    assert out.a1 == pytest.approx(min(max(ff + out.a_k, 0.0), 1.0))
    assert out.a2 == pytest.approx(min(max(ff + drive + out.a_k, 0.0), 1.0))
    # stiffness PI closed on its own output (eqs. 4.9, 4.10), integrator still 0
    assert out.a_k == pytest.approx(0.05 * (3.0 - out.k_comp), abs=1e-12)
    lin = LinearisedJoint(elbow())
    assert out.k_comp == pytest.approx(lin.coefficients(-0.35, 0.0).stiffness((out.a1, out.a2)))
    assert out.tau_net == pytest.approx(lin.torque(-0.35, 0.0, (out.a1, out.a2)))
    assert out.tau_net > 0


def test_load_offset_eq_4_3_and_adaptation_eq_4_8():
    c, g = _ctrl()
    # build a window of |e| without load: K_S must stay 0 (τ_L = 0)
    for k in range(600):
        out = c.step(k * 1e-3, -0.4, 0.0, 0.0)
        assert out.k_s == 0.0
    # now a load: K_S = c_S Σ|e| dt over the last 0.5 s (time in ms, Table 4.2's T = 500 ms)
    out = c.step(0.6, -0.4, 0.0, 1.5)
    # the window holds 500 samples of |e| = |-0.3 - (-0.4)| = 0.1, each 1 ms long:
    # K_S = 0.25 * (500 * 0.1) * 1 (ms) = 12.5 N·m/rad
    assert out.k_s == pytest.approx(12.5, rel=1e-9)
    assert out.k_des == pytest.approx(3.0 + out.k_s)
    assert out.delta_alpha == pytest.approx(1.5 / out.k_des)
    assert out.e_alpha == pytest.approx(-0.3 + 1.5 / out.k_des + 0.4)


def test_reciprocal_inhibition_sign():
    c, _ = _ctrl()
    out = c.step(0.0, -0.2, 0.0, 0.0)        # lever above the set point: e < 0 -> M1
    assert out.e_alpha < 0
    assert out.a1 > out.a2
    assert out.tau_net < 0


def test_printed_inhibition_uses_error_sign():
    c, _ = _ctrl(inhibition="error")
    c.step(0.0, -0.35, 0.0, 0.0)
    # moving fast towards the target: e > 0 but ė very negative, a_ms < 0
    out = c.step(1e-3, -0.3005, 0.0, 0.0)
    assert out.e_alpha > 0
    assert out.a2 > out.a1          # printed rule keeps M2 (anti-damping, docs)
    c2, _ = _ctrl()
    c2.step(0.0, -0.35, 0.0, 0.0)
    out2 = c2.step(1e-3, -0.3005, 0.0, 0.0)
    assert out2.a1 > out2.a2        # spindle-sign rule brakes with M1


def test_bad_gains_raise():
    with pytest.raises(WorkbenchError, match="inhibition"):
        BioGains(inhibition="sometimes")
    with pytest.raises(WorkbenchError, match="c_p"):
        BioGains(c_p=-1.0)
    with pytest.raises(WorkbenchError, match="dt"):
        BioController(elbow(), dt=0.0, alpha_ref=0.0)
