"""Benchmark: the Section 3.3 casadi/IPOPT NLP against a plain global baseline.

Both are scored the same way at the end: the thesis's E (Section 3.3) of their 12 muscle
parameters with the brute-force activation grid (steps of 0.1, 11^4 patterns per angle), unreachable
torque bins charged ``--unreachable-penalty`` (1 by default, docs/muscles.md ambiguity 9).

* NLP: :func:`design.muscle.optimal.solve_optimal_setup` with the shipped
  ``[optimal_setup]`` settings of ``jointlab/defaults/muscle.toml`` (angles, smoothing, screened
  starts, Table 3.5 start, coarse first solves, continuation) without the smoothing study, which
  is report data. Its time includes building the NLPs, the screening and every solve.
* Baseline: ``scipy.optimize.differential_evolution`` (seed ``--seed``, ``polish=False``) over the
  12 parameters within Table 3.4's bounds, minimising the brute-force grid E directly. It stops as
  soon as it has evaluated a setup whose grid E is at most the NLP's (its time is then the moment
  of that evaluation) or when the budget (``--budget`` seconds, default 300, at most 900) runs out
  (then the budget is its time and its best grid E its objective).

Last line: ``speedup: <baseline time / NLP time> objective_ratio: <NLP objective / baseline
objective>`` (wall-clock times, grid objectives). A baseline stopped by the budget makes the
speedup a lower bound. CPU times (``time.process_time``) are printed beside the wall-clock ones:
on a shared machine they show what one core needs.

    python bench/muscle_nlp.py [--budget 300] [--n-angles 7] [--seed 0]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np
from scipy.optimize import differential_evolution

from design.muscle.config import load_muscle_config
from design.muscle.optimal import (
    LOWER,
    UPPER,
    GridEvaluator,
    region_angles,
    solve_optimal_setup,
    split,
    torque_edges,
)

MAX_BUDGET_S = 900.0


def main(argv=None) -> None:
    oc = load_muscle_config().optimal_setup
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=float, default=300.0,
                    help=f"baseline time budget in seconds (default 300; at most "
                         f"{MAX_BUDGET_S:g})")
    ap.add_argument("--n-angles", type=int, default=oc.n_angles,
                    help=f"angles in region 1 (default {oc.n_angles}, muscle.toml)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the baseline (default 0)")
    ap.add_argument("--eps", type=float, default=oc.smoothing,
                    help=f"NLP smoothing of the cold solves (default {oc.smoothing:g})")
    ap.add_argument("--starts", type=int, default=oc.random_starts,
                    help=f"NLP starts screened from {oc.screen} random setups, besides Table 3.5 "
                         f"(default {oc.random_starts})")
    ap.add_argument("--coarse-angles", type=int, default=oc.coarse_angles,
                    help=f"angles of the coarse first solves, 0 for none (default "
                         f"{oc.coarse_angles})")
    ap.add_argument("--unreachable-penalty", type=float, default=oc.unreachable_penalty,
                    help="cost of an unreachable torque bin in E (default "
                         f"{oc.unreachable_penalty:g}; 0 drops it)")
    args = ap.parse_args(argv)
    budget = min(args.budget, MAX_BUDGET_S)
    upen = args.unreachable_penalty
    print(f"machine: {os.cpu_count()} cores, {platform.processor() or platform.machine()}; "
          f"load average {os.getloadavg()[0]:.2f}; {args.n_angles} angles x 40 bins; "
          f"unreachable bins cost {upen:g}")

    angles = region_angles(args.n_angles)
    grid = GridEvaluator(angles, torque_edges())

    # --- NLP ----------------------------------------------------------------------------
    t0, c0 = time.perf_counter(), time.process_time()
    opt = solve_optimal_setup(n_angles=args.n_angles, eps=args.eps, n_random=args.starts,
                              n_screen=oc.screen, seed=oc.seed,
                              include_table_3_5_start=oc.include_table_3_5_start,
                              include_table_3_4_start=oc.include_table_3_4_start,
                              max_iter=oc.max_iter, coarse_angles=args.coarse_angles,
                              coarse_max_iter=oc.coarse_max_iter,
                              refine_best=oc.refine_best, continuation=oc.continuation,
                              smoothing_study=(), unreachable_penalty=upen)
    t_nlp, c_nlp = time.perf_counter() - t0, time.process_time() - c0
    e_nlp = grid.objective(np.asarray(opt.params), unreachable_penalty=upen)
    solves = len(opt.coarse) + len(opt.starts) + len(opt.continuation)
    print(f"NLP      time {t_nlp:8.2f} s  grid objective {e_nlp:10.4f}  "
          f"(CPU {c_nlp:.2f} s; exact {opt.objective:.4f}; {solves} solves, "
          f"build {opt.build_time_s:.2f} s; "
          f"best start {opt.best_start}, final eps {opt.smoothing:g}, status {opt.status})")
    print(f"         setup {split(opt.params)}")

    # --- baseline: differential evolution on the brute-force objective -----------------------
    state = {"best": np.inf, "x": None, "nfev": 0, "t_reach": None, "stopped": "converged"}
    t1, c1 = time.perf_counter(), time.process_time()

    def fun(x):
        state["nfev"] += 1
        f = grid.objective(x, unreachable_penalty=upen)
        if f < state["best"]:
            state["best"], state["x"] = f, np.array(x)
        if f <= e_nlp and state["t_reach"] is None:
            state["t_reach"] = time.perf_counter() - t1
            state["c_reach"] = time.process_time() - c1
        return f

    def callback(intermediate_result):
        if state["t_reach"] is not None:
            state["stopped"] = "reached the NLP objective"
            return True
        if time.perf_counter() - t1 >= budget:
            state["stopped"] = "budget"
            return True
        return False

    differential_evolution(fun, list(zip(LOWER, UPPER, strict=True)), seed=args.seed,
                           polish=False, maxiter=1_000_000, tol=0.0, callback=callback)
    c_de = time.process_time() - c1
    if state["t_reach"] is not None:
        t_de, c_de = state["t_reach"], state["c_reach"]
    elif state["stopped"] == "budget":
        t_de = budget
    else:
        t_de = time.perf_counter() - t1
    # both objectives the same way: the brute-force grid E of the returned parameters
    e_de = grid.objective(state["x"], unreachable_penalty=upen)
    print(f"baseline time {t_de:8.2f} s  grid objective {e_de:10.4f}  "
          f"(CPU {c_de:.2f} s; differential_evolution, {state['nfev']} evaluations, "
          f"stopped: {state['stopped']}, "
          f"budget {budget:g} s)")
    print(f"         setup {split(state['x'])}")
    ratio = e_nlp / e_de if e_de > 0 else float("inf")
    print(f"speedup: {t_de / t_nlp:.2f} objective_ratio: {ratio:.4f}")


if __name__ == "__main__":
    main()
