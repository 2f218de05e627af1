"""Gray-box fit benchmark: the project's estimator against three peers on the same problem.

Data: one 100 000-sample speed-loop record (100 s at 1 kHz) of the thesis drive from the twin
(seeded; ±20 rad/s square wave + 3 Hz and 0.11 Hz sines, 10 mA current noise).

Problem, the same for everyone: fit J_m, F_vd, F_vs (J_g and J_l are held at their start, as the
project's identifiability step decides) on ``ln λ`` within ±20 % of the same start (CAD inertias
of Table 5.4, friction of Table 5.6), minimising the thesis' ``V(λ) = (1/n) Σ ε(t, λ)²``
(Section 5.2.3) of the weighted output errors of motor position (increments over 1 s windows)
and motor speed (backward difference of the simulated position). The weights are the noise
scales, found by the same two passes for everyone: pass 1 with the signal standard deviations
(``xtol`` 1e-6, ``ftol`` 1e-4), re-weighting by the residual RMS per output, pass 2 (``xtol``
1e-8, ``ftol`` 1e-7, ``gtol`` 1e-10): the project's stopping rule. ``--given-weights`` gives
the peers the project's final weights and one pass instead (the previous benchmark's advantage
to the baseline).

Project: :class:`sysid.graybox.GrayboxFit` (exact ZOH, modal filters, exact forward
sensitivities, stick-slip friction, equation-error start); its time is the whole ``fit``
(equation-error start, identifiability, both passes, covariance, diagnostics): what a user
waits for. Peers (``bench/identify_peers.py``):

1. ``solve_ivp+fd``: ``solve_ivp`` RK45 with smoothed Coulomb friction inside ``least_squares``
   with a finite-difference Jacobian (the previous baseline), capped at ``--baseline-cap``;
2. ``zoh+fd``: ``least_squares`` around the project's own exact ZOH simulator with a 2-point
   finite-difference Jacobian;
3. ``casadi-ss+gn``: the same discrete-time map in casadi (symbolic ZOH, ``mapaccum`` of the
   stick-slip step), exact forward-AD Jacobian, Gauss-Newton (TRF).

Peers 2 and 3 run to their own convergence under ``--cap`` (default 900 s, never reached).
Every λ a peer evaluates is time-stamped on its own clock and scored afterwards (off the clock)
with the project's criterion :meth:`GrayboxFit.cost` (the project's final weights), so the
time to reach a cost within 0.1 % of the project's is measured for every peer alike. Per peer:
``peer NAME: time_s T cost C converged yes|no time_to_our_cost_s T2`` (``T2`` is ``never`` when
the peer never got there). Last line ``speedup: X cost_ratio: Y``: X is the smallest over the
peers of ``T2 / (project time)`` (a peer that never reaches the cost has T2 = ∞; the line before
names it with its time to its own end), Y the project's cost over the best peer cost. Every time
is CPU seconds of this process (``identify_peers.CLOCK``, ``time.process_time``): BLAS runs on
one thread, so these are one-core numbers for everyone, and the other jobs of a shared machine
do not enter them as they enter the wall clock.

    python bench/identify.py [--seconds 100] [--cap 900] [--baseline-cap 300] [--given-weights]
                             [--skip solve_ivp+fd,...] [--repeats 3] [--smoke]

Every contestant runs ``--repeats`` times (default 3); its median time is printed with the
spread (n, min, max), and the speedup is taken from the medians. ``--smoke``: a 3 s record, one
repetition (tests/test_bench_smoke.py).
"""

# smoke: slow (tests/test_bench_smoke.py runs this --smoke with the slow tests: tens of seconds)
from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import math  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
from identify_peers import (  # noqa: E402
    CLOCK,
    Problem,
    casadi_single_shooting,
    solve_ivp_fd,
    zoh_fd,
)

from jointlab.synthetic import truth  # noqa: E402
from sysid.data import Log  # noqa: E402
from sysid.graybox import GrayboxFit  # noqa: E402
from sysid.models import DriveModel  # noqa: E402
from sysid.simulate import Sensors, simulate_cascade  # noqa: E402
from sysid.twomass import PARAMS  # noqa: E402

TOLERANCE = 1e-3  # "within 0.1 % of our cost"


def record(seconds: float = 100.0) -> Log:
    """The benchmark record: the twin's speed loop, seeded."""
    rng = np.random.default_rng(5)
    sim = simulate_cascade(truth(), duration=seconds, omega_ref=lambda t: 20 * np.sign(
        np.sin(2 * np.pi * 0.5 * t)) + 5 * np.sin(2 * np.pi * 3.0 * t) + 3 * np.sin(
        2 * np.pi * 0.11 * t), sensors=Sensors(current_noise_std=0.01), rng=rng)
    return Log.from_arrays(t=sim.t, kind="graybox", signals={
        "theta_m": sim.theta_m, "omega_m": sim.omega_m, "tau_m": sim.tau_m})


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=100.0,
                    help="record length in seconds at 1 kHz (default 100: 100 000 samples)")
    ap.add_argument("--cap", type=float, default=900.0,
                    help="time cap of peers 2 and 3 in seconds (default 900)")
    ap.add_argument("--baseline-cap", type=float, default=300.0,
                    help="time cap of the solve_ivp baseline in seconds (default 300)")
    ap.add_argument("--given-weights", action="store_true",
                    help="give the peers the project's final weights (one pass)")
    ap.add_argument("--skip", default="", help="comma-separated peers not to run")
    ap.add_argument("--repeats", type=int, default=3,
                    help="repetitions per contestant; the medians count (default 3)")
    ap.add_argument("--smoke", action="store_true",
                    help="a 3 s record, 1 s baseline cap, 1 repetition: the code path in seconds")
    args = ap.parse_args(argv)
    if args.smoke:
        args.seconds, args.baseline_cap, args.cap, args.repeats = 3.0, 1.0, 60.0, 1
    if args.repeats < 1:
        raise SystemExit("error: --repeats must be at least 1")
    print(f"machine: {os.cpu_count()} cores, load average "
          + " ".join(f"{v:.2f}" for v in os.getloadavg()) + " (1, 5, 15 min); times are CPU "
          "seconds of this process")
    t0 = time.perf_counter()
    log = record(args.seconds)
    print(f"record: {log.n_samples} samples ({time.perf_counter() - t0:.1f} s to generate)")
    cad = DriveModel.cad()
    start = dict(J_m=cad.J_m, J_g=cad.J_g, J_l=cad.J_l, F_vd=1.49e-4, F_vs=3.65e-3)
    lam0 = np.array([start[n] for n in PARAMS])

    # ---- project: ``--repeats`` fits (the same answer each time), the median time counts
    times = []
    for _ in range(args.repeats):
        t0 = CLOCK()
        fit = GrayboxFit(start=start, outputs=["theta_m", "omega_m"]).fit(log)
        times.append(CLOCK() - t0)
    t_ours = statistics.median(times)
    cost_ours = fit.cost(fit.lam_)
    free = [i for i, n in enumerate(PARAMS) if n not in fit.held_]
    print(f"ours: time_s {t_ours:.3f} {_spread(times)} cost {cost_ours:.9g} converged "
          f"{'yes' if fit.result_.success else 'no'} ({fit.result_.iterations} simulations, "
          f"{fit.result_.extra['jacobian_evaluations']} Jacobians; free "
          f"{[PARAMS[i] for i in free]}; lambda {fit.lam_.tolist()})")

    prob = Problem(rec=fit.records_[0], base=fit.base_, free=free, lam0=lam0,
                   weights=fit.weights_, relative_bounds=fit.relative_bounds,
                   given_weights=args.given_weights)
    skip = {s.strip() for s in args.skip.split(",") if s.strip()}
    runs = [("solve_ivp+fd", lambda: solve_ivp_fd(prob, args.baseline_cap)),
            ("zoh+fd", lambda: zoh_fd(prob, fit, args.cap)),
            ("casadi-ss+gn", lambda: casadi_single_shooting(prob, fit, args.cap))]
    target = cost_ours * (1 + TOLERANCE)
    ratios, costs, never = [], [], []
    for name, run in runs:
        if name in skip:
            continue
        # the same ``--repeats`` as ours; a peer that never reaches our cost (its start's
        # cost under the cap, the same every time) runs once
        res = run()
        reps = [res]
        t2s = [res.trace.time_to(fit.cost, target)]
        while t2s[0] is not None and len(reps) < args.repeats:
            reps.append(run())
            t2s.append(reps[-1].trace.time_to(fit.cost, target))
        cost = fit.cost(res.lam)  # the project's criterion on the peer's answer
        costs.append(cost)
        ends = [r.time_s for r in reps]
        t_end = statistics.median(ends)
        t2 = None if any(t is None for t in t2s) else statistics.median(t2s)
        if t2 is not None:
            ratios.append(t2 / t_ours)
        else:  # never reached our cost: an infinite time to it
            never.append(f"{name} ({t_end / t_ours:.3g}x our time to its own end)")
        extra = [f"{res.evaluations} evaluations", res.message]
        if res.setup_s:
            extra.append(f"set-up {res.setup_s:.1f} s")
        if res.map_mismatch is not None:
            extra.append(f"map vs project's simulator {res.map_mismatch:.2g} (weighted residual)")
        print(f"peer {name}: time_s {t_end:.3f} {_spread(ends)} cost {cost:.9g} converged "
              f"{'yes' if res.converged else 'no'} time_to_our_cost_s "
              f"{'never' if t2 is None else f'{t2:.3f} {_spread(t2s)}'}")
        print(f"    settings: {res.settings}; " + "; ".join(extra)
              + f"; full-convergence ratio {t_end / t_ours:.3g}")
    if not costs:
        raise SystemExit("error: every peer was skipped; run at least one")
    if never:
        print("never reached our cost: " + ", ".join(never))
    print(f"speedup: {min(ratios, default=math.inf):.3g} cost_ratio: "
          f"{cost_ours / min(costs):.6g}")


def _spread(times: list[float]) -> str:
    """The spread of repeated timings, printed beside their median."""
    return f"(n {len(times)}, min {min(times):.3f}, max {max(times):.3f})"


if __name__ == "__main__":
    main()
