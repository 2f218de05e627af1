"""Tuning benchmark (issue 21): the tuner (:func:`design.drive.tune.tune_speed`, casadi/IPOPT
with grid exchange and check's pole verdict) against a brute-force 200 × 200 (k, i) grid and
scipy's SLSQP from the same start, on one problem with exactly the same constraints.

The problem: the speed PI of datasets/examples/encoder_resonance (a drive whose measured FRF
shows a resonance its model lacks) maximising the integral gain ``i`` (MIGO) subject to

- max|S| <= 2 on the model, continuous and discrete, on the tuner's dense verification grid
  (9000 and 7000 log-spaced points, the loop's filters in);
- max|S| <= 2 on each of the ``--robust`` scenarios: the 24 faces of the ±3σ box and 200
  Monte Carlo draws (seed 0) of the identification's uncertainty
  (:func:`jointlab.tune_steps.robust_draws`), each on the tuner's coarse grid (120 points per
  loop);
- ``|1 + C Ĝ| - |C| κ std >= 1/2`` on every line of the example's measured FRF (its 95 %
  discs);
- the initial control signal ``k ω_step`` within the actuator limit;
- both nominal closed loops stable (poles).

The phase and gain margins and the time-domain specs (which ``jointlab tune`` adds through
its margin lenses and the bisection on check's verdict) are relaxed here: they are not
functions of the (k, i) grid a brute force can share row for row.

- **ours**: ``tune_speed`` end to end (the scenario and dense responses, the NLP rounds, the
  pole verdict), CPU seconds (``time.process_time``).
- **grid**: every (k, i) of 200 × 200 over ``k ∈ [0.1, 2]·k₀``, ``i ∈ [0.2, 2]·i₀`` (the start
  ``(k₀, i₀)`` is the thesis-style design, :func:`design.drive.loops.design_speed`) checked on
  all rows at once: ``|1 + k a + i b|²`` is a quadratic form in (k, i), so each block of gain
  pairs is one matrix product with the rows' six coefficients; the best feasible by ``i``
  whose nominal loops are stable.
- **SLSQP**: from the start, the same rows as one vector constraint with its exact Jacobian.

For each: objective ``i``, the largest violation of any row (``1/Ms − (|1 + L| − disc)``,
negative when every row holds with room), the CPU seconds. Last line:
``objective_ratio: <ours / grid best> seconds: <ours' CPU s>``.

    python bench/tune.py [--smoke]

``--smoke``: 10 draws, a 20 × 20 grid and no SLSQP (the same code paths in about ten seconds
of CPU, so it runs with the slow tests).
"""
# smoke: slow

from __future__ import annotations

import argparse
import dataclasses
import math
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import control as ct
import numpy as np
from scipy.optimize import minimize

from design.drive.filters import filter_system
from design.drive.loops import design_speed, speed_loops, speed_plant_discrete
from design.drive.plant import DEFAULT_OPTIONS, PIGains, speed_plant
from design.drive.responses import freqresp
from design.drive.tune import tune_speed
from jointlab import pipeline, tune_steps
from jointlab.design_model import drive_model_for_design
from jointlab.design_steps import loop_specs
from jointlab.export_steps import read_identified

EXAMPLE = Path(__file__).resolve().parent.parent / "datasets" / "examples" / "encoder_resonance"
MS = 2.0
#: the tuner's grids (design.drive.tune): dense verification and per-scenario coarse
DENSE = (9000, 7000)
COARSE = 120


@dataclass(frozen=True)
class Rows:
    """Constraint rows ``|1 + k a + i b| − |k c + i d| >= 1/Ms`` (``c``, ``d`` None: no
    disc)."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray | None = None
    d: np.ndarray | None = None


def _model_rows(model, spec, w_c, w_d) -> list[Rows]:
    """The PI's plant with the loop's filters, L = k a + i b: continuous ``k + i/s``, discrete
    backward Euler ``k + i T z/(z − 1)`` (design.drive.sampled.discrete_pi)."""
    T = spec.sample_time_s
    Pc = freqresp(speed_plant(model, load="free", options=DEFAULT_OPTIONS), w_c)
    Pd = freqresp(speed_plant_discrete(model, spec=spec, options=DEFAULT_OPTIONS), w_d)
    if spec.filters:
        Pc = Pc * freqresp(filter_system(spec.filters), w_c)
        Pd = Pd * freqresp(filter_system(spec.filters, dt=T), w_d)
    z = np.exp(1j * w_d * T)
    return [Rows(Pc, Pc / (1j * w_c)), Rows(Pd, Pd * T * z / (z - 1.0))]


def _grids(T: float, n_c: int, n_d: int) -> tuple[np.ndarray, np.ndarray]:
    return (np.logspace(-1, math.log10(10 * math.pi / T), n_c),
            np.logspace(-1, math.log10(math.pi / T) - 1e-6, n_d))


def _measured_rows(line, spec) -> Rows:
    T = spec.sample_time_s
    w = np.asarray(line.omega, float)
    z = np.exp(1j * w * T)
    F = np.ones_like(z) if not spec.filters else freqresp(filter_system(spec.filters, dt=T), w)
    beta = T * z / (z - 1.0)
    r = np.abs(F) * np.asarray(line.radius, float)
    return Rows(F * line.G, F * beta * line.G, r + 0j, r * beta)


def _quadratic(a: np.ndarray, b: np.ndarray, *, shift: bool = True) -> np.ndarray:
    """Coefficients of ``|1 + k a + i b|²`` (``shift`` False: of ``|k a + i b|²``) on the
    basis ``(1, k, i, k², i², k i)``: 6 × rows."""
    z = np.zeros(a.size)
    return np.vstack([np.ones(a.size) if shift else z, 2 * a.real if shift else z,
                      2 * b.real if shift else z, np.abs(a) ** 2, np.abs(b) ** 2,
                      2 * (a * b.conj()).real])


def worst_margins(rows: list[Rows], k: np.ndarray, i: np.ndarray, *, block: int = 64
                  ) -> np.ndarray:
    """Per gain pair: the smallest ``|1 + L| − disc`` over every row (vectorised brute force,
    ``block`` pairs per matrix product)."""
    Q = np.hstack([_quadratic(r.a, r.b) for r in rows if r.c is None])
    discs = [(_quadratic(r.a, r.b), _quadratic(r.c, r.d, shift=False))
             for r in rows if r.c is not None]
    k, i = np.asarray(k, float).ravel(), np.asarray(i, float).ravel()
    X = np.column_stack([np.ones_like(k), k, i, k * k, i * i, k * i])
    out = np.empty(k.size)
    for s in range(0, k.size, block):
        x = X[s:s + block]
        m = np.sqrt(np.maximum(np.min(x @ Q, axis=1), 0.0))
        for qa, qr in discs:
            gap = np.sqrt(np.maximum(x @ qa, 0.0)) - np.sqrt(np.maximum(x @ qr, 0.0))
            m = np.minimum(m, gap.min(axis=1))
        out[s:s + block] = m
    return out


def _stable(model, spec, gains: PIGains) -> bool:
    """Both nominal closed loops stable: their poles."""
    for L in speed_loops(model, gains, spec=spec):
        p = np.asarray(ct.feedback(L, 1).poles(), complex)
        if (np.any(np.abs(p) >= 1) if L.dt else np.any(p.real >= 0)):
            return False
    return True


def _problem(smoke: bool):
    project = pipeline.load(EXAMPLE / "project.toml")
    with tempfile.TemporaryDirectory() as tmp:
        ident = read_identified(pipeline.identify(project, out=Path(tmp)), project)
    model, _ = drive_model_for_design(project, ident)
    spec = loop_specs(project)[0]
    # the start: the thesis-style design on the project's own specs (as jointlab tune)
    start = design_speed(model, spec=spec)
    # the |S| problem: margins and time-domain specs relaxed (see the module docstring)
    spec = dataclasses.replace(spec, phase_margin_deg=-math.inf, gain_margin_min_db=None,
                               overshoot_max=math.inf, settling_time_max_s=math.inf,
                               bandwidth_max_rad_s=math.inf, modulus_margin_max=None)
    line = tune_steps._measured_lines(ident, "speed")[0]
    draws = tune_steps.robust_draws(project, ident, samples=10 if smoke else 200)
    return model, spec, start, line, draws


def _rows(model, spec, line, draws) -> list[Rows]:
    T = spec.sample_time_s
    rows = _model_rows(model, spec, *_grids(T, *DENSE))
    w_c, w_d = _grids(T, COARSE, COARSE)
    for m in draws:
        rows += _model_rows(m, spec, w_c, w_d)
    return rows + [_measured_rows(line, spec)]


def _slsqp(rows: list[Rows], start: PIGains, k_max: float):
    """SLSQP on ``x = (k/k₀, i/i₀)``: ``|1 + L| − disc − 1/Ms >= 0`` on every row, with the
    exact Jacobian."""
    A = np.concatenate([r.a for r in rows]) * start.k
    B = np.concatenate([r.b for r in rows]) * start.i
    C = np.concatenate([np.zeros(r.a.size) if r.c is None else r.c for r in rows]) * start.k
    D = np.concatenate([np.zeros(r.a.size) if r.d is None else r.d for r in rows]) * start.i

    def parts(x):
        S = 1 + x[0] * A + x[1] * B
        R = x[0] * C + x[1] * D
        return S, np.abs(S), R, np.abs(R)

    def fun(x):
        _S, s, _R, r = parts(x)
        return s - r - 1 / MS

    def jac(x):
        S, s, R, r = parts(x)
        rs = np.where(r > 0, r, 1.0)
        return np.column_stack([(S.conj() * A).real / s - (R.conj() * C).real / rs,
                                (S.conj() * B).real / s - (R.conj() * D).real / rs])

    res = minimize(lambda x: -x[1], [1.0, 1.0], jac=lambda x: np.array([0.0, -1.0]),
                   method="SLSQP", bounds=[(1e-3, k_max / start.k), (1e-3, 1e3)],
                   constraints=[{"type": "ineq", "fun": fun, "jac": jac}],
                   options={"maxiter": 200, "ftol": 1e-10})
    return PIGains(start.k * res.x[0], start.i * res.x[1]), res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--smoke", action="store_true")
    args = ap.parse_args()
    n = 20 if args.smoke else 200
    model, spec, start, line, draws = _problem(args.smoke)
    k_max = 1.0 / spec.speed_step_rad_s      # duty actuation: |u| <= 1
    print(f"problem: {EXAMPLE.name}, speed PI, max|S| <= {MS:g} on the model, "
          f"{len(draws)} scenarios and {line.omega.size} measured lines; start k = "
          f"{start.k:.6g}, i = {start.i:.6g}")

    t0 = time.process_time()
    ours = tune_speed(model, spec=spec, ms_max=MS, start=start, measured=[line],
                      scenarios=draws, bisections=0)
    ours_s = time.process_time() - t0
    t1 = time.process_time()
    rows = _rows(model, spec, line, draws)
    print(f"rows: {sum(r.a.size for r in rows)} (built once in {time.process_time() - t1:.2f} s "
          "CPU, shared by the grid and SLSQP, not in their times)")

    def violation(g: PIGains) -> float:
        return float(1 / MS - worst_margins(rows, np.array([g.k]), np.array([g.i]))[0])

    print(f"ours (tune_speed, IPOPT): i = {ours.gains.i:.6g}, k = {ours.gains.k:.6g}, "
          f"violation {violation(ours.gains):+.2e}, {ours_s:.2f} s CPU "
          f"({ours.iterations} iterations, {ours.rounds} rounds)")

    t1 = time.process_time()
    K, Ii = np.meshgrid(start.k * np.linspace(0.1, 2.0, n), start.i * np.linspace(0.2, 2.0, n))
    m = worst_margins(rows, K, Ii)
    ok = (m >= 1 / MS) & (K.ravel() <= k_max)
    best = None
    for j in np.flatnonzero(ok)[np.argsort(-Ii.ravel()[ok])]:
        g = PIGains(float(K.ravel()[j]), float(Ii.ravel()[j]))
        if _stable(model, spec, g):
            best = g
            break
    grid_s = time.process_time() - t1
    if best is None:
        raise SystemExit(f"grid {n}x{n}: no feasible gains in the box; widen it")
    print(f"grid {n}x{n}: i = {best.i:.6g}, k = {best.k:.6g}, violation "
          f"{violation(best):+.2e}, {grid_s:.2f} s CPU ({int(ok.sum())} feasible pairs)")
    if not args.smoke:
        t2 = time.process_time()
        g, res = _slsqp(rows, start, k_max)
        sl_s = time.process_time() - t2
        print(f"SLSQP: i = {g.i:.6g}, k = {g.k:.6g}, violation {violation(g):+.2e}, "
              f"{sl_s:.2f} s CPU ({res.nit} iterations: {res.message}; stable "
              f"{_stable(model, spec, g)})")
    print(f"objective_ratio: {ours.gains.i / best.i:.4f} seconds: {ours_s:.2f}")


if __name__ == "__main__":
    main()
