"""issue 24, fixed point with firmware filters (q31, q15): each biquad runs in DF2T with its own
coefficient formats (|a1| up to 2: one integer bit more, Q1.30 in q31) and its output and states
scaled from the l1 norms of the filter cascade times its input's range (the clipped PI output,
the PD's output): no store overflows on any case, and the C equals the double reference within
the bound derived in docs/firmware.md ("Fixed point with filters") sample by sample, on the
second test drive (300 Hz notch on the speed loop, 100 Hz low-pass on the torque loop), on the
encoder_resonance example's notched variant, and on a family of biquads with poles up to
0.999 from the unit circle."""

from __future__ import annotations

import dataclasses
import math
import shutil

import numpy as np
import pytest
import scipy.signal
from export_helpers import (
    REPO_NOTCHED,
    assert_edited_format_is_caught,
    build,
    controller,
    resonance_text,
    write_project,
)
from hypothesis import given, settings
from hypothesis import strategies as st

from design.drive.filters import Biquad
from design.firmware_c.closedloop import input_cases
from design.firmware_c.scaling import (
    FILTER_MARGIN,
    error_bound,
    scaling_for,
    section_norms,
)
from design.firmware_c.sil import RUNNERS, run_position
from jointlab import pipeline
from jointlab.design_model import drive_model_for_design
from jointlab.export_steps import firmware_spec

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")



def _project(folder, which: str):
    if which == "notched":
        shutil.copy(REPO_NOTCHED.parent / "speed_sweep.csv.gz", folder)
        return pipeline.load(write_project(folder, REPO_NOTCHED.read_text(encoding="utf-8")))
    return pipeline.load(write_project(folder, resonance_text()))


@pytest.fixture(scope="module", params=[
    ("stiff", "q31"), pytest.param(("stiff", "q15"), marks=pytest.mark.slow),
    ("notched", "q31"), pytest.param(("notched", "q15"), marks=pytest.mark.slow)],
    ids=lambda p: "-".join(p))
def setup(request, tmp_path_factory):
    which, numeric = request.param
    folder = tmp_path_factory.mktemp(f"{which}{numeric}")
    project = _project(folder, which)
    spec, _ = firmware_spec(project, None, numeric=numeric)
    model, _ = drive_model_for_design(project, None)
    scaling = scaling_for(spec, model)
    lib, gen = build(spec, folder / "out", scaling=scaling)
    return project, spec, scaling, lib, gen


@pytest.mark.parametrize("case", ["speed step", "speed multisine", "speed saturation",
                                  "speed wind-up", "torque step", "torque multisine",
                                  "torque wind-up", "position step", "position saturation"])
def test_within_the_derived_bound_sample_by_sample_and_no_overflow(setup, case):
    _, spec, scaling, lib, _ = setup
    loop, a, b = input_cases(spec)[case]
    ctrl = controller(lib, spec, scaling)
    c, ref = RUNNERS[loop](ctrl, a, b)
    bound = error_bound(scaling, loop, n=a.size, spec=spec)
    assert np.all(np.abs(c - ref) <= bound), (case, float(np.max(np.abs(c - ref))), bound)
    assert ctrl.overflows() == 0


def _impulse_l1(b, a, n=20000):
    x = np.zeros(n)
    x[0] = 1.0
    return float(np.sum(np.abs(scipy.signal.lfilter(b, a, x))))


def test_filter_ranges_are_l1_norms_times_the_input_range(setup):
    """The speed notch's output range is its l1 norm (scipy.signal.lfilter's impulse response,
    an independent sum) times the duty limit, with the stated margin; the |a1| of the notch
    (0.9 < |a1| < 2) gets a binary point that holds it, and the header lists every section's
    formats."""
    _, spec, scaling, _, gen = setup
    (bq,) = spec.speed_filters
    l1 = _impulse_l1(bq.b, bq.a)
    assert section_norms(bq).h == pytest.approx(l1, rel=1e-9)
    assert l1 > 1.0     # a notch passes DC at 1 and rings: its l1 exceeds its peak gain
    y = scaling.get("f_speed0_y")
    assert y.range == pytest.approx(FILTER_MARGIN * l1 * spec.speed_u_max, rel=1e-9)
    W = scaling.word_bits
    for name in ("b0", "b1", "b2", "a1", "a2"):
        c = scaling.get(f"c_f_speed0_{name}")
        assert c.range * 2.0 ** c.frac_bits < 2 ** (W - 1) <= 2 * c.range * 2.0 ** c.frac_bits
        assert f"#define JL_QF_C_F_SPEED0_{name.upper()} {c.frac_bits}" in gen.header
    for sig in ("y", "z1", "z2"):
        assert f"#define JL_QF_F_SPEED0_{sig.upper()} " in gen.header


def test_q31_bound_with_filters_means_something(setup):
    """q31 with the notch: the duty's bound over 600 samples stays below 1e-5 (observed about
    5e-8), the PD's below 1e-5 of its 8 N m."""
    _, spec, scaling, _, _ = setup
    if spec.numeric != "q31":
        pytest.skip("q15's bounds are what they are (docs/firmware.md)")
    assert error_bound(scaling, "speed", n=600, spec=spec) < 1e-5 * spec.speed_u_max
    assert error_bound(scaling, "position", n=300, spec=spec) < 1e-5 * spec.tau_des_max


def test_check_firmware_on_a_fixed_point_export_with_filters(setup, tmp_path):
    """The untouched q31/q15 export with filters passes check --firmware; an edited section
    format (JL_QF_F_SPEED0_Z1) is caught."""
    project, spec, scaling, _, _ = setup
    assert_edited_format_is_caught(project, spec, scaling, tmp_path, "f_speed0_z1", -1)


@pytest.fixture(scope="module")
def plain(tmp_path_factory):
    """The thesis project's q31 spec and drive (the position loop carries the test filters)."""
    folder = tmp_path_factory.mktemp("plain")
    project = pipeline.load(write_project(folder))
    spec, _ = firmware_spec(project, None, numeric="q31")
    model, _ = drive_model_for_design(project, None)
    return spec, model


def _position_filter_run(spec, model, sections, folder, numeric="q31"):
    """The position loop with k_p = 1, d_p = 0 and theta_l = 0: its output is the filter
    cascade of theta_ref (a multisine within the one-turn range), C against the reference."""
    sp = dataclasses.replace(spec, numeric=numeric, position_k_p=1.0, position_d_p=0.0,
                             tau_des_max=1e6, position_filters=tuple(sections))
    scaling = scaling_for(sp, model)
    lib, _ = build(sp, folder, scaling=scaling)
    rng = np.random.default_rng(7)
    x = 2.0 * np.clip(rng.standard_normal(400), -3, 3) / 3   # |theta_ref| <= 2 rad
    ctrl = controller(lib, sp, scaling)
    c, ref = run_position(ctrl, x, np.zeros_like(x))
    return (c, ref, error_bound(scaling, "position", n=x.size, spec=sp), ctrl.overflows(),
            scaling.get("v_position").range)


def test_a_low_pass_with_a1_near_minus_2(plain, tmp_path):
    """A 2nd-order Butterworth at 1 Hz, 6 ms: a1 = -1.947 (the coefficient needs its integer
    bit), poles at |z| = 0.974; and a 4th-order one at 0.5 Hz in two sections (a1 = -1.965,
    -1.985; |z| up to 0.993). Within the bound sample by sample, no overflow."""
    spec, model = plain
    fs = 1.0 / spec.position_dt
    for sos in (scipy.signal.butter(2, 1.0, fs=fs, output="sos"),
                scipy.signal.butter(4, 0.5, fs=fs, output="sos")):
        bqs = [Biquad(b=tuple(s[:3]), a=tuple(s[3:])) for s in sos]
        assert min(bq.a[1] for bq in bqs) < -1.9
        c, ref, bound, ovf, R = _position_filter_run(spec, model, bqs,
                                                     tmp_path / f"lp{len(bqs)}")
        assert np.all(np.abs(c - ref) <= bound) and ovf == 0
        # the state roundings pass the sections' l1 gains (~1/(1 - |z|)^2): the bound is
        # worst case, still below 1e-4 of the filter input's range (4 pi rad x k_p)
        assert bound < 1e-4 * R


@pytest.mark.slow
@settings(max_examples=6, deadline=None, derandomize=True)
@given(f=st.floats(0.5, 70.0), zeta=st.floats(0.01, 0.7), kind=st.sampled_from(
    ["lowpass", "notch", "resonant"]))
def test_a_family_of_biquads_within_the_bound(plain, tmp_path_factory, f, zeta, kind):
    """Biquads with poles at f (Hz) and damping zeta at 6 ms (|z| up to 0.9996): low-pass,
    notch and a resonant section (DC gain 1, a peak of 1/(2 zeta)). The C within the derived
    bound sample by sample, no overflow, and (poles within |z| <= 0.995) the bound below 1e-3
    of the input's range in q31."""
    spec, model = plain
    T = spec.position_dt
    w = 2 * math.pi * f
    num = {"lowpass": [w * w], "notch": [1.0, 0.0, w * w], "resonant": [w * w]}[kind]
    den = [1.0, 2 * zeta * w, w * w] if kind != "notch" else [1.0, 2 * max(zeta, 0.05) * w,
                                                                 w * w]
    b, a = scipy.signal.bilinear(num, den, fs=1.0 / T)
    if kind == "resonant":
        b = b * (np.sum(a) / np.sum(b))
    bq = Biquad(b=tuple(float(v) for v in b), a=tuple(float(v / a[0]) for v in a))
    bq = Biquad(b=tuple(v / a[0] for v in bq.b), a=(1.0,) + bq.a[1:])
    c, ref, bound, ovf, R = _position_filter_run(spec, model, [bq],
                                                 tmp_path_factory.mktemp("fam"))
    assert np.all(np.abs(c - ref) <= bound) and ovf == 0
    # how much it means depends on the poles: a state rounding passes the section's l1 gain,
    # some 1/(1 - |z|)^2 (1.2e-3 of the input's range at |z| = 0.9988; docs/firmware.md)
    assert bound < 1e-3 * R or max(abs(np.roots(bq.a))) > 0.995
