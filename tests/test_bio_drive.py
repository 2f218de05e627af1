"""Section 5.4 on the drive twin: the bio-inspired net torque (eq. 5.13) as tau_des of the
discrete cascade (1/4/6 ms, 12-bit encoders), PD (eq. 5.12) for comparison, Figs. 5.16-5.22."""

import json

import pytest

from design.bio.controller import BioController
from design.bio.drive import BioDriveLaw, drive_experiments
from design.muscle.model import elbow
from sysid.firmware import Measurements


@pytest.fixture(scope="module")
def experiments():
    return drive_experiments()


def test_law_outputs_eq_5_13_and_feeds_gto():
    ctrl = BioController(elbow(), dt=6e-3, alpha_ref=-0.3, k_ref=3.0)
    law = BioDriveLaw(ctrl)
    m = Measurements(t=0.0, theta_m=0.0, omega_m=0.0, theta_s=0.0, theta_l=-0.35, omega_l=0.0,
                     tau_hat=-1.2)
    tau = law(0.0, m)
    s = law.samples[-1]
    assert tau == s.tau_net
    # the GTO signal is -tau_hat: the set point moves by +1.2 / K_des (eq. 4.3)
    assert s.delta_alpha == pytest.approx(1.2 / s.k_des)


@pytest.mark.slow  # every drive-twin claim, ~2.2 s CPU (issue 23)
def test_every_reproduced_claim_holds(experiments):
    for run in experiments.runs:
        for c in run.claims:
            assert c.holds, (run.figure, c.to_dict())
    for c in experiments.claims:
        assert c.holds, c.to_dict()


@pytest.mark.slow  # the adaptation run on the drive twin, ~2.4 s CPU (issue 23)
def test_adaptation_on_the_drive(experiments):
    """Figs. 5.21/5.22: the fast disturbance and the impulses raise the stiffness above the
    reference 3 N·m/rad by more than 50 %; PD with k_p = 100 keeps the lever within 0.05 rad
    under the slow 2 N·m load (Fig. 5.17); Fig. 5.16: k_p = 10 settles an order of magnitude
    worse than k_p = 100 (0.24 against 0.027 rad)."""
    runs = {r.figure: r for r in experiments.runs}
    assert runs["Fig. 5.21"].metrics["stiffness_mean"] > 1.5 * 3.0
    assert runs["Fig. 5.22"].metrics["stiffness_max"] > 1.5 * 3.0
    assert runs["Fig. 5.17"].metrics["max_deviation_kp_high_rad"] < 0.05
    m16 = runs["Fig. 5.16"].metrics
    assert m16["settled_error_kp_low_rad"] > 5 * m16["settled_error_kp_high_rad"]


def test_not_reproduced_are_reported_with_numbers(experiments):
    d = experiments.to_dict()
    json.dumps(d)
    missed = [m for r in experiments.runs for m in r.not_reproduced] + list(
        experiments.not_reproduced)
    assert {m.claim.claim.split(":")[0] for m in missed} == {"Fig. 5.19"}
    for m in missed:
        assert m.claim.holds is False and m.reason
    figs = [r["figure"] for r in d["runs"]]
    assert figs == ["Fig. 5.16", "Fig. 5.17", "Fig. 5.18", "Fig. 5.19", "Fig. 5.20",
                    "Fig. 5.21", "Fig. 5.22"]
    assert all(r["integrator"]["step_s"] == 1e-3 for r in d["runs"])


def test_fig_5_20_claims_follow_the_text(experiments):
    """Issue 22: the text says the stiffness rises while the error is high and falls back to
    the set value (not that it "stays low"): one claim per sentence, all held by the run."""
    run = {r.figure: r for r in experiments.runs}["Fig. 5.20"]
    claims = {c.claim.split(": ")[1].split(" (")[0]: c for c in run.claims}
    assert set(claims) == {
        "the link follows the trajectory imposed by the load",
        "the adaptive block increases the desired stiffness while the error is high",
        "when the error reduces the stiffness decreases back to the set value"}
    assert all(c.holds for c in claims.values())
    assert run.metrics["load_periods"] >= 5  # every whole period of the 4 rad/s load after 1 s
    assert run.metrics["desired_stiffness_return_max_excess"] < 0.05


def test_fig_5_19_position_claim_is_checked(experiments):
    """After the switch to K_des = 25 the lever should reach ±0.4 rad; on the twin it rests
    near the full co-activation equilibrium (about -0.01 rad): reported, with the reason."""
    run = {r.figure: r for r in experiments.runs}["Fig. 5.19"]
    missed = {m.claim.claim: m for m in run.not_reproduced}
    both = next(m for c, m in missed.items() if "reaches both desired positions" in c)
    assert both.claim.value > 0.3 and "full co-activation" in both.reason
    assert abs(run.metrics["theta_l_settled_mean_k25_rad"]) < 0.05
    assert f"{run.metrics['theta_l_settled_mean_k25_rad']:+.2f} rad" in both.reason


def test_reference_over_the_samples_is_the_per_sample_reference():
    """DriveExperimentConfig.reference (the reference of every drive run's report) is the
    per-sample law's: steps() sample by sample without a disturbance, the hold with one,
    bit for bit on the twin's grid (including the step instants k·1.25 s)."""
    import numpy as np

    from design.bio.drive import DriveExperimentConfig

    cfg = DriveExperimentConfig()
    t = np.arange(int(round(cfg.duration / 1e-3))) * 1e-3
    np.testing.assert_array_equal(cfg.reference("none", t), [cfg.steps(v) for v in t])
    for d in ("slow", "fast", "pulses"):
        np.testing.assert_array_equal(cfg.reference(d, t), np.full(t.size, cfg.hold))
