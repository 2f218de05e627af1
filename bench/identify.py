"""Gray-box fit benchmark: the project's method vs a plain solve_ivp + finite-difference baseline.

One 100 000-sample speed-loop record (100 s at 1 kHz) of the thesis drive from the twin; both
methods start from the CAD/Table 5.6 values with ±20 % bounds, fit the same parameters
(J_m, F_vd, F_vs; J_g, J_l held, as the project's identifiability step decides) on the same
outputs and the same weighted, windowed cost. The baseline simulates with
``scipy.integrate.solve_ivp`` (RK45, max_step = sample time, torque held per sample, Coulomb
friction as sign(ω)) inside ``scipy.optimize.least_squares`` with its own finite-difference
Jacobian; it is stopped at ``--budget`` seconds (default 300 s), and then its budget is its time
and its best parameters so far give its cost. Both final parameter sets are scored with the same
(exact-discretisation) cost. Last line: ``speedup: <baseline/project time> cost_ratio:
<project cost/baseline cost>``.

    python bench/identify.py [--budget 300]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.integrate
import scipy.optimize

from jointlab.synthetic import truth
from sysid.data import Log
from sysid.graybox import GrayboxFit, drive_with
from sysid.models import DriveModel
from sysid.simulate import Sensors, simulate_cascade


class Budget(Exception):
    pass


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--budget", type=float, default=300.0, help="baseline budget (s)")
    args = ap.parse_args()
    model = truth()
    rng = np.random.default_rng(5)
    t0 = time.perf_counter()
    sim = simulate_cascade(model, duration=100.0, omega_ref=lambda t: 20 * np.sign(
        np.sin(2 * np.pi * 0.5 * t)) + 5 * np.sin(2 * np.pi * 3.0 * t) + 3 * np.sin(
        2 * np.pi * 0.11 * t), sensors=Sensors(current_noise_std=0.01), rng=rng)
    log = Log.from_arrays(t=sim.t, kind="graybox", signals={
        "theta_m": sim.theta_m, "omega_m": sim.omega_m, "tau_m": sim.tau_m})
    print(f"record: {log.n_samples} samples ({time.perf_counter() - t0:.1f} s to generate)")
    cad = DriveModel.cad()
    start = dict(J_m=cad.J_m, J_g=cad.J_g, J_l=cad.J_l, F_vd=1.49e-4, F_vs=3.65e-3)

    t0 = time.perf_counter()
    fit = GrayboxFit(start=start, outputs=["theta_m", "omega_m"]).fit(log)
    t_project = time.perf_counter() - t0
    lam_p = fit.lam_
    weights = fit.weights_
    rec = fit.records_[0]
    base = fit.base_
    free = [i for i, n in enumerate(("J_m", "J_g", "J_l", "F_vd", "F_vs")) if n not in fit.held_]

    def score(lam):
        r = fit._residuals(np.asarray(lam), [rec], base, fit.outputs_, weights)
        return float(np.mean(r ** 2))

    cost_p = score(lam_p)
    print(f"project: {t_project:.2f} s, cost {cost_p:.6g}, lambda {lam_p.tolist()}")

    # ---- baseline
    lam0 = np.array(list(start.values()))
    dt = rec.dt
    tau = rec.tau
    n = tau.size
    t_grid = np.arange(n) * dt
    deadline = time.perf_counter() + args.budget
    best = {"lam": lam0.copy(), "cost": np.inf}

    def simulate_ivp(lam):
        lin = drive_with(base, lam).linear_plant(model="two_mass")
        A, B = lin.A, lin.B
        iw = lin.states.index("omega_m")
        F_vs = lam[4]

        def rhs(t, x):
            if time.perf_counter() > deadline:
                raise Budget
            k = min(int(t / dt), n - 1)
            return A @ x + B[:, 0] * tau[k] - B[:, 2] * (-F_vs * np.sign(x[iw]))

        sol = scipy.integrate.solve_ivp(rhs, (0.0, t_grid[-1]), rec.x0, t_eval=t_grid,
                                        max_step=dt, rtol=1e-6, atol=1e-9)
        th = sol.y[lin.states.index("theta_m")]
        om = np.empty_like(th)
        om[1:] = np.diff(th) / dt
        om[0] = rec.x0[1]
        return th, om

    def resid(z):
        lam = lam0.copy()
        lam[free] = np.exp(z)
        th, om = simulate_ivp(lam)
        e_th = (rec.y["theta_m"] - rec.y["theta_m"][rec.windows]) - (th - th[rec.windows])
        e_om = rec.y["omega_m"] - om
        r = np.concatenate([weights["theta_m"] * e_th, weights["omega_m"] * e_om])
        c = float(np.mean(r ** 2))
        if c < best["cost"]:
            best.update(lam=lam.copy(), cost=c)
        return r

    z0 = np.log(lam0[free])
    lb, ub = np.log(lam0[free] * 0.8), np.log(lam0[free] * 1.2)
    t0 = time.perf_counter()
    status = "converged"
    try:
        scipy.optimize.least_squares(resid, z0, bounds=(lb, ub), method="trf",
                                     x_scale="jac")
        t_base = time.perf_counter() - t0
    except Budget:
        t_base = args.budget
        status = f"stopped at the {args.budget:.0f} s budget"
    cost_b = score(best["lam"])  # the start when no baseline simulation finished
    print(f"baseline: {t_base:.2f} s ({status}), cost {cost_b:.6g}, lambda "
          f"{best['lam'].tolist()}")
    print(f"speedup: {t_base / t_project:.3g} cost_ratio: {cost_p / cost_b:.3g}")


if __name__ == "__main__":
    main()
