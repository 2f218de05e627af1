"""Hill-type muscle model: curves (eqs. 2.2-2.5, 2.8-2.10), geometry and torque (2.6, 2.7, 2.12,
2.13), closed-form stiffness/viscosity (2.14-2.16, 3.5) against casadi autodiff, dynamics (2.11)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from design.muscle.curves import (
    GAUSS_C,
    TABLE_2_5,
    GaussianCurve,
    QuadraticCurve,
    SplineCurve,
    force_velocity,
    force_velocity_slope,
    passive_force,
)
from design.muscle.model import (
    Muscle,
    elbow,
    evaluate_symbolic,
    four_muscle_setup,
    stiffness_eq_2_14,
    stiffness_eq_2_16,
    stiffness_eq_3_5,
    viscosity_eq_2_15_as_printed,
)
from design.muscle.surfaces import TABLE_3_5
from sysid.errors import WorkbenchError

CURVES = [QuadraticCurve(), GaussianCurve(), SplineCurve.clamped(TABLE_2_5[6][0])]
# closed forms and autodiff evaluate the same arithmetic in a different order: agreement to a
# few ulps of the largest term (K ~ 35 N m/rad for the elbow) is "rounding error"
ROUND = 1e-12


def test_gaussian_is_0_05_at_the_half_width_eq_2_2():
    g = GaussianCurve()
    assert math.isclose(GAUSS_C, math.log(0.05))
    assert np.allclose(g.value(np.array([-0.3, 0.3]), 0.3), 0.05, rtol=1e-14)
    assert g.value(0.0, 0.3) == 1.0


def test_quadratic_curve_eq_2_9_and_passive_eq_2_10():
    q = QuadraticCurve()
    # distinct numbers: w = 0.7, dl = 0.3 -> 1 - (3/7)^2
    assert math.isclose(q.value(0.3, 0.7), 1 - (0.3 / 0.7) ** 2)
    assert q.value(0.71, 0.7) == 0.0
    assert math.isclose(q.slope(-0.3, 0.7), 2 * 0.3 / 0.49)
    assert math.isclose(passive_force(0.3, 2.0), 2 * 0.09)
    assert passive_force(-0.3, 2.0) == 0.0


def test_force_velocity_eq_2_5():
    # F_V(0) = 1; F_V(-V_max) = N_n; F_V(V_max) = 0 (Table 2.3: V_max 150, N_n 1.8, K_v 5)
    assert force_velocity(0.0, 150.0, 1.8, 5.0) == pytest.approx(1.0, abs=1e-15)
    assert force_velocity(-150.0, 150.0, 1.8, 5.0) == pytest.approx(1.8, abs=1e-14)
    assert force_velocity(150.0, 150.0, 1.8, 5.0) == pytest.approx(0.0, abs=1e-15)
    # slopes of both branches at V = 0 (the kink); V = 0 uses the lengthening branch
    assert force_velocity_slope(1e-12, 150.0, 1.8, 5.0) == pytest.approx(-6 / 150, rel=1e-9)
    assert force_velocity_slope(0.0, 150.0, 1.8, 5.0) == pytest.approx(-0.8 * 38.8 / 150)


def test_elbow_tables_2_2_and_2_3_and_sign_convention_eq_2_12():
    j = elbow()
    assert j.r == 0.03 and j.J == 0.06125
    m1, m2 = j.muscles
    assert (m1.side, m1.L_off, m1.w_L0, m1.F_max) == (1, 0.0, 0.08, 800.0)
    assert (m2.side, m2.L_off, m2.w_L0, m2.F_max) == (-1, -0.035, 0.06, 1200.0)
    # J = M l^2 / 12 + M (l/2)^2 (parallel axis theorem, Section 2.1.3)
    assert math.isclose(1.5 * 0.35**2 / 12 + 1.5 * 0.175**2, j.J)
    alpha, a1, a2 = 0.2, 0.3, 0.7
    f1, f2 = j.muscle_forces(alpha, 0.0, [a1, a2])
    assert math.isclose(j.net_torque(alpha, 0.0, [a1, a2]), (f2 - f1) * j.r)   # eq. (2.12)
    # eq. (2.6): M1 lengthens with alpha
    assert j.length_offsets(alpha) == pytest.approx([0.03 * 0.2, -0.035 - 0.03 * 0.2])
    assert j.velocities(2.0) == pytest.approx([-0.06, 0.06])                     # eq. (2.7)


def test_elbow_stiffness_at_alpha0_full_coactivation_eq_2_16():
    # only M2 is off its optimum: K = 2 r^2 F2 |L_off2| / w2^2 = 2*0.0009*1200*0.035/0.0036 = 21
    assert elbow().stiffness(0.0, 0.0, [1.0, 1.0]) == pytest.approx(21.0, rel=1e-12)


@pytest.mark.parametrize("curve", CURVES, ids=lambda c: c.name)
def test_closed_forms_equal_casadi_autodiff(curve):
    rng = np.random.default_rng(7)
    j = elbow(curve)
    al, om = rng.uniform(-1, 1, 300), rng.uniform(-3, 3, 300)
    a = rng.uniform(0, 1, (2, 300))
    sym = j.symbolic()
    k_ad = evaluate_symbolic(sym.stiffness, al, om, a)
    b_ad = evaluate_symbolic(sym.viscosity, al, om, a)
    assert np.max(np.abs(j.stiffness(al, om, a) - k_ad)) < ROUND * 35
    assert np.max(np.abs(j.viscosity(al, om, a) - b_ad)) < ROUND
    tau = evaluate_symbolic(sym.tau, al, om, a)
    assert np.max(np.abs(j.net_torque(al, om, a) - tau)) < ROUND * 40


def test_eq_2_14_and_2_16_as_printed_equal_autodiff():
    rng = np.random.default_rng(11)
    j = elbow()
    al, om = rng.uniform(-1, 1, 200), rng.uniform(-3, 3, 200)
    a1, a2 = rng.uniform(0, 1, 200), rng.uniform(0, 1, 200)
    k_ad = evaluate_symbolic(j.symbolic().stiffness, al, om, [a1, a2])
    assert np.max(np.abs(stiffness_eq_2_14(j, al, om, a1, a2) - k_ad)) < ROUND * 35
    k0 = evaluate_symbolic(j.symbolic().stiffness, al, 0 * al, [a1, a2])
    assert np.max(np.abs(stiffness_eq_2_16(j, al, a1, a2) - k0)) < ROUND * 35


def test_eq_2_15_as_printed_is_viscosity_over_r():
    """Eq. (2.15)'s brackets are dF_V/d(r omega): printed = B / r away from omega = 0."""
    rng = np.random.default_rng(13)
    j = elbow()
    al = rng.uniform(-1, 1, 200)
    om = rng.choice([-1, 1], 200) * rng.uniform(0.01, 3, 200)
    a1, a2 = rng.uniform(0, 1, 200), rng.uniform(0, 1, 200)
    b_ad = evaluate_symbolic(j.symbolic().viscosity, al, om, [a1, a2])
    printed = viscosity_eq_2_15_as_printed(j, al, om, a1, a2)
    assert np.max(np.abs(printed * j.r - b_ad)) < ROUND
    assert np.all(b_ad > 0)   # viscosity is positive (F_V decreasing in V)


def test_eq_3_5_four_muscles_equals_autodiff():
    rng = np.random.default_rng(17)
    s = four_muscle_setup(L_off=TABLE_3_5[:4], w_L0=TABLE_3_5[4:8])
    al = rng.uniform(-math.pi / 2, math.pi / 2, 200)
    a = rng.uniform(0, 1, (4, 200))
    k_ad = evaluate_symbolic(s.symbolic().stiffness, al, 0 * al, a)
    assert np.max(np.abs(stiffness_eq_3_5(s, al, a) - k_ad)) < ROUND
    assert np.max(np.abs(s.stiffness(al, 0.0, a) - k_ad)) < ROUND


@settings(max_examples=40, deadline=None)
@given(alpha=st.floats(-1.2, 1.2), omega=st.floats(-2, 2), a1=st.floats(0, 1),
       a2=st.floats(0, 1))
def test_stiffness_is_minus_dtau_dalpha_by_finite_differences(alpha, omega, a1, a2):
    """Property: K = -d tau/d alpha (central differences, Gaussian curve is C^2)."""
    j = elbow(GaussianCurve())
    h = 1e-6
    fd = -(j.net_torque(alpha + h, omega, [a1, a2]) - j.net_torque(alpha - h, omega, [a1, a2])) / (
        2 * h)
    # truncation O(h^2 * tau''') ~ 1e-8 and cancellation ~ 1e-16 * 40 / h ~ 4e-9
    assert j.stiffness(alpha, omega, [a1, a2]) == pytest.approx(fd, abs=1e-6)


def test_dynamics_eq_2_11_gravity_and_load():
    j = elbow()
    a = [0.4, 0.6]
    alpha, omega, load = 0.3, -0.2, 1.7
    d = j.dynamics(np.array([alpha, omega]), a, load)
    tau_g = 1.5 * 9.81 * 0.175 * math.sin(alpha)
    assert d[0] == omega
    assert d[1] == pytest.approx((j.net_torque(alpha, omega, a) - tau_g - load) / 0.06125)


def test_bad_muscle_and_wrong_activation_count_raise():
    with pytest.raises(WorkbenchError, match="side"):
        Muscle(side=2, L_off=0.0, w_L0=0.5)
    with pytest.raises(WorkbenchError, match="w_L0"):
        Muscle(side=1, L_off=0.0, w_L0=0.0)
    with pytest.raises(WorkbenchError, match="2 activations"):
        elbow().net_torque(0.0, 0.0, [1.0])
