"""Benchmark: the drive twin (exact ZOH discretisation) against a plain solve_ivp baseline.

Same drive (two-mass, eq. 5.5, Table 5.7, Coulomb + viscous friction, Table 5.2 ECM), same
zero-order-held motor torque input (a sum of sines, 1 kHz), same duration. The baseline
integrates the continuous nonlinear ODE with ``scipy.integrate.solve_ivp`` (LSODA, the usual
choice for a stiff system; the load-side elastomer mode is at ≈ 4.4e3 rad/s) piecewise over each
1 ms input step, since the input is discontinuous there. Both are compared against a tight
reference (Radau, rtol 1e-10) on the first half second to show they compute the same thing.

Usage: ``python bench/simulate.py [--duration 100] [--baseline-duration 10] [--smoke]``
(``--smoke``: 2 s twin, 0.1 s baseline and reference; tests/test_bench_smoke.py). The baseline is
run on ``--baseline-duration`` seconds and its time scaled linearly to the full duration (its
cost per step is constant); the project's method runs the full duration. Last line:
``speedup: <baseline time / twin time>``.
"""

# smoke: slow (its --smoke run took 4.9 s of CPU, interpreter start included: issue 23's fast set)
from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.integrate import solve_ivp

from sysid.models import DriveModel
from sysid.simulate import simulate

DT = 1e-3


def torque_input(t: np.ndarray) -> np.ndarray:
    return 0.02 * np.sin(2 * np.pi * 0.7 * t) + 0.012 * np.sin(2 * np.pi * 5.3 * t) + 0.004


def baseline(model: DriveModel, duration: float, *, method: str = "LSODA", rtol: float = 1e-6,
             atol: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """Piecewise solve_ivp over each held input step; returns (t, omega_m)."""
    plant = model.linear_plant()
    A, B = plant.A, plant.B
    iw = plant.index("omega_m")
    friction = model.friction
    n = int(round(duration / DT))
    t = DT * np.arange(n)
    u = torque_input(t)
    x = np.zeros(A.shape[0])
    omega = np.empty(n)

    def rhs(_, x, tau):
        # the non-viscous friction torque is the input tau_f (B's column already opposes motion);
        # the baseline has no stick rule, so the sign is smoothed, tanh(ω/1e-3 rad/s), the usual
        # plain-ODE choice (a hard sign makes the solver chatter through every zero crossing)
        w = x[iw]
        tau_f = float(friction.F_vs * np.tanh(w / 1e-3))
        return A @ x + B[:, 0] * tau + B[:, 2] * tau_f

    for k in range(n):
        omega[k] = x[iw]
        sol = solve_ivp(rhs, (t[k], t[k] + DT), x, method=method, args=(u[k],), rtol=rtol,
                        atol=atol)
        x = sol.y[:, -1]
    return t, omega


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=100.0)
    ap.add_argument("--baseline-duration", type=float, default=10.0)
    ap.add_argument("--smoke", action="store_true",
                    help="2 s twin, 0.1 s baseline: the code path in seconds")
    args = ap.parse_args(argv)
    if args.smoke:
        args.duration, args.baseline_duration = 2.0, 0.1
    model = DriveModel.thesis()

    t0 = time.perf_counter()
    sim = simulate(model, duration=args.duration, dt=DT, tau_m=torque_input)
    twin_time = time.perf_counter() - t0
    print(f"twin (exact ZOH, 1 ms): {args.duration:g} s simulated in {twin_time:.2f} s")

    t0 = time.perf_counter()
    _, omega_b = baseline(model, args.baseline_duration)
    base_part = time.perf_counter() - t0
    base_time = base_part * args.duration / args.baseline_duration
    print(f"baseline (solve_ivp LSODA per step): {args.baseline_duration:g} s in "
          f"{base_part:.2f} s -> {base_time:.1f} s for {args.duration:g} s")

    # accuracy on the first second against a tight reference
    ref_s = min(0.5, args.baseline_duration)
    _, omega_ref = baseline(model, ref_s, method="Radau", rtol=1e-9, atol=1e-12)
    n = omega_ref.size
    scale = np.max(np.abs(omega_ref))
    err_twin = np.max(np.abs(sim.omega_m_true[:n] - omega_ref)) / scale
    err_base = np.max(np.abs(omega_b[:n] - omega_ref)) / scale
    print(f"max |omega_m error| / max|omega_m| over {ref_s:g} s: twin {err_twin:.2e}, "
          f"baseline {err_base:.2e}")
    print(f"speedup: {base_time / twin_time:.1f}")


if __name__ == "__main__":
    main()
