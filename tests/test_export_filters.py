"""issue 24 on a second project, another drive with firmware filters: a 300 Hz notch on the
speed PI's output and a 2nd-order 100 Hz Butterworth low-pass on the torque PI's (issue 21),
its designed gains (its check passes). The export carries the filters' sections with
their own values, the C equals the reference — which is the twin's own firmware
(sysid.firmware.CascadeFirmware: PI, then the DF2T sections, then the limit again) — sample by
sample, and check --firmware catches an edited filter coefficient (the fixed-point exports with
filters: tests/test_export_fixed_filters.py)."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from export_helpers import (
    TWIN,
    VERIFIED,
    build,
    closed_loops,
    controller,
    resonance_text,
    write_project,
)

from design.firmware_c import ccode
from design.firmware_c.closedloop import (
    FLOAT32_BOUND,
    input_cases,
    relative_error,
    step_specs,
)
from design.firmware_c.reference import SpeedReference
from design.firmware_c.sil import run_speed, run_torque
from design.firmware_c.spec import digest
from jointlab import pipeline
from jointlab.design_model import drive_model_for_design
from jointlab.design_steps import checked_gains, loop_specs
from jointlab.export_steps import check_firmware, firmware_spec
from sysid.firmware import Cascade, CascadeFirmware
from sysid.friction_models import CoulombViscousFriction

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    folder = tmp_path_factory.mktemp("res")
    project = pipeline.load(write_project(folder, resonance_text()))
    spec, _ = firmware_spec(project, None, numeric="float32")
    lib, gen = build(spec, folder / "out")
    return project, spec, lib, gen, folder


def test_the_filters_sections_and_the_drive_are_exported(setup):
    project, spec, _, gen, _ = setup
    sspec, tspec, _ = loop_specs(project)
    model, _ = drive_model_for_design(project, None)
    speed, torque = checked_gains(project, model)
    assert (spec.speed_k, spec.speed_i, spec.torque_k, spec.torque_i) == (
        speed.k, speed.i, torque.k, torque.i)
    assert (spec.ecm_k1, spec.ecm_d2, spec.motor_R) == (260.0, 650.0, 0.6)
    assert "#define JL_ECM_K3 140.0 " in gen.header
    assert spec.speed_filters == tuple(sspec.filters[0].sections) and len(spec.speed_filters) == 1
    assert spec.torque_filters == tuple(tspec.filters[0].sections)
    assert len(spec.torque_filters) == 1     # order 2: one biquad
    assert "#define JL_SPEED_N_FILTERS 1 " in gen.header
    b1 = spec.speed_filters[0].b[1]
    assert f"#define JL_SPEED_F0_B1 {b1!r} " in gen.header


@pytest.mark.parametrize("case", ["speed step", "speed multisine", "speed saturation",
                                  "speed wind-up", "torque step", "torque multisine",
                                  "torque wind-up"])
def test_c_equals_reference_with_filters(setup, case):
    _, spec, lib, _, _ = setup
    loop, a, b = input_cases(spec)[case]
    run = run_speed if loop == "speed" else run_torque
    c, ref = run(controller(lib, spec), a, b)
    assert relative_error(c, ref)[1] <= FLOAT32_BOUND, case


def test_reference_is_the_twin_s_firmware(setup):
    """The speed reference with its notch equals the twin's CascadeFirmware (omega_ref mode,
    duty output, the same feed-forward) fed the same encoder angles, to rounding."""
    project, spec, _, _, _ = setup
    model, _ = drive_model_for_design(project, None)
    _, a, b = input_cases(spec)["speed multisine"]
    cascade = Cascade(k_omega=spec.speed_k, i_omega=spec.speed_i, dt_speed=spec.speed_dt,
                      speed_output="duty", omega_ref_max=spec.omega_ref_max,
                      friction_ff=CoulombViscousFriction(F_vd=spec.ff_pos_slope,
                                                         F_vs=spec.ff_pos_offset),
                      speed_filter=tuple((f.b, f.a) for f in spec.speed_filters))
    fw = CascadeFirmware(cascade, ecm=model.ecm, motor=model.motor, dt=spec.speed_dt,
                         mode="omega_ref", electrics=True, w_ref=a)
    theta = np.concatenate([[0.0], np.cumsum(b[1:])])
    twin = np.array([fw(k, k * spec.speed_dt, (theta[k], 0.0, 0.0, 0.0), None)[1]
                     for k in range(a.size)])
    ref = SpeedReference(spec)
    dth = np.concatenate([[0.0], np.diff(theta)])
    mine = np.array([ref.step(float(x), float(d)) for x, d in zip(a, dth, strict=True)])
    assert relative_error(mine, twin)[1] < 1e-9


def test_an_edited_filter_coefficient_is_caught(setup, tmp_path):
    project, spec, _, _, _ = setup
    gen = ccode.generate(spec, digest=digest(spec), verdict="PASS: all 23 specs passed",
                         passed=True, project=project.name)
    b1 = spec.speed_filters[0].b[1]
    folder = tmp_path / "fw"
    folder.mkdir()
    (folder / ccode.HEADER).write_text(gen.header.replace(
        f"#define JL_SPEED_F0_B1 {b1!r} ", f"#define JL_SPEED_F0_B1 {b1 * 1.01!r} "))
    (folder / ccode.SOURCE).write_text(gen.source)
    status = check_firmware(project, identified_path=None, folder=folder)
    assert not status.passed and "JL_SPEED_F0_B1" in status.summary
    # the untouched files pass
    (folder / ccode.HEADER).write_text(gen.header)
    assert check_firmware(project, identified_path=None, folder=folder).passed
    assert digest(spec) in gen.header


@pytest.fixture(scope="module")
def loops(setup, tmp_path_factory):
    project, spec, lib, _, _ = setup
    return closed_loops(project, spec, lib, tmp_path_factory.mktemp("cm"))


def test_closed_loops_with_the_filters_like_for_like(loops):
    """The C with its notch and low-pass closed around this drive's twin equals the Python
    reference in the same twin (speed, clamped torque, free position steps), and in the
    check's model the verified loops with both filters, to 1e-5; the specs pass there."""
    for loop in ("speed", "torque", "position"):
        for c in (loops[TWIN[loop]], loops[VERIFIED[loop]]):
            assert c.passed and c.relative_error <= FLOAT32_BOUND, (c.name, c.relative_error)


def test_the_twin_s_coulomb_friction_is_not_the_c_s(setup, loops):
    """Item 4 of the export's follow-up: this drive's clamped torque step settled in 0.72 s in
    the twin (spec 0.7 s) against the verified loop's 0.57 s. The Python reference in the same
    twin settles alike (0.716 s, the C within 2e-7 of it): at the clamped output the motor
    comes to rest, where the feed-forward (0 at omega_hat = 0) no longer cancels the Coulomb
    friction (F_vs = 0.005 N m) the check's friction-compensated model leaves out. So it is the
    twin's friction, not the C; the closed-loop verdict is judged on the check's model, where
    the C's step is the verified loop's (0.572 s) -- like for like."""
    project, spec, _, _, _ = setup
    _, tspec, _ = loop_specs(project)
    twin, checked = loops[TWIN["torque"]], loops[VERIFIED["torque"]]
    t = np.asarray(twin.t)
    _, ts_c = step_specs(t, twin.c, 1.0)
    _, ts_py = step_specs(t, twin.reference, 1.0)
    assert ts_c == ts_py == pytest.approx(0.716, abs=0.004)
    assert ts_c > tspec.settling_time_max_s
    _, ts_v = step_specs(np.asarray(checked.t), checked.reference, 1.0)
    assert checked.settling_time_s == ts_v == pytest.approx(0.572, abs=0.004)
    assert checked.passed
