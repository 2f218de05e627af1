"""Benchmark: the Section 3.3 casadi/IPOPT NLP against a plain global baseline.

Both minimise the same objective: the thesis's E (Section 3.3) of the 12 muscle parameters with
the activation grid (steps of 0.1, 11^4 patterns per angle) evaluated by brute force.

* NLP: :func:`design.muscle.optimal.solve_optimal_setup` as in the default muscle configuration
  (starts: Table 3.4's start values, Table 3.5 and the ``--starts`` best of 400 seeded random
  setups screened by their exact E; smoothing eps = 0.01; an unreachable bin costs 1); its time
  includes building the NLP and the screening. Its answer is scored
  with the brute-force grid E, like the baseline's.
* Baseline: ``scipy.optimize.differential_evolution`` over the 12 parameters within Table 3.4's
  bounds, objective = brute-force grid E. It stops as soon as it reaches the NLP's objective or
  when the budget (``--budget`` seconds, default 300) runs out; then the budget counts as its
  time and its best objective as its objective.

Last line: ``speedup: <baseline time / NLP time> objective_ratio: <NLP objective / baseline>``.

    /work/venv/bin/python bench/muscle_nlp.py [--budget 300] [--n-angles 7] [--seed 0]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.optimize import differential_evolution

from design.muscle.optimal import (
    LOWER,
    UPPER,
    GridEvaluator,
    region_angles,
    solve_optimal_setup,
    split,
    torque_edges,
)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=float, default=300.0,
                    help="baseline time budget in seconds (default 300; at most 900)")
    ap.add_argument("--n-angles", type=int, default=7, help="angles in region 1 (default 7)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the baseline (default 0)")
    ap.add_argument("--eps", type=float, default=0.01, help="NLP smoothing (default 0.01)")
    ap.add_argument("--starts", type=int, default=2,
                    help="NLP starts screened from 400 random setups, besides Tables 3.4 and "
                         "3.5 (default 2)")
    ap.add_argument("--unreachable-penalty", type=float, default=1.0,
                    help="cost of an unreachable torque bin in E (default 1.0; 0 drops it)")
    args = ap.parse_args(argv)
    budget = min(args.budget, 900.0)

    angles = region_angles(args.n_angles)
    grid = GridEvaluator(angles, torque_edges())

    # --- NLP ----------------------------------------------------------------------------
    t0 = time.perf_counter()
    upen = args.unreachable_penalty
    opt = solve_optimal_setup(n_angles=args.n_angles, eps=args.eps, n_random=args.starts,
                              n_screen=400, seed=args.seed, include_table_3_5_start=True,
                              include_table_3_4_start=True, smoothing_study=(),
                              max_iter=400, unreachable_penalty=upen)
    t_nlp = time.perf_counter() - t0
    e_nlp = grid.objective(np.asarray(opt.params), unreachable_penalty=upen)
    print(f"NLP      time {t_nlp:8.2f} s  grid objective {e_nlp:10.4f}  "
          f"(exact {opt.objective:.4f}, status {opt.status}, {opt.iterations} iterations, "
          f"eps {opt.smoothing:g})")
    print(f"         setup {split(opt.params)}")

    # --- baseline: differential evolution on the brute-force objective -----------------------
    state = {"best": np.inf, "x": None, "nfev": 0, "stopped": "converged"}
    t1 = time.perf_counter()

    def fun(x):
        state["nfev"] += 1
        return grid.objective(x, unreachable_penalty=upen)

    def callback(intermediate_result):
        f = float(intermediate_result.fun)
        if f < state["best"]:
            state["best"], state["x"] = f, np.array(intermediate_result.x)
        if state["best"] <= e_nlp:
            state["stopped"] = "reached the NLP objective"
            return True
        if time.perf_counter() - t1 >= budget:
            state["stopped"] = "budget"
            return True
        return False

    res = differential_evolution(fun, list(zip(LOWER, UPPER, strict=True)), seed=args.seed,
                                 polish=False, maxiter=100000, tol=0.0, callback=callback)
    t_de = time.perf_counter() - t1
    if res.fun < state["best"]:
        state["best"], state["x"] = float(res.fun), np.array(res.x)
    if state["stopped"] == "budget":
        t_de = budget
    print(f"baseline time {t_de:8.2f} s  grid objective {state['best']:10.4f}  "
          f"(differential_evolution, {state['nfev']} evaluations, stopped: {state['stopped']}, "
          f"budget {budget:g} s)")
    print(f"         setup {split(state['x'])}")
    ratio = e_nlp / state["best"] if state["best"] > 0 else float("inf")
    print(f"speedup: {t_de / t_nlp:.2f} objective_ratio: {ratio:.4f}")


if __name__ == "__main__":
    main()
