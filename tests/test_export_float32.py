"""issue 24: the float32 export compiles under gcc -std=c99 -Wall -Wextra -Werror -O2 and equals
the Python reference (sysid.firmware's DiscretePI and DiscreteECM, the PD of eq. 5.12) sample by
sample within 1e-5 of each sequence's peak; its DF2T biquads equal scipy.signal; closed around
the drive twin its speed step matches the verified discrete loop and meets the loop's specs."""

from __future__ import annotations

import dataclasses
import shutil

import numpy as np
import pytest
import scipy.signal
from export_helpers import TWIN, VERIFIED, build, closed_loops, controller, write_project

from design.drive.filters import Biquad
from design.firmware_c.closedloop import (
    FLOAT32_BOUND,
    POSITION_STEP_RAD,
    checks_model,
    input_cases,
    relative_error,
    twin_torque_step,
    verified_torque_step,
)
from design.firmware_c.reference import PositionReference, SpeedReference, TorqueReference
from design.firmware_c.sil import GCC_FLAGS, RUNNERS, run_position
from jointlab import pipeline
from jointlab.design_model import drive_model_for_design
from jointlab.design_steps import loop_specs
from jointlab.export_steps import firmware_spec

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc (.ci/run "
                                "installs it)")


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fw")
    project = pipeline.load(write_project(folder))
    spec, _ = firmware_spec(project, None, numeric="float32")
    lib, gen = build(spec, folder / "out")
    model, _ = drive_model_for_design(project, None)
    return project, spec, lib, gen, model


def test_flags_are_the_issue_s():
    assert GCC_FLAGS == ("-std=c99", "-Wall", "-Wextra", "-Werror", "-O2")


def test_constants_are_the_project_s_values(setup):
    _, spec, _, gen, _ = setup
    # Table 5.8's gains as the project writes them, the ECM of Table 5.2 (thesis values)
    for line in ("#define JL_SPEED_K 0.00312 ", "#define JL_SPEED_I 0.312 ",
                 "#define JL_TORQUE_K 10.0 ", "#define JL_TORQUE_I 300.0 ",
                 "#define JL_ECM_K1 217.89 ", "#define JL_SPEED_DT 0.001 ",
                 "#define JL_TORQUE_DT 0.004 ", "#define JL_POSITION_DT 0.006 "):
        assert line in gen.header
    assert "malloc" not in gen.source and "#include <math.h>" not in gen.source
    assert spec.speed_u_max == 1.0 and spec.omega_ref_max == 700.0


REFS = {"speed": SpeedReference, "torque": TorqueReference, "position": PositionReference}


@pytest.mark.parametrize("case", ["speed step", "speed multisine", "speed saturation",
                                  "speed wind-up", "torque step", "torque multisine",
                                  "torque wind-up", "position step", "position saturation"])
def test_c_equals_reference_sample_by_sample(setup, case):
    _, spec, lib, _, _ = setup
    loop, a, b = input_cases(spec)[case]
    ctrl = controller(lib, spec)
    c, ref = RUNNERS[loop](ctrl, a, b)
    _, rel = relative_error(c, ref)
    assert rel <= FLOAT32_BOUND, (case, rel)
    assert ctrl.overflows() == 0


@pytest.mark.parametrize("case", ["speed saturation", "speed wind-up", "torque wind-up",
                                  "position saturation"])
def test_limit_cases_hit_the_limit_and_count_alike(setup, case):
    """The saturation and wind-up sequences do reach the output limit, the C counts the same
    saturated ticks as the reference, and after the release both leave the limit."""
    _, spec, lib, _, _ = setup
    loop, a, b = input_cases(spec)[case]
    ctrl = controller(lib, spec)
    ref = REFS[loop](spec)
    step_c = getattr(ctrl, loop)
    out = np.array([step_c(float(x), float(y)) for x, y in zip(a, b, strict=True)])
    for x, y in zip(a, b, strict=True):
        ref.step(float(x), float(y))
    n_ref = ref.n_saturated if loop == "position" else ref.pi.n_saturated
    assert ctrl.saturations(loop) == n_ref > 10
    limit = {"speed": spec.speed_u_max, "torque": spec.omega_ref_max,
             "position": spec.tau_des_max}[loop]
    assert np.max(np.abs(out)) == pytest.approx(limit, rel=1e-7)
    if loop != "position":   # the clamped integral lets go on the first tick after release
        assert np.abs(out[a.size // 2]) < limit


def test_wind_up_is_clamped(setup):
    """Locked rotor under 100 rad/s: kp e = 0.312 and the integral grows by ki T e = 0.0312
    a tick; clamping holds it at the last value that kept u <= 1, 0.0312 floor(0.688/0.0312)
    = 0.6864 (unclamped it would reach 9.36 in the 300 ticks), so the reversed reference
    -50 rad/s gives at once u = -0.156 + 0.6864 - 0.0156 = 0.5148."""
    _, spec, lib, _, _ = setup
    _, a, b = input_cases(spec)["speed wind-up"]
    ctrl = controller(lib, spec)
    u = np.array([ctrl.speed(float(x), float(y)) for x, y in zip(a, b, strict=True)])
    n = a.size // 2
    assert u[n - 1] == pytest.approx(1.0)
    kp, kit = spec.speed_k, spec.speed_i * spec.speed_dt
    held = kit * 100.0 * np.floor((1.0 - kp * 100.0) / (kit * 100.0))
    assert held == pytest.approx(0.6864, rel=1e-12)
    assert u[n] == pytest.approx(kp * -50.0 + held + kit * -50.0, rel=1e-5)


def test_biquads_df2t_equal_scipy_lfilter(setup, tmp_path):
    """A notch (scipy.signal.iirnotch at 120 Hz, Q = 5) and a 4th-order Butterworth low-pass
    (two sections of scipy.signal.butter) on the position loop, with k_p = 1, d_p = 0 and
    theta_l = 0, make the C's output the filter cascade of theta_ref: it equals
    scipy.signal.sosfilt to 1e-5 of the peak, and the double reference to 1e-12."""
    _, spec, _, _, _ = setup
    fs = 1.0 / spec.position_dt
    b, a = scipy.signal.iirnotch(20.0, 5.0, fs=fs)
    sos = np.vstack([np.r_[b, a], scipy.signal.butter(4, 30.0, fs=fs, output="sos")])
    bqs = tuple(Biquad(b=tuple(s[:3]), a=tuple(s[3:])) for s in sos)
    sp = dataclasses.replace(spec, position_k_p=1.0, position_d_p=0.0, tau_des_max=1e6,
                             position_filters=bqs)
    lib, _ = build(sp, tmp_path)
    rng = np.random.default_rng(24)
    x = rng.standard_normal(500)
    c, ref = run_position(controller(lib, sp), x, np.zeros_like(x))
    want = scipy.signal.sosfilt(sos, x)
    assert relative_error(ref, want)[1] < 1e-12
    assert relative_error(c, want)[1] <= FLOAT32_BOUND
    assert relative_error(scipy.signal.lfilter(b, a, x), scipy.signal.sosfilt(sos[:1], x))[1] \
        < 1e-12


@pytest.fixture(scope="module")
def loops(setup, tmp_path_factory):
    project, spec, lib, _, _ = setup
    return closed_loops(project, spec, lib, tmp_path_factory.mktemp("cm"))


@pytest.mark.parametrize("loop", ["speed", "torque", "position"])
def test_closed_around_the_twin_c_equals_the_python_reference(loops, loop):
    """The C controllers closed around the drive twin (encoders unquantised, duty actuation,
    electrics, Coulomb friction and the export's feed-forward), each output applied one period
    of its loop later: the speed step, the clamped torque step and the free position step
    equal the same loops with the Python reference to 1e-5 of the peak."""
    c = loops[TWIN[loop]]
    assert c.passed and c.relative_error <= FLOAT32_BOUND, c.relative_error
    assert len(c.t) > 100


def test_in_the_check_s_model_the_c_steps_are_the_verified_loops(setup, loops):
    """In the check's model (friction compensated: the twin without motor friction, the C
    without feed-forward) the C's speed, torque and position steps equal the verified discrete
    loops' to 1e-5 and meet the specs as check reports them: Table 5.8's gains give the torque
    step's 53 % overshoot and 0.59 s; the position PD of Section 5.4.1 (k_p = 10, d_p = 0.1)
    overshoots by 80 % and its spec is the cascade's stability."""
    project, spec, _, _, model = setup
    sspec, tspec, _ = loop_specs(project)
    for loop in ("speed", "torque", "position"):
        c = loops[VERIFIED[loop]]
        assert c.passed and c.relative_error <= FLOAT32_BOUND, (loop, c.relative_error)
    sp, tq = loops[VERIFIED["speed"]], loops[VERIFIED["torque"]]
    assert sp.overshoot <= sspec.overshoot_max and sp.settling_time_s <= sspec.settling_time_max_s
    assert tq.overshoot == pytest.approx(0.534, abs=0.002)
    assert tq.settling_time_s == pytest.approx(0.588, abs=0.005)
    assert tq.settling_time_s <= tspec.settling_time_max_s
    pos = loops[VERIFIED["position"]]
    assert max(pos.c) / POSITION_STEP_RAD - 1 == pytest.approx(0.80, abs=0.01)


def test_the_check_s_model_twin_is_the_verified_loop(setup):
    """The like-for-like basis: the Python reference closed around the twin of the check's
    model (checks_model) is the verified discrete torque loop (python-control's step of
    torque_loops) to 1e-9 -- two implementations, the twin's exact ZOH simulation and the
    lifted state space."""
    project, spec, _, _, model = setup
    sspec, tspec, _ = loop_specs(project)
    m0, spec0 = checks_model(model, spec)
    sr, tr = SpeedReference(spec0), TorqueReference(spec0)
    t, th = twin_torque_step(m0, sr.step, lambda a, b: (tr.step(a, b), tr.tau_hat), spec=spec0,
                             tau_step=1.0, duration=1.0)
    assert relative_error(th, verified_torque_step(model, spec, sspec, tspec, t.size))[1] < 1e-9
