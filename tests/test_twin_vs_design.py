"""The drive twin against the design stage's speed-loop verdict (Section 5.3.1, Table 5.8).

The design stage (:mod:`design.drive.plant`, :func:`design.drive.loops.evaluate_speed`) reads the
speed PI of eq. (5.10) as outputting the duty cycle u in [-1, 1] (24 V through the motor's R-L,
back-EMF k_e = k_t, motor friction cancelled by the feed-forward S_v,ff). The twin runs that
reading with
``Cascade(speed_output="duty")``. The step is the 30 rad/s of Fig. 5.12 (the initial-value check
of Section 5.3.1); Table 5.8's speed gains k_ω = 0.00312, i_ω = 0.312 are the Cascade defaults.

Modelling differences between the two (what the tolerances below are for):

* computation delay: the design's discrete loop has ``SpeedSpec.delay_samples = 1`` (z^-1
  between PI and plant), the twin has none (docs/drive_model.md, "The discrete cascade"). The
  delay costs ≈ 12° of phase margin (67° -> 55°), so the design's verdict predicts *more*
  overshoot (12.4 %) and a longer settling time (16 ms) than the twin shows (1.5 %, 9 ms). The
  design loop with ``delay_samples = 0`` is the like-for-like model of the twin: both are the
  exact ZOH of the same two-mass drive with electrics, a backward-Euler PI and the
  backward-difference speed estimate, and agree to 1e-12 with friction removed.
* friction: the twin's plant has Table 5.7's Coulomb + viscous friction (F_vs = 4.3e-3) and the
  feed-forward uses the Table 5.6 fit (F_vs = 3.65e-3) evaluated at the lagging estimate ω̂, so
  S_v,ff cancels the friction only approximately; the design's plant has none.
* quantisation: off here (``Sensors(encoder_bits=0)``) for the step metrics: at 1 ms one 12-bit
  encoder count is a speed quantum of 2π/4096/1e-3 = 1.53 rad/s = 5.1 % of the step, larger
  than the 5 % settling band, so the settling time of a quantised estimate is not defined.
  The steady-duty check is also run with 12 bits (averaged).
"""

from __future__ import annotations

import dataclasses
import json
import math

import control as ct
import numpy as np
import pytest

from design.drive.loops import evaluate_speed, speed_loops
from design.drive.plant import PIGains, speed_plant
from design.drive.specs import SpeedSpec
from sysid.errors import ProjectError
from sysid.firmware import Cascade
from sysid.friction_models import CoulombViscousFriction
from sysid.models import DriveModel
from sysid.simulate import Sensors, simulate_cascade

OMEGA_STEP = 30.0           # rad/s, Fig. 5.12 / SpeedSpec.speed_step_rad_s
T_STEP = 0.010              # s: the reference steps at sample k0 = 10 (the twin starts at rest)
K0 = 10
DT = 1e-3                   # Table 5.8 speed-loop period
GAINS = PIGains(0.00312, 0.312)   # Table 5.8
EXACT = Sensors(encoder_bits=0)


@pytest.fixture(scope="module")
def model() -> DriveModel:
    return DriveModel.thesis()


def _step_twin(model: DriveModel, *, cascade: Cascade, sensors: Sensors = EXACT,
               duration: float = 0.3):
    return simulate_cascade(model, duration=duration, cascade=cascade, sensors=sensors,
                            omega_ref=lambda t: OMEGA_STEP * (np.asarray(t) >= T_STEP - 1e-12))


def _metrics(y: np.ndarray, target: float, band: float = 0.05) -> tuple[float, float]:
    """Overshoot and settling time of a sampled step response starting at its step instant,
    with the conventions of :func:`design.drive.stepmetrics.step_metrics` for discrete systems
    (settling time = the sample after the last one outside the band)."""
    yn = y / target
    outside = np.flatnonzero(np.abs(yn - 1.0) > band)
    ts = 0.0 if outside.size == 0 else (outside[-1] + 1) * DT
    return max(0.0, float(yn.max()) - 1.0), float(ts)


@pytest.fixture(scope="module")
def design(model):
    """The design stage's verdicts: as shipped (one-sample delay) and without the delay."""
    with_delay = evaluate_speed(model, GAINS, spec=SpeedSpec(delay_samples=1), with_report=False)
    no_delay = evaluate_speed(model, GAINS, spec=SpeedSpec(delay_samples=0), with_report=False)
    return with_delay, no_delay


# ---------------------------------------------------------------------------------------------
# the new option itself
# ---------------------------------------------------------------------------------------------

def test_speed_output_default_and_validation():
    assert Cascade().speed_output == "torque"
    d = Cascade(speed_output="duty").to_dict()
    assert d["speed_output"] == "duty"
    json.dumps(d)
    with pytest.raises(ProjectError, match="speed_output"):
        Cascade(speed_output="current")
    with pytest.raises(ProjectError, match="speed_output"):
        Cascade(speed_output=1.0)


def test_duty_output_refuses_ideal_current_loop(model):
    with pytest.raises(ProjectError, match="actuation='duty'"):
        simulate_cascade(model, duration=0.01, omega_ref=1.0, actuation="torque",
                         cascade=Cascade(speed_output="duty"))


def test_duty_output_implies_electrics(model):
    res = simulate_cascade(model, duration=0.02, omega_ref=10.0,
                           cascade=Cascade(speed_output="duty"), sensors=EXACT)
    assert res.actuation == "duty"
    assert "u" in res.available
    # explicit actuation="duty" is the same run
    res2 = simulate_cascade(model, duration=0.02, omega_ref=10.0, actuation="duty",
                            cascade=Cascade(speed_output="duty"), sensors=EXACT)
    np.testing.assert_array_equal(res.u, res2.u)


def test_anti_windup_at_full_duty(model):
    """A 600 rad/s step saturates the duty at exactly 1 (no sample above) for ≈ 9 ms; with
    clamping anti-windup the speed then reaches 600 rad/s without overshoot (checked once by
    hand: the same PI without anti-windup winds up during the saturation and peaks at
    661 rad/s, 10 % over)."""
    res = simulate_cascade(model, duration=0.4, omega_ref=600.0,
                           cascade=Cascade(speed_output="duty"), sensors=EXACT)
    assert res.u.max() == 1.0
    assert np.sum(res.u == 1.0) >= 5
    # 0.5 rad/s: the friction/feed-forward mismatch approach is monotone to well below this
    assert res.omega_m.max() < 600.0 + 0.5
    assert abs(res.omega_m[-1] - 600.0) < 0.5


# ---------------------------------------------------------------------------------------------
# twin vs design
# ---------------------------------------------------------------------------------------------

def test_twin_without_friction_is_the_design_loop_without_delay(model):
    """Structural identity: with the motor friction removed (and no feed-forward) the twin's
    speed loop and the design's discrete loop with ``delay_samples = 0`` are the same exact ZOH
    model, so ω̂_M agrees to rounding (1e-9 rad/s against a 30 rad/s step). The design's
    shipped loop (one-sample delay) lags by one sample: it differs by several rad/s."""
    m0 = dataclasses.replace(model, friction=CoulombViscousFriction(F_vd=0.0, F_vs=0.0))
    res = simulate_cascade(m0, duration=0.1, omega_ref=OMEGA_STEP, sensors=EXACT,
                           cascade=Cascade(speed_output="duty", friction_ff=None))
    n = res.t.size
    out = {}
    for d in (0, 1):
        _, Ld = speed_loops(model, GAINS, spec=SpeedSpec(delay_samples=d))
        T = ct.feedback(Ld, 1)
        out[d] = OMEGA_STEP * np.squeeze(ct.step_response(T, T=np.arange(n) * DT).outputs)
    assert np.max(np.abs(out[0] - res.omega_m)) < 1e-9
    assert np.max(np.abs(out[1] - res.omega_m)) > 1.0


def test_speed_step_metrics_against_design(model, design):
    """Fig. 5.12 step, thesis plant with friction, Table 5.6 feed-forward, no quantisation.

    Numbers (design: discrete verdict of evaluate_speed): overshoot 1.38 % (no delay) /
    12.35 % (one-sample delay), 5 % settling 9 ms / 16 ms; twin 1.54 %, 9 ms.
    """
    with_delay, no_delay = design
    res = _step_twin(model, cascade=Cascade(speed_output="duty"))
    ov, ts = _metrics(res.omega_m[K0:], OMEGA_STEP)
    vd0, vd1 = no_delay.verdict_discrete.step, with_delay.verdict_discrete.step
    # like-for-like (no computation delay): the residual is the friction the feed-forward does
    # not cancel (ΔF_vs = 0.65e-3 N·m, plus no Coulomb feed-forward at the first sample where
    # ω̂ = 0), which moves the overshoot by ≈ 0.2 percentage points; 1 point allowed.
    assert abs(ov - vd0.overshoot) < 0.01
    # settling on the 1 ms grid: within one sample
    assert abs(ts - vd0.settling_time_s) <= DT + 1e-12
    # the shipped design verdict (one-sample delay) is conservative for the delay-free twin:
    # more overshoot and slower settling; the whole gap is the delay (previous test).
    assert vd1.overshoot > ov + 0.05
    assert vd1.settling_time_s > ts
    # ... and both pass the Section 5.3.1 specs (≤ 20 %, ≤ 100 ms): the same verdict
    spec = SpeedSpec()
    assert ov <= spec.overshoot_max and ts <= spec.settling_time_max_s
    assert vd1.overshoot <= spec.overshoot_max and vd1.settling_time_s <= spec.settling_time_max_s


def test_control_signal_at_start(model, design):
    """Initial-value check of Section 5.3.1: the design uses the continuous ``k_ω ω_step`` =
    0.0936 duty. The discrete backward-Euler PI (twin and design alike) has the direct gain
    ``k + i T``, so the first duty is ``(k + i T) ω_step`` = 0.10296 exactly (no friction
    feed-forward yet: ω̂ = 0 at the step), 10 % (= i T/k) above the continuous value."""
    with_delay, _ = design
    res = _step_twin(model, cascade=Cascade(speed_output="duty"))
    u0 = res.u[K0]
    assert res.u[K0 - 1] == 0.0
    assert u0 == pytest.approx((GAINS.k + GAINS.i * DT) * OMEGA_STEP, rel=1e-12)
    check = next(c for c in with_delay.specs if c.name == "control_signal_initial")
    assert check.achieved == pytest.approx(GAINS.k * OMEGA_STEP, rel=1e-12)
    assert u0 / check.achieved == pytest.approx(1.0 + GAINS.i * DT / GAINS.k, rel=1e-12)
    # the largest duty of the step stays within the actuator limit the check protects
    assert res.u.max() < 0.2


@pytest.mark.parametrize("ff, bits, rel", [
    # feed-forward = plant friction: the PI supplies exactly ω/G_ω(0); 0.1 % numerical slack
    ("plant", 0, 1e-3),
    # Table 5.6 feed-forward: the PI also supplies R ΔF_vs/(k_t V) = 5.7e-4 duty, 1.4 % of
    # ω/G_ω(0) = 0.0413; 2 % allowed
    ("table_5_6", 0, 0.02),
    # 12-bit encoders: the estimate dithers by one quantum (1.53 rad/s) around 30 rad/s, the
    # averaged duty still within 3 %
    ("table_5_6", 12, 0.03),
])
def test_steady_duty_is_final_value_theorem(model, ff, bits, rel):
    """Final-value check of Section 5.3.1: in steady state at ω the PI's duty (the total duty
    minus the feed-forward's R S_v,ff/(k_t V)) equals ω/G_ω(0) of the friction-compensated
    design plant, G_ω(0) = 727.2 rad/s per duty (V/k_e less the load damping). The total duty
    adds the plant friction's R τ_f(ω)/(k_t V)."""
    g0 = float(np.real(ct.dcgain(speed_plant(model))))
    assert g0 == pytest.approx(727.23, rel=1e-4)
    casc = Cascade(speed_output="duty",
                   friction_ff=model.friction if ff == "plant" else Cascade().friction_ff)
    res = _step_twin(model, cascade=casc, sensors=Sensors(encoder_bits=bits), duration=0.5)
    tail = slice(-200, None)  # last 0.2 s: settled (the loop settles in ≈ 10 ms)
    mot = model.motor
    scale = mot.R / (mot.k_t * mot.V_supply)
    u_ff = scale * np.asarray(casc.friction_ff.torque(res.omega_m[tail]))
    u_pi = float(np.mean(res.u[tail] - u_ff))
    assert u_pi == pytest.approx(OMEGA_STEP / g0, rel=rel)
    if bits == 0:
        u_total = OMEGA_STEP / g0 + scale * float(model.friction.torque(OMEGA_STEP))
        assert float(np.mean(res.u[tail])) == pytest.approx(u_total, rel=1e-3)
        assert math.isclose(float(np.mean(res.omega_m[tail])), OMEGA_STEP, rel_tol=1e-6)
