"""``[design.position] filters`` (issue 21): the PD's firmware filters on its output, in the
continuous cascade (their prototypes) and in the sampled one (their sections at the position
rate). Checked against independent truth: the continuous closed loop's eigenvalues from a
``control.interconnect`` of the open cascade, the filter and the static PD; the sampled
cascade's monodromy with the PD open (the filter's poles raised to the ticks per
hyper-period) and the exported C (its own DF2T biquad) closed in the check's model against the
verified sampled step; no filters leave the verdicts and the spec's JSON as before."""

import control as ct
import numpy as np
import pytest

from design.drive.filters import filter_system, lowpass, notch
from design.drive.multirate import sampled_cascade
from design.drive.plant import (
    DEFAULT_OPTIONS,
    PDGains,
    PIGains,
    _cascade_parts,
    _connect,
    outer_closed_loop,
)
from design.drive.position import evaluate_position
from design.drive.specs import PositionSpec
from sysid.models import DriveModel

SPEED, TORQUE = PIGains(0.00312, 0.312), PIGains(10.0, 300.0)   # Table 5.8
TP = 6e-3


@pytest.fixture(scope="module")
def model():
    return DriveModel.thesis()


def _interconnected_poles(model, pd: PDGains, filters) -> np.ndarray:
    """The closed loop's poles by control.interconnect: open cascade (input tau_des),
    the filters' continuous prototypes u -> tau_des, u = -(k_p theta_l + d_p omega_l)."""
    return np.linalg.eigvals(_interconnected(model, pd, filters).A)


def _interconnected(model, pd: PDGains, filters) -> ct.StateSpace:
    """That loop from tau_l to (theta_l, tau_des), tau_des after the filters."""
    outs = ("omega_m", "tau_s", "theta_l", "omega_l")
    parts = _cascade_parts(model, SPEED, TORQUE, "free", DEFAULT_OPTIONS, outs)
    W = _connect(parts, ["tau_des", "tau_l"], ["theta_l", "omega_l"], "W_open")
    F = filter_system(filters)
    Fs = ct.ss(F.A, F.B, F.C, F.D, inputs=["u"], outputs=["tau_des"], name="F")
    law = ct.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)),
                [[-pd.k_p, -pd.d_p]], inputs=["theta_l", "omega_l"], outputs=["u"], name="PD")
    return ct.interconnect([W, Fs, law], inplist=["tau_l"], outlist=["theta_l", "tau_des"])


@pytest.mark.parametrize("filt", [
    notch(15.0, depth_db=20.0, width_hz=10.0, sample_time_s=TP),
    lowpass(8.0, order=2, sample_time_s=TP),
])
def test_continuous_poles_are_the_interconnected_filtered_loops(model, filt):
    pd = PDGains(150.0, 2.0)
    W = outer_closed_loop(model, SPEED, TORQUE, pd, position_filters=(filt,))
    W0 = outer_closed_loop(model, SPEED, TORQUE, pd)
    ours = np.linalg.eigvals(W.A)
    ref = _interconnected_poles(model, pd, (filt,))
    assert W.nstates == W0.nstates + len(filt.sections) * 2 == ref.size
    # every pole matched to 1e-7 of its modulus (eigenvalues of two realizations)
    for p in ref:
        assert np.min(np.abs(ours - p)) <= 1e-7 * max(1.0, abs(p))
    # the outputs too: tau_l -> theta_l and tau_l -> tau_des (after the filter), 1e-6 relative
    from design.drive.responses import freqresp

    w = np.logspace(0, 3, 7)
    ref_sys = _interconnected(model, pd, (filt,))
    for j, name in enumerate(("theta_l", "tau_des")):    # the interconnect's outlist order
        a = freqresp(W[W.output_labels.index(name), W.input_labels.index("tau_l")], w)
        b = freqresp(ref_sys[j, 0], w)
        assert np.max(np.abs(a - b) / np.abs(b)) <= 1e-6, name


def test_sampled_filter_states_run_at_the_position_rate(model):
    """With the PD's gains zero the filter sees no input: the monodromy over the 12 ms
    hyper-period (two 6 ms position ticks) has the filter-free cascade's eigenvalues and the
    filter's discrete poles squared (its states advance at the position ticks only)."""
    filt = notch(15.0, depth_db=20.0, width_hz=10.0, sample_time_s=TP)
    zero = PDGains(0.0, 0.0)
    c = sampled_cascade(model, SPEED, TORQUE, zero, position_filters=(filt,))
    c0 = sampled_cascade(model, SPEED, TORQUE, zero)
    poles_f = np.roots(filt.sections[0].a)
    expected = np.concatenate([c0.eigenvalues, poles_f ** (c.period_s / TP)])
    assert c.eigenvalues.size == expected.size
    for p in expected:
        assert np.min(np.abs(c.eigenvalues - p)) <= 1e-9


def test_a_lowpass_in_the_position_loop_changes_the_verdicts_alike(model):
    """A 2 Hz low-pass (order 2) under a stiff PD: the filtered loop is unstable, continuous
    (the interconnected loop's poles say so) and sampled, while without it both are stable;
    a notch's DC gain is 1, so a stable filtered loop still settles at the reference."""
    pd = PDGains(150.0, 2.0)
    slow = (lowpass(2.0, order=2, sample_time_s=TP),)
    assert np.max(_interconnected_poles(model, pd, slow).real) > 0
    assert np.max(np.linalg.eigvals(outer_closed_loop(
        model, SPEED, TORQUE, pd, position_filters=slow).A).real) > 0
    assert not sampled_cascade(model, SPEED, TORQUE, pd, position_filters=slow).stable
    assert sampled_cascade(model, SPEED, TORQUE, pd).stable
    spec = PositionSpec(k_p_range=(1.0, 200.0), d_p_range=(0.1, 3.0), filters=slow)
    r = evaluate_position(model, SPEED, TORQUE, spec=spec, gains=pd, n=2)
    verdicts = {s.name: s.passed for s in r.specs}
    assert not verdicts["stable (continuous)"] and not verdicts["stable (discrete)"]
    pd2 = PDGains(10.0, 0.5)
    c = sampled_cascade(model, SPEED, TORQUE, pd2, position_filters=(
        notch(15.0, depth_db=20.0, width_hz=10.0, sample_time_s=TP),))
    assert c.stable and c.position_step(6000)[-1] == pytest.approx(1.0, abs=0.02)


def test_no_filters_leave_the_position_verdicts_as_before(model):
    spec = PositionSpec(k_p_range=(0.001, 200.0), d_p_range=(0.001, 3.0))
    r = evaluate_position(model, SPEED, TORQUE, spec=spec, gains=PDGains(10.0, 0.5), n=3)
    c = sampled_cascade(model, SPEED, TORQUE, PDGains(10.0, 0.5))
    assert {s.name: s.note for s in r.specs}["stable (discrete)"].startswith(
        f"spectral radius {c.spectral_radius:.9g}")
    assert "filters" not in spec.to_dict()


def test_the_impedance_sees_the_position_filters(model):
    """Z_L = -T_L/(s Θ_L) of the PD loop with a low-pass on its output: the denominator grows
    by the filter's order and |Z| changes at the filter's frequency; without it Z is as
    before."""
    from design.drive.plant import closed_loop_impedance
    from design.drive.responses import freqresp

    pd = PDGains(100.0, 1.0)
    lp = (lowpass(5.0, order=2, sample_time_s=TP),)
    Z0 = closed_loop_impedance(model, SPEED, TORQUE, pd)
    Z = closed_loop_impedance(model, SPEED, TORQUE, pd, position_filters=lp)
    assert len(np.trim_zeros(Z.num[0][0], "f")) == len(np.trim_zeros(Z0.num[0][0], "f")) + 2
    w = np.array([2 * np.pi * 5.0])
    assert abs(freqresp(Z, w)[0]) != pytest.approx(abs(freqresp(Z0, w)[0]), rel=0.05)
    Zs = closed_loop_impedance(model, SPEED, TORQUE, pd, position_filters=())
    assert np.array_equal(Zs.num[0][0], Z0.num[0][0])


def test_the_export_runs_the_position_filters_the_verdict_models(tmp_path):
    """jointlab export with a position notch: the C's position biquad is the project's
    section, and the C cascade closed in the check's model equals the verified sampled
    cascade with the notch (design.firmware_c.closedloop.verified_position_step) to float32
    round-off -- the C runs its own DF2T code, so this is the sampled cascade's filter states
    checked by an independent implementation; without the notch the verified step differs by
    far more."""
    import shutil

    if shutil.which("gcc") is None:
        pytest.skip("needs gcc")
    from export_helpers import VERIFIED, build, closed_loops, project_text, write_project

    from design.firmware_c.closedloop import FLOAT32_BOUND, verified_position_step
    from jointlab import pipeline
    from jointlab.design_model import drive_model_for_design
    from jointlab.design_steps import loop_specs
    from jointlab.export_steps import firmware_spec

    text = project_text().replace(
        "sample_time_s = 0.006\n", "sample_time_s = 0.006\nfilters = [{ type = \"notch\", "
        "f_hz = 15, depth_db = 20, width_hz = 10 }]\n", 1)
    project = pipeline.load(write_project(tmp_path, text))
    spec, _ = firmware_spec(project, None, numeric="float32")
    s, t, p = loop_specs(project)
    assert spec.position_filters == p.filters[0].sections
    lib, _ = build(spec, tmp_path / "out")
    c = closed_loops(project, spec, lib, tmp_path / "cm")[VERIFIED["position"]]
    assert c.passed and c.relative_error <= FLOAT32_BOUND, c.relative_error
    model, _ = drive_model_for_design(project, None)
    with_f, _ = verified_position_step(model, spec, s, t, 300, p)
    without, _ = verified_position_step(model, spec, s, t, 300)
    assert np.max(np.abs(with_f - without)) > 100 * FLOAT32_BOUND * np.max(np.abs(with_f))

