"""Tuning benchmark (issue 21): the tuner's NLP (casadi/IPOPT with grid exchange,
:func:`design.drive.tune._tune_at`) against a brute-force 200 × 200 (k, i) grid and scipy's
SLSQP from the same start, on the same problem: the speed PI of
datasets/examples/encoder_resonance maximising the integral gain under max|S| <= 2 on the model
(continuous and discrete, dense grid) and on the example's measured FRF with its 95 % discs.
The Monte Carlo draws of ``--robust`` are not part of this problem yet.

Ours: CPU seconds of the NLP (``time.process_time``). Grid: every (k, i) of 200 × 200 over
k in [0.3, 2]·k*, i in [0.5, 1.5]·i* checked on the same dense rows. SLSQP: the same rows on
the NLP's 300-point grid (SLSQP takes every row as a dense constraint). Last line:
``objective_ratio: <ours / grid best> seconds: <our CPU s>``.

    python bench/tune.py [--smoke]

``--smoke``: a 20 × 20 grid and no SLSQP (the same code path in a few seconds).
"""

# smoke: slow (its --smoke run took 4.1 s of CPU, interpreter start included: issue 23's fast set)
from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from design.drive.loops import design_speed
from design.drive.plant import DEFAULT_OPTIONS
from design.drive.tune import _grids, _measured_block, _responses, _tune_at
from jointlab import pipeline, tune_steps
from jointlab.design_model import drive_model_for_design
from jointlab.design_steps import loop_specs
from jointlab.export_steps import read_identified

EXAMPLE = Path(__file__).resolve().parent.parent / "datasets" / "examples" / "encoder_resonance"
MS = 2.0


def _feasible(rows, k, i):
    ok = np.ones(np.broadcast(k, i).shape, bool)
    for a, b, c, d in rows:
        L = k[..., None] * a + i[..., None] * b
        rad = 0.0 if c is None else np.abs(k[..., None] * c + i[..., None] * d)
        ok &= np.min(np.abs(1 + L) - rad, axis=-1) >= 1 / MS * (1 - 1e-9)
    return ok


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--smoke", action="store_true")
    args = ap.parse_args()
    n = 20 if args.smoke else 200
    project = pipeline.load(EXAMPLE / "project.toml")
    with tempfile.TemporaryDirectory() as tmp:
        path = pipeline.identify(project, out=Path(tmp))
        ident = read_identified(path, project)
    model, _ = drive_model_for_design(project, ident)
    spec = loop_specs(project)[0]
    T = spec.sample_time_s
    blk = _measured_block(tune_steps._measured_lines(ident, "speed")[0], spec)
    dense = _responses(model, spec, DEFAULT_OPTIONS,
                       np.logspace(-1, math.log10(10 * math.pi / T), 9000),
                       np.logspace(-1, math.log10(math.pi / T) - 1e-6, 7000))
    start = design_speed(model, spec=spec)
    k_max = 1.0 / spec.speed_step_rad_s
    t0 = time.process_time()
    gains, *_ = _tune_at(model, spec, DEFAULT_OPTIONS, start, MS, k_max, 300, 6, dense, (blk,))
    ours_s = time.process_time() - t0
    rows = [(dense.a_c, dense.b_c, None, None), (dense.a_d, dense.b_d, None, None),
            (blk.a, blk.b, blk.c, blk.d)]
    K, Ii = np.meshgrid(gains.k * np.linspace(0.3, 2.0, n), gains.i * np.linspace(0.5, 1.5, n))
    ok = np.concatenate([_feasible(rows, K[j], Ii[j])[None] for j in range(n)])
    grid_best = float(Ii[ok].max()) if ok.any() else math.nan
    print(f"ours: k = {gains.k:.6g}, i = {gains.i:.6g} in {ours_s:.2f} s CPU")
    print(f"grid {n}x{n}: best i = {grid_best:.6g}")
    if not args.smoke:
        w_c, w_d = _grids(T, 300)
        r = _responses(model, spec, DEFAULT_OPTIONS, w_c, w_d)
        srows = [(r.a_c, r.b_c, None, None), (r.a_d, r.b_d, None, None), rows[2]]

        def cons(x):
            k, i = start.k * x[0], start.i * x[1]
            out = []
            for a, b, c, d in srows:
                L = k * a + i * b
                rad = 0.0 if c is None else np.abs(k * c + i * d)
                out.append(np.abs(1 + L) - rad - 1 / MS)
            return np.concatenate(out)

        t1 = time.process_time()
        res = minimize(lambda x: -x[1], [1.0, 1.0], method="SLSQP",
                       bounds=[(1e-3, k_max / start.k), (1e-3, 1e3)],
                       constraints=[{"type": "ineq", "fun": cons}], options={"maxiter": 200})
        print(f"SLSQP: i = {start.i * res.x[1]:.6g} ({res.message}) in "
              f"{time.process_time() - t1:.2f} s CPU")
    print(f"objective_ratio: {gains.i / grid_best:.4f} seconds: {ours_s:.2f}")


if __name__ == "__main__":
    main()
