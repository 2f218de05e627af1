"""Rigid-axis loops (design/drive/rigid.py) against closed forms, and on the EMPS numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from design.drive.plant import PIGains
from design.drive.rigid import (
    RigidAxis,
    RigidSpec,
    design_rigid,
    evaluate_position,
    evaluate_speed,
    speed_loops,
)
from sysid.errors import DataError

# EMPS_Description.pdf §3.4 (IDIM): M 95.1089 kg, F_v 203.5034 N·s/m, F_c 20.3935 N; Ts 1 ms
EMPS = RigidAxis(inertia=95.1089, viscous=203.5034, coulomb=20.3935, motion="linear")
SPEC = RigidSpec(sample_time_s=1e-3)


def pi_first_order_closed_form(J, F, k, i):
    """L(s) = (k s + i)/(s (J s + F)): |L(jw)| = 1 gives
    J² w⁴ + (F² − k²) w² − i² = 0, and PM = 90° + atan(k w/i) − atan(J w/F)."""
    a, b, c = J**2, F**2 - k**2, -(i**2)
    w2 = (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)
    w = math.sqrt(w2)
    pm = 90.0 + math.degrees(math.atan2(k * w, i)) - math.degrees(math.atan2(J * w, F))
    return w, pm


@pytest.mark.parametrize("J,F,k,i", [(95.1089, 203.5034, 13500.0, 5.0e5),
                                     (2.0e-5, 1.0e-4, 3.0e-3, 0.3),
                                     (1.0, 0.0, 10.0, 2.0)])
def test_speed_pi_on_first_order_plant_matches_closed_form(J, F, k, i):
    ax = RigidAxis(inertia=J, viscous=F)
    res = evaluate_speed(ax, PIGains(k, i), SPEC)
    v = res.verdict_continuous
    w, pm = pi_first_order_closed_form(J, F, k, i)
    assert v.stable
    assert v.crossover_frequency_rad_s == pytest.approx(w, rel=1e-8)
    assert v.phase_margin_deg == pytest.approx(pm, abs=1e-6)
    # poles of J s² + (F + k) s + i = 0
    poles = np.sort_complex(np.roots([J, F + k, i]))
    np.testing.assert_allclose(np.sort_complex(np.array(v.closed_loop_poles)), poles,
                               rtol=1e-8)


@pytest.mark.slow  # ~4 s CPU (issue 23)
def test_position_p_on_ideal_speed_loop_is_an_integrator():
    """With a very fast speed loop, L_pos = k_p W(s) -> k_p/s: crossover k_p, PM 90°."""
    ax = RigidAxis(inertia=1.0, viscous=0.0)
    fast = PIGains(1.0e5, 1.0e6)  # speed loop bandwidth ~1e5 rad/s
    res = evaluate_position(ax, fast, 10.0, RigidSpec(sample_time_s=1e-6))
    v = res.verdict_continuous
    assert v.crossover_frequency_rad_s == pytest.approx(10.0, rel=1e-3)
    assert v.phase_margin_deg == pytest.approx(90.0, abs=0.1)


def test_design_meets_its_discrete_phase_margins_emps():
    d = design_rigid(EMPS, SPEC)
    for loop in (d.speed, d.position):
        vd = loop.verdict_discrete
        assert vd.stable and loop.passed
        # the design places the crossover on the target margin (grid point just above it)
        assert 60.0 <= vd.phase_margin_deg < 60.5
    # the PI zero sits a factor 4 below the crossover it was designed for
    g = d.speed.gains
    assert g["i"] / g["k"] == pytest.approx(d.speed.verdict_discrete
                                            .crossover_frequency_rad_s / 4, rel=0.02)
    # a one-sample delay at 1 ms bounds the speed crossover well below Nyquist (3142 rad/s)
    assert 50 < d.speed.verdict_discrete.crossover_frequency_rad_s < 500
    assert d.position.gains["k_p"] < d.speed.verdict_discrete.crossover_frequency_rad_s


def test_discrete_loop_loses_phase_to_the_sample_delay():
    """At crossover w_c the discrete loop lags the continuous one by about 2 T w_c (ZOH half a
    period, the backward-difference speed half a period, one period of computation delay)."""
    g = PIGains(13500.0, 5.0e5)
    res = evaluate_speed(EMPS, g, SPEC)
    wc = res.verdict_continuous.crossover_frequency_rad_s
    lag = res.verdict_continuous.phase_margin_deg - res.verdict_discrete.phase_margin_deg
    assert lag == pytest.approx(math.degrees(2 * 1e-3 * wc), rel=0.1)


def test_emps_firmware_cascade_verdict():
    """The EMPS controller ν = kp·kv·(q_ref − q) − kv·q̇ as speed P (kv·gtau N·s/m) and
    position P (kp 1/s): stable, with a position margin near 35° at 1 ms."""
    d = design_rigid(EMPS, SPEC, speed_gains={"k": 243.45 * 35.15065188248547, "i": 0.0},
                     k_p=160.18)
    assert d.speed.verdict_discrete.stable and d.position.verdict_discrete.stable
    # speed P on 1/(Js+F): crossover sqrt(k² − F²)/J, PM 90° + atan(...) closed form
    k = 243.45 * 35.15065188248547
    wc = math.sqrt(k**2 - 203.5034**2) / 95.1089
    assert d.speed.verdict_continuous.crossover_frequency_rad_s == pytest.approx(wc, rel=1e-8)
    assert 30 < d.position.verdict_discrete.phase_margin_deg < 40
    assert not d.position.passed  # below the 60° target: the check says so


def test_bad_axis_and_spec_are_rejected():
    with pytest.raises(DataError, match="inertia"):
        RigidAxis(inertia=0.0)
    with pytest.raises(DataError, match="sample time"):
        RigidSpec(sample_time_s=0.0)
    with pytest.raises(DataError, match="phase_margin"):
        RigidSpec(sample_time_s=1e-3, speed_phase_margin_deg=95.0)


def test_open_loops_have_the_plant_order():
    Lc, Ld = speed_loops(EMPS, PIGains(1.0, 1.0), SPEC)
    assert Lc.nstates == 2 and Ld.dt == pytest.approx(1e-3)
