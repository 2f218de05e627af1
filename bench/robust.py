"""Monte Carlo benchmark: the batched robust verdicts vs a plain python-control loop.

Draws: ``--draws`` (default 2000) drives from the uncertain model of the default project's
identification (bundled logs; lognormal fits with their correlations, J_g and J_l uniform on
their bounds; ``design.drive.robust.uncertainty``), seed 0. The loops: Table 5.8's speed PI
(k = 0.00312, i = 0.312) and torque PI (k = 10, i = 300) of the default project, continuous
(the form python-control's ``stability_margins``/``step_info`` are made for).

* **Ours**: :func:`design.drive.robust.loops.evaluate` on all draws in one process (the drive block
  per draw, everything else batched over the draws with numpy: modal frequency responses,
  eigenvalues, modal step responses).
* **Plain**: a python loop that per draw rebuilds the plants
(:func:`design.drive.loops.speed_loops`,
  :func:`design.drive.loops.torque_loops`, python-control objects) and calls
  ``control.stability_margins(L)`` and ``control.step_info(feedback(L, 1),
  SettlingTimeThreshold=0.05)`` (the thesis's 5 % band).

Compared quantiles (5, 25, 50, 75, 95 %) of phase margin, gain-crossover frequency, overshoot
and settling time of both loops and the torque loop's upper gain margin (the speed loop's is
infinite: ``stability_margins`` returns round-off like 1e14 or NaN for it) over the same
draws; the error is the largest relative difference of any quantile. ``step_info`` samples
the response on its own grid, so the step-metric quantiles agree to that grid, not to
round-off. One core (BLAS threads 1). Last line:
``speedup: <plain time / our time> quantile_error: <max rel diff>``.

    python bench/robust.py [--draws N] [--smoke]

``--smoke``: 20 draws (the same code path in a few seconds; tests/test_bench_smoke.py).
"""

# smoke: slow (its --smoke run took 7.5 s of CPU, interpreter start included: issue 23's fast set)
from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import control as ct  # noqa: E402
import numpy as np  # noqa: E402

from design.drive.loops import speed_loops, torque_loops  # noqa: E402
from design.drive.plant import PIGains  # noqa: E402
from design.drive.robust.loops import LoopSetup, evaluate  # noqa: E402
from design.drive.robust.uncertainty import uncertain_model  # noqa: E402
from jointlab import pipeline  # noqa: E402
from jointlab.artifacts import read_json  # noqa: E402
from jointlab.design_steps import _specs, drive_model_for_design  # noqa: E402
from sysid.identified import IdentifiedArtifact  # noqa: E402

QS = (0.05, 0.25, 0.5, 0.75, 0.95)
METRICS = ("phase_margin_deg", "crossover_first_rad_s", "gain_margin_upper", "overshoot",
           "settling_time_s")


def _plain(models, setup) -> dict[str, np.ndarray]:
    out = {f"{lp}.{m}": [] for lp in ("speed", "torque") for m in METRICS}
    for m in models:
        Ls, _ = speed_loops(m, setup.speed, spec=setup.speed_spec)
        Lt, _ = torque_loops(m, setup.speed, setup.torque, spec=setup.torque_spec)
        for lp, L in (("speed", Ls), ("torque", Lt)):
            gm, pm, _, _, wgc, _ = ct.stability_margins(L)
            info = ct.step_info(ct.feedback(L, 1), SettlingTimeThreshold=0.05)
            out[f"{lp}.phase_margin_deg"].append(pm)
            out[f"{lp}.crossover_first_rad_s"].append(wgc)
            out[f"{lp}.gain_margin_upper"].append(gm)
            out[f"{lp}.overshoot"].append(info["Overshoot"] / 100.0)
            out[f"{lp}.settling_time_s"].append(info["SettlingTime"])
    return {k: np.asarray(v, float) for k, v in out.items()}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--draws", type=int, default=2000)
    ap.add_argument("--smoke", action="store_true", help="20 draws: the code path, in seconds")
    args = ap.parse_args(argv)
    if args.smoke:
        args.draws = 20
    project = pipeline.load(None)
    with tempfile.TemporaryDirectory() as tmp:
        ident = IdentifiedArtifact.from_dict(
            read_json(pipeline.identify(project, out=Path(tmp)), what="identified file"))
    model, sources = drive_model_for_design(project, ident)
    ss, ts, _ = _specs(project)
    setup = LoopSetup(PIGains(0.00312, 0.312), PIGains(10, 300), ss, ts)
    um = uncertain_model(model, sources, ident)
    models = um.models(um.sample(args.draws, seed=0))
    print(f"{args.draws} draws of {len(um.parameters)} parameters "
          f"({sum(p.distribution != 'fixed' for p in um.parameters)} uncertain)")

    t0 = time.perf_counter()
    ours = {}
    for a in range(0, len(models), 250):
        part = evaluate(models[a:a + 250], setup, tags=("continuous",))
        for k, v in part.items():
            ours.setdefault(k, []).append(v)
    ours = {k: np.concatenate(v) for k, v in ours.items()}
    t_ours = time.perf_counter() - t0
    print(f"ours:  {t_ours:8.2f} s  ({1e3 * t_ours / len(models):.2f} ms per draw, both loops)")

    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plain = _plain(models, setup)
    t_plain = time.perf_counter() - t0
    print(f"plain: {t_plain:8.2f} s  ({1e3 * t_plain / len(models):.2f} ms per draw, both loops)")

    err = 0.0
    print(f"{'quantity':<36} {'q':>5} {'ours':>14} {'plain':>14} {'rel diff':>10}")
    for key, pv in plain.items():
        lp, m = key.split(".")
        if key == "speed.gain_margin_upper":
            continue
        ov = ours[f"{lp}.continuous.{m}"]
        for q in QS:
            a, b = float(np.quantile(ov, q)), float(np.quantile(pv, q))
            d = 0.0 if a == b else abs(a - b) / max(abs(b), 1e-300)
            err = max(err, d)
            print(f"{key:<36} {q:>5.2f} {a:>14.8g} {b:>14.8g} {d:>10.2e}")
    print(f"speedup: {t_plain / t_ours:.1f} quantile_error: {err:.2e}")


if __name__ == "__main__":
    main()
