"""newton_solve's ``reuse`` (each step's Newton starts with the previous step's Jacobian): the
same roots as a fresh forward difference at every step, to the solver's tolerance, on a family
of piecewise-linear loops and on every step of every Chapter 3 run."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import design.bio.clamped as clamped
import design.bio.torque_stiffness as ts
from design.bio import strategies
from design.bio.clamped import newton_solve

TOL = 1e-10   # newton_solve's default


def _loop(c: np.ndarray, z: np.ndarray):
    """A clamped-lever-like loop per row: PI outputs on saturated activations (piecewise
    linear, slopes up to c), the integral parts z constant within a step."""
    def fun(u, rows=None):
        cc, zz = (c, z) if rows is None else (c[rows], z[rows])
        reps = u.shape[0] // cc.shape[0]
        cc, zz = np.tile(cc, (reps, 1)), np.tile(zz, (reps, 1))
        a = np.clip(u, 0.0, 1.0)
        mix = np.stack([a[:, 0] + 0.3 * a[:, 1], a[:, 1] + 0.2 * a[:, 0]], axis=1)
        return cc * (zz - mix)
    return fun


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_groups=st.integers(1, 4),
       gain=st.floats(0.1, 1.0), subset=st.booleans())
def test_reuse_gives_the_fresh_roots_over_a_sequence_of_steps(seed, n_groups, gain, subset):
    """A run of 30 "time steps" (the constant part moving smoothly, across kinks, and the
    gains, up to Table 3.6's c_p <= 1, switched on at step 10 like Figs. 3.2/3.3; larger gains
    make the plain Newton iteration cycle on this toy loop's kinks, with or without ``reuse``):
    with ``reuse`` every step's root is the
    fresh Jacobian's to the tolerance, and each residual is below TOL. Both are roots of the
    same G to TOL; ∂G/∂u = I + C M with C <= gain and M's entries in [0, 1.3] (activation
    slopes 0 or 1), whose inverse is at most 1 + 2·gain here (checked: Cramer's rule on 2x2),
    so |Δu| <= 2 TOL (1 + 2 gain)."""
    rng = np.random.default_rng(seed)
    grp = np.repeat(np.arange(n_groups), rng.integers(1, 4, n_groups))
    nb = grp.size
    c = gain * rng.uniform(0.2, 1.0, (nb, 2))
    u_fresh = u_reuse = np.zeros((nb, 2))
    phase = rng.uniform(0, 6, (nb, 2))
    reuse: dict = {}
    for step in range(30):
        z = np.sin(0.3 * step + phase) * 1.5
        cs = c if step >= 10 else 0.0 * c
        fun = _loop(cs, z)
        u_fresh, r_fresh = newton_solve(fun, u_fresh, groups=grp, stacked=True, subset=subset)
        u_reuse, r_reuse = newton_solve(fun, u_reuse, groups=grp, stacked=True, subset=subset,
                                        reuse=reuse)
        assert np.all(r_fresh < TOL) and np.all(r_reuse < TOL)
        np.testing.assert_allclose(u_reuse, u_fresh, rtol=0, atol=2 * TOL * (1 + 2 * gain))
        u_reuse = u_fresh.copy()   # the next step from the same start


def test_a_stale_jacobian_that_makes_it_worse_is_dropped():
    """The previous step's Jacobian from the loop switched off (identity) against a gain-30 loop
    (Fig. 3.2's torque P switching on): the step it gives is worse, so the group starts again
    and iterates exactly as without ``reuse`` (bit for bit)."""
    def fun(u):
        return np.stack([30.0 * (0.2 - 0.5 * np.clip(u[:, 0], 0, 1)), 0.5 - 0.1 * u[:, 1]],
                        axis=-1)
    u0 = np.zeros((1, 2))
    reuse = {"jac": np.eye(2)[None]}
    fresh, r0 = newton_solve(fun, u0.copy())
    got, r1 = newton_solve(fun, u0.copy(), reuse=reuse)
    np.testing.assert_array_equal(got, fresh)
    assert r1 == r0 < TOL
    np.testing.assert_allclose(reuse["jac"][0], [[16.0, 0.0], [0.0, 1.1]], rtol=1e-6)


def _newton_log(monkeypatch):
    """Every newton_solve answer of the Chapter 3 modules, in call order."""
    log: list[tuple[np.ndarray, np.ndarray]] = []
    orig = clamped.newton_solve

    def recording(*a, **k):
        u, r = orig(*a, **k)
        log.append((u.copy(), np.atleast_1d(r).copy()))
        return u, r

    monkeypatch.setattr(clamped, "newton_solve", recording)
    monkeypatch.setattr(ts, "newton_solve", recording)
    return log


@pytest.mark.slow
@pytest.mark.parametrize("run", ["3.2/3.3", "3.8/3.9", "3.13/3.17"])
def test_every_chapter_3_step_has_the_fresh_jacobians_root(monkeypatch, run):
    """Every step of every Chapter 3 run (Figs. 3.2/3.3, 3.8/3.9, 3.13 + 3.17 as the study
    steps them): the Newton answer with ``reuse`` equals the fresh forward difference's to the
    solver's tolerance. Both are roots of the same G to TOL = 1e-10; measured |Δu| <= 5e-11
    (Figs. 3.2/3.3: bit for bit); 1e-9 = 10 TOL allows |∂G/∂u|^-1 up to 5. The runs keep the
    same number of steps and every residual below TOL."""
    log = _newton_log(monkeypatch)

    def go(reuse):
        log.clear()
        if run == "3.2/3.3":
            ts.two_muscle_runs(reuse_jacobian=reuse)
        elif run == "3.8/3.9":
            ts.node_control_runs(reuse_jacobian=reuse)
        else:
            cases = strategies._surface_runs()[0] + strategies._response_runs()[0]
            clamped.simulate_clamped_cases(cases, duration=10.0, dt=0.01,
                                           reuse_jacobian=reuse)
        return list(log)

    fresh, kept = go(False), go(True)
    assert len(fresh) == len(kept) > 1000
    for (uf, rf), (uk, rk) in zip(fresh, kept, strict=True):
        assert uf.shape == uk.shape
        assert np.all(rf < TOL) and np.all(rk < TOL)
        assert np.max(np.abs(uf - uk)) <= 10 * TOL
