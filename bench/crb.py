"""Efficiency of the gray-box estimator: Monte Carlo spread against the Cramér–Rao bound.

Experiment (the same for every seed). The twin (:func:`sysid.simulate.simulate_cascade`, speed
loop at 1 kHz, the benchmark reference of ``bench/identify.py``: ±20 rad/s square wave + 3 Hz and
0.11 Hz sines) drives the two-mass drive of eq. (5.5) at the truth λ = Table 5.7 (J_m, J_g, J_l,
F_vd, F_vs; ECM of Table 5.2) — the estimator's own model class, so that what is measured is the
estimator, not a model error. The record starts at rest. ``--seconds`` long (default 20 s =
20 000 samples, to keep 50 fits to about a minute; the bound scales as 1/n either way).

Noise model (stated, and the one the bound is computed for): the applied torque is logged
exactly; the motor position is measured with additive white Gaussian noise of standard deviation
``σ = q/√12``, q = 2π/4096 (the power of the 12-bit encoder's quantisation error), independent
over samples and seeds; the encoder is zeroed at rest before the run, so the first samples
(θ_m = 0, ω_m = 0: the estimator's initial state) are exact. Motor speed is the backward
difference of the noisy position.

Estimator: :class:`sysid.graybox.GrayboxFit` with the motor position as its output and absolute
positions (``position_window_s=None``), which under this noise model is the maximum-likelihood
estimator (least squares of white Gaussian errors); same start as ``bench/identify.py`` for the
fitted parameters (CAD inertia of Table 5.4, Table 5.6 friction), J_g and J_l at their true
values (they are held by the identifiability step: not visible through N = 100).
``--shipped`` also runs the shipped configuration (windowed position increments and the
differentiated speed as outputs) on the same records, to show what it gives up.

Bound: the Fisher information at the truth, ``F = JᵀJ/σ²`` with J the exact sensitivities
``∂θ_m/∂ln λ`` of the free parameters (:meth:`TwoMassSimulator.sensitivities`), CRB = F⁻¹,
mapped to λ (``λ_i λ_j F⁻¹_ij``). Per parameter: var/CRB of the 50 estimates (with the 90 %
chi-square band of a sample variance of 50 draws around 1) and the bias (mean − truth) in units
of √CRB. Last line ``crb_ratio_max: R bias_max_sigma: B`` for the maximum-likelihood estimator.

    python bench/crb.py [--seeds 50] [--seconds 20] [--shipped] [--smoke]

``--smoke``: 3 seeds of a 2 s record (tests/test_bench_smoke.py).
"""

# smoke: slow (its --smoke run took 3.7 s of CPU, interpreter start included: issue 23's fast set)
from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
from scipy import stats  # noqa: E402

from sysid.data import Log  # noqa: E402
from sysid.graybox import GrayboxFit, _record  # noqa: E402
from sysid.models import DriveModel  # noqa: E402
from sysid.simulate import Sensors, simulate_cascade  # noqa: E402
from sysid.twomass import PARAMS, drive_with  # noqa: E402

QUANTUM = 2 * math.pi / 4096
SIGMA = QUANTUM / math.sqrt(12.0)
#: samples at the start that are exact (the encoder zeroed at rest: the initial state)
EXACT_START = 3


def reference(t):
    return (20 * np.sign(np.sin(2 * np.pi * 0.5 * t)) + 5 * np.sin(2 * np.pi * 3.0 * t)
            + 3 * np.sin(2 * np.pi * 0.11 * t))


def experiment(seconds: float) -> tuple[DriveModel, np.ndarray, object]:
    """The truth drive, its λ and the noise-free closed-loop run."""
    base = DriveModel.thesis()
    lam = np.array([base.J_m, base.J_g, base.J_l, base.friction.F_vd, base.friction.F_vs])
    model = drive_with(base, lam)
    sim = simulate_cascade(model, duration=seconds, omega_ref=reference,
                           sensors=Sensors(encoder_bits=0))
    return base, lam, sim


def noisy_log(sim, seed: int) -> Log:
    rng = np.random.default_rng(10_000 + seed)
    theta = np.array(sim.theta_m)  # encoder_bits=0: the true position
    e = rng.normal(0.0, SIGMA, theta.size)
    e[:EXACT_START] = 0.0
    th = theta + e
    om = np.empty_like(th)
    om[1:] = np.diff(th) / (sim.t[1] - sim.t[0])
    om[0] = 0.0
    return Log.from_arrays(t=sim.t, kind="graybox", signals={
        "theta_m": th, "omega_m": om, "tau_m": np.array(sim.tau_m)})


def fisher_crb(base: DriveModel, lam: np.ndarray, log: Log, free: list[int]) -> np.ndarray:
    """CRB of λ_free from the Fisher information at the truth (θ_m observed, white σ)."""
    est = GrayboxFit(start=dict(zip(PARAMS, lam.tolist(), strict=True)), drive=base,
                     outputs=["theta_m"], position_window_s=None)
    rec = _record(log, ["theta_m"], None, base.N)
    sims = est._evaluate(lam, [rec], base)
    J = est._jacobian(sims, [rec], ["theta_m"], {"theta_m": 1.0}, free)[EXACT_START:]
    F = J.T @ J / SIGMA ** 2
    crb_ln = np.linalg.inv(F)
    lf = lam[free]
    return crb_ln * np.outer(lf, lf)


def monte_carlo(sim, base, lam, start, seeds, **settings) -> tuple[np.ndarray, list, float]:
    est, held, t0 = [], None, time.perf_counter()
    for s in range(seeds):
        fit = GrayboxFit(start=start, drive=base, **settings).fit(noisy_log(sim, s))
        if held is None:
            held = list(fit.held_)
        elif list(fit.held_) != held:
            raise SystemExit(f"error: seed {s} held {fit.held_}, seed 0 held {held}")
        est.append(fit.lam_)
    return np.array(est), held, time.perf_counter() - t0


def report(name: str, est: np.ndarray, lam: np.ndarray, free: list[int], crb: np.ndarray,
           seeds: int) -> tuple[float, float]:
    lo, hi = (stats.chi2.ppf(q, seeds - 1) / (seeds - 1) for q in (0.05, 0.95))
    print(f"{name}: {seeds} seeds; var/CRB expected in [{lo:.2f}, {hi:.2f}] (90 %) for an "
          "efficient unbiased estimator")
    ratios, biases = [], []
    for a, i in enumerate(free):
        v = float(np.var(est[:, i], ddof=1))
        sd = math.sqrt(crb[a, a])
        bias = float(np.mean(est[:, i]) - lam[i]) / sd
        ratios.append(v / crb[a, a])
        biases.append(abs(bias))
        print(f"  {PARAMS[i]}: truth {lam[i]:.6g} mean {np.mean(est[:, i]):.6g} "
              f"sd {math.sqrt(v):.3g} sqrt(CRB) {sd:.3g} var/CRB {v / crb[a, a]:.3f} "
              f"bias {bias:+.3f} sigma")
    return max(ratios), max(biases)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=50, help="Monte Carlo seeds (default 50)")
    ap.add_argument("--seconds", type=float, default=20.0,
                    help="record length in seconds at 1 kHz (default 20)")
    ap.add_argument("--shipped", action="store_true",
                    help="also run the shipped configuration (windowed position + speed)")
    ap.add_argument("--smoke", action="store_true",
                    help="3 seeds of a 2 s record: the code path in seconds")
    args = ap.parse_args(argv)
    if args.smoke:
        args.seeds, args.seconds = 3, 2.0
    if args.seeds < 3:
        raise SystemExit("error: --seeds must be at least 3 for a sample variance")
    print(f"machine: {os.cpu_count()} cores, load average "
          + " ".join(f"{v:.2f}" for v in os.getloadavg()))
    base, lam, sim = experiment(args.seconds)
    cad = DriveModel.cad()
    start = dict(J_m=cad.J_m, J_g=float(lam[1]), J_l=float(lam[2]), F_vd=cad.friction.F_vd,
                 F_vs=cad.friction.F_vs)
    print(f"experiment: {sim.t.size} samples; noise: white Gaussian on theta_m, sigma = q/sqrt(12)"
          f" = {SIGMA:.4g} rad (q = 2 pi/4096); torque exact; first {EXACT_START} samples exact")
    est, held, t_ml = monte_carlo(sim, base, lam, start, args.seeds, outputs=["theta_m"],
                                  position_window_s=None)
    free = [i for i, n in enumerate(PARAMS) if n not in held]
    crb = fisher_crb(base, lam, noisy_log(sim, 0), free)
    print(f"free {[PARAMS[i] for i in free]}, held {held}; {t_ml:.1f} s for {args.seeds} fits")
    r, b = report("maximum likelihood (theta_m, absolute)", est, lam, free, crb, args.seeds)
    if args.shipped:
        est_s, held_s, t_s = monte_carlo(sim, base, lam, start, args.seeds,
                                         outputs=["theta_m", "omega_m"])
        free_s = [i for i, n in enumerate(PARAMS) if n not in held_s]
        crb_s = crb if free_s == free else fisher_crb(base, lam, noisy_log(sim, 0), free_s)
        print(f"shipped configuration: {t_s:.1f} s for {args.seeds} fits")
        report("shipped (windowed theta_m increments + differentiated omega_m)", est_s, lam,
               free_s, crb_s, args.seeds)
    print(f"crb_ratio_max: {r:.3g} bias_max_sigma: {b:.3g}")


if __name__ == "__main__":
    main()
