"""issue 24: the fixed-point exports (q31, q15). Every signal's binary point holds its range
(chosen from the limits, the twin's worst-case steps and the ECM's l1 norms), no store
overflows on any case, and C equals the double reference within the error bound derived from
the scaling (docs/firmware.md, "Fixed point"); in closed loop the C equals the Python reference
in the twin and, in the check's model, the verified loops."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from export_helpers import (
    TWIN,
    VERIFIED,
    assert_edited_format_is_caught,
    build,
    closed_loops,
    controller,
    write_project,
)
from hypothesis import given, settings
from hypothesis import strategies as st

from design.firmware_c.closedloop import closed_loop_bound, input_cases
from design.firmware_c.scaling import WORD_BITS, error_bound, frac_bits, scaling_for
from design.firmware_c.sil import RUNNERS
from jointlab import pipeline
from jointlab.design_model import drive_model_for_design
from jointlab.export_steps import firmware_spec

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")

CASES = ["speed step", "speed multisine", "speed saturation", "speed wind-up", "torque step",
         "torque multisine", "torque wind-up", "position step", "position saturation"]


@pytest.fixture(scope="module", params=["q31", "q15"])
def setup(request, tmp_path_factory):
    folder = tmp_path_factory.mktemp(request.param)
    project = pipeline.load(write_project(folder))
    spec, _ = firmware_spec(project, None, numeric=request.param)
    model, _ = drive_model_for_design(project, None)
    scaling = scaling_for(spec, model)
    lib, gen = build(spec, folder / "out", scaling=scaling)
    return project, spec, scaling, lib, gen, model


@settings(max_examples=60, deadline=None)
@given(m=st.floats(1e-6, 1e6, allow_nan=False), w=st.sampled_from([16, 32]))
def test_binary_point_holds_the_range(m, w):
    """|x| <= m fits the word: m 2^f < 2^(W-1), and one bit less would not hold it."""
    f = frac_bits(m, w)
    assert m * 2.0 ** f < 2 ** (w - 1)
    assert m * 2.0 ** (f + 1) >= 2 ** (w - 1)


def test_scaling_table_is_in_the_header(setup):
    _, spec, scaling, _, gen, _ = setup
    assert f"Fixed point {spec.numeric}" in gen.header
    W = WORD_BITS[spec.numeric]
    for s in scaling.signals:
        assert f"#define JL_QF_{s.name.upper()} {s.frac_bits}" in gen.header
        assert s.range * 2.0 ** s.frac_bits < 2 ** (W - 1)
    # the limits are ranges by construction: u in [-1, 1], omega_ref within 700 rad/s
    assert scaling.get("u").range == spec.speed_u_max
    assert scaling.get("omega_ref").range == spec.omega_ref_max
    assert scaling.get("i_speed").range > spec.speed_u_max   # + the feed-forward's range


@pytest.mark.parametrize("case", CASES)
def test_c_within_the_derived_bound_and_no_overflow(setup, case):
    _, spec, scaling, lib, _, _ = setup
    loop, a, b = input_cases(spec)[case]
    ctrl = controller(lib, spec, scaling)
    c, ref = RUNNERS[loop](ctrl, a, b)
    err = float(np.max(np.abs(c - ref)))
    assert err <= error_bound(scaling, loop, n=a.size, spec=spec), (case, err)
    assert ctrl.overflows() == 0


def test_q31_bound_is_tight_enough_to_mean_something(setup):
    """q31: the derived bound is below 1e-5 of the speed loop's and the PD's output range
    (duty 1, 8 N m) over 600 samples, and below 1e-3 of the torque loop's 700 rad/s: the
    ECM's slow pole (0.128 rad/s, |z| = 0.99949 at 4 ms) lets a state rounding build up over
    ~2000 ticks (its l1 gain to tau_hat is 1.4e5), and the torque PI integrates that."""
    _, spec, scaling, _, _, _ = setup
    if spec.numeric != "q31":
        pytest.skip("q15's bound is what it is (docs/firmware.md)")
    assert error_bound(scaling, "speed", n=600, spec=spec) < 1e-5 * spec.speed_u_max
    assert error_bound(scaling, "torque", n=600, spec=spec) < 1e-3 * spec.omega_ref_max
    assert error_bound(scaling, "position", n=600, spec=spec) < 1e-5 * spec.tau_des_max


@pytest.fixture(scope="module")
def loops(setup, tmp_path_factory):
    project, spec, scaling, lib, _, _ = setup
    return closed_loops(project, spec, lib, tmp_path_factory.mktemp("cm"), scaling)


@pytest.mark.slow
@pytest.mark.parametrize("loop", ["speed", "torque", "position"])
def test_closed_loops_like_for_like(setup, loops, loop):
    """The fixed-point controllers closed around the twin equal the Python reference in the
    same twin, and in the check's model the verified loops, within closed_loop_bound (q31:
    1e-5, observed below 6e-7; q15: 5e-2, observed 1.5e-2 on the torque step); the speed and
    torque steps meet their specs there (q15's torque loop too, although its open-loop bound
    is what it is, docs/firmware.md)."""
    _, spec, _, _, _, _ = setup
    bound = closed_loop_bound(spec.numeric)
    for c in (loops[TWIN[loop]], loops[VERIFIED[loop]]):
        assert c.passed and c.relative_error <= bound, (c.name, c.relative_error)
    if spec.numeric == "q31":
        assert bound == 1e-5


def test_check_firmware_on_a_fixed_point_export(setup, tmp_path):
    """check --firmware recomputes the scaling from the project: the untouched q31/q15 export
    passes, an edited binary point (a JL_QF_* macro, not a spec constant) is caught by the
    comparison with what the generator writes."""
    project, spec, scaling, _, _, _ = setup
    assert_edited_format_is_caught(project, spec, scaling, tmp_path, "e_speed", 1)
