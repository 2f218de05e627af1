"""The activation-linear joint (design.bio.fastmuscle) against the MuscleSet it linearises
(eqs. 2.1, 2.13, 2.14, 3.4, 3.5) and the exact stiffness-loop solve of the bio controller."""

import numpy as np
import pytest

from design.bio.clamped import four_muscle_node, optimal_setup, two_muscle_node
from design.bio.controller import solve_coactivation
from design.bio.fastmuscle import LinearisedJoint
from design.muscle.curves import GaussianCurve
from design.muscle.model import elbow, stiffness_eq_3_5
from sysid.errors import WorkbenchError


@pytest.mark.parametrize("setup", [elbow(), four_muscle_node(), optimal_setup()],
                         ids=["elbow", "four_node", "optimal"])
def test_coefficients_reproduce_muscleset(setup):
    rng = np.random.default_rng(7)
    lin = LinearisedJoint(setup)
    for _ in range(50):
        al = rng.uniform(-0.9, 0.7)
        om = rng.uniform(-3.0, 3.0)
        a = rng.uniform(0, 1, setup.n)
        c = lin.coefficients(al, om)
        # exact identities (same formulas), so a tight relative tolerance
        assert c.torque(a) == pytest.approx(float(setup.net_torque(al, om, list(a))),
                                            rel=1e-10, abs=1e-12)
        assert c.stiffness(a) == pytest.approx(float(setup.stiffness(al, om, list(a))),
                                               rel=1e-10, abs=1e-12)
        assert c.viscosity(a) == pytest.approx(float(setup.viscosity(al, om, list(a))),
                                               rel=1e-10, abs=1e-12)


def test_static_coefficients_match_eq_3_5():
    setup = optimal_setup()  # K_p = 0: eq. (3.5) holds exactly
    lin = LinearisedJoint(setup)
    al = np.linspace(-1.5, 1.5, 7)
    T, K, tp, kp = lin.static_coefficients(al)
    a = np.array([0.3, 0.7, 0.11, 0.13])
    np.testing.assert_allclose(K @ a + kp, stiffness_eq_3_5(setup, al, a), atol=1e-12)
    np.testing.assert_allclose(T @ a + tp, setup.net_torque(al, 0.0, list(a)), atol=1e-12)


def test_rejects_non_quadratic_curve():
    with pytest.raises(WorkbenchError, match="quadratic"):
        LinearisedJoint(elbow(GaussianCurve()))


def test_solve_coactivation_is_a_fixed_point():
    """x = c_p (K_des - K(x)) + rhs with K piecewise linear through the Renshaw saturation."""
    rng = np.random.default_rng(3)
    for _ in range(200):
        p1, p2 = rng.uniform(0, 1.2, 2)
        k1, k2 = rng.uniform(-3, 30, 2)
        k0 = rng.uniform(0, 2)
        c_p, rhs, kd = rng.uniform(0, 0.2), rng.uniform(-1, 1), rng.uniform(0, 40)
        x = solve_coactivation(p1, p2, k1, k2, k0, c_p=c_p, rhs=rhs, k_des=kd)
        kk = k0 + k1 * np.clip(p1 + x, 0, 1) + k2 * np.clip(p2 + x, 0, 1)
        assert x == pytest.approx(c_p * (kd - kk) + rhs, abs=1e-9)


def _every_breakpoint_solve(p1, p2, k1, k2, k0, *, c_p, rhs, k_des):
    """solve_coactivation as it was before it stopped at the answer's segment: h at every
    breakpoint, then the first sign change from the left."""
    pts = sorted({-p1, 1.0 - p1, -p2, 1.0 - p2})
    hv = [x - c_p * (k_des - (k0 + k1 * min(max(p1 + x, 0.0), 1.0)
                              + k2 * min(max(p2 + x, 0.0), 1.0))) - rhs for x in pts]
    if hv[0] >= 0.0:
        return pts[0] - hv[0]
    for i in range(len(pts) - 1):
        if hv[i] < 0.0 <= hv[i + 1]:
            x0, x1, h0, h1 = pts[i], pts[i + 1], hv[i], hv[i + 1]
            return x0 if h1 == h0 else x0 - h0 * (x1 - x0) / (h1 - h0)
    return pts[-1] - hv[-1]


def test_solve_coactivation_stops_at_the_answer_bit_for_bit():
    """The solve that evaluates h only up to the segment of its answer gives the float of the
    one that evaluates every breakpoint: slopes of both signs (h need not be monotone), equal
    breakpoints, zero drives, both saturations."""
    rng = np.random.default_rng(17)
    for i in range(5000):
        p1 = 0.0 if i % 11 == 0 else rng.uniform(0, 1.5)
        p2 = p1 if i % 13 == 0 else (0.0 if i % 7 == 0 else rng.uniform(0, 1.5))
        k1, k2 = rng.uniform(-30, 30, 2)
        k0, c_p = rng.uniform(-2, 2), rng.choice([0.0, 0.05, rng.uniform(0, 2)])
        rhs, kd = rng.uniform(-2, 2), rng.uniform(0, 40)
        args = (p1, p2, k1, k2, k0)
        kw = dict(c_p=c_p, rhs=rhs, k_des=kd)
        assert repr(solve_coactivation(*args, **kw)) == repr(_every_breakpoint_solve(*args, **kw))


@pytest.mark.parametrize("setup", [elbow(), four_muscle_node()], ids=["elbow", "four_node"])
def test_torque_is_the_coefficients_torque_exactly(setup):
    """LinearisedJoint.torque (every RK4 stage of Fig. 4.9) and the controller's sum of
    coefficients(alpha, omega).t (its tau_net, reused as the first stage) are the same number
    (equal as floats) over the joint range, both speed branches of F_V and saturated muscles."""
    rng = np.random.default_rng(5)
    lin = LinearisedJoint(setup)
    for _ in range(2000):
        alpha, omega = rng.uniform(-1.5, 1.5), rng.normal(0, 3.0)
        a = tuple(rng.choice([0.0, 1.0, rng.uniform()]) for _ in range(setup.n))
        c = lin.coefficients(alpha, omega)
        total = c.t[0] * a[0]
        for ti, ai in zip(c.t[1:], a[1:], strict=True):
            total = total + ti * ai
        assert lin.torque(alpha, omega, a) == total + c.t_p


def _pair_states(setup, rng, n=5000):
    """Joint states over (beyond) the range, at rest every fifth, every seventh at a muscle's
    dl = 0 (the passive part's edge)."""
    offs = [float(-m.L_off / (m.side * setup.r)) for m in setup.muscles]
    for i in range(n):
        yield (offs[i % 2] if i % 7 == 0 else rng.uniform(-2.0, 2.0),
               0.0 if i % 5 == 0 else rng.normal(0, 3.0))


@pytest.mark.parametrize("setup", [elbow(), two_muscle_node()], ids=["elbow", "two_node"])
def test_pair_torque_is_the_torque_bit_for_bit(setup):
    """LinearisedJoint.pair_torque (the RK4 stages of Fig. 4.9) gives torque()'s float, signed
    zeros included, over the joint range, both speed branches of F_V, muscles outside their
    active range, at rest, with zero and saturated activations."""
    rng = np.random.default_rng(11)
    lin = LinearisedJoint(setup)
    pair = lin.pair_torque()
    for alpha, omega in _pair_states(setup, rng):
        a = tuple(rng.choice([0.0, -0.0, 1.0, rng.uniform()]) for _ in range(2))
        assert repr(pair(alpha, omega, a)) == repr(lin.torque(alpha, omega, a))
    with pytest.raises(WorkbenchError, match="two muscles"):
        LinearisedJoint(four_muscle_node()).pair_torque()


@pytest.mark.parametrize("setup", [elbow(), two_muscle_node()], ids=["elbow", "two_node"])
def test_pair_torque_stiffness_is_torque_stiffness_bit_for_bit(setup):
    """LinearisedJoint.pair_torque_stiffness (the bio controller's call at every sample) gives
    torque_stiffness()'s floats, signed zeros included, on the same family of states."""
    lin = LinearisedJoint(setup)
    pair = lin.pair_torque_stiffness()
    for alpha, omega in _pair_states(setup, np.random.default_rng(13)):
        (t1, t2), (k1, k2), t_p, k_p = pair(alpha, omega)
        t, k, tp, kp = lin.torque_stiffness(alpha, omega)
        assert repr((t1, t2, k1, k2, t_p, k_p)) == repr((*t, *k, tp, kp))
    with pytest.raises(WorkbenchError, match="two muscles"):
        LinearisedJoint(four_muscle_node()).pair_torque_stiffness()


@pytest.mark.parametrize("setup", [elbow(), four_muscle_node()], ids=["elbow", "four_node"])
def test_torque_stiffness_is_the_coefficients_exactly(setup):
    """LinearisedJoint.torque_stiffness (the bio controller's call at every sample) gives
    coefficients()' torque and stiffness parts as the same floats, over the joint range, both
    speed branches of F_V and outside the active range."""
    rng = np.random.default_rng(7)
    lin = LinearisedJoint(setup)
    for _ in range(2000):
        alpha, omega = rng.uniform(-2.0, 2.0), rng.normal(0, 3.0)
        c = lin.coefficients(alpha, omega)
        assert lin.torque_stiffness(alpha, omega) == (c.t, c.k, c.t_p, c.k_p)
