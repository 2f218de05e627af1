"""Which error metric is Table 2.5's "LMS error"? (thesis Section 2.3.3, eqs. 2.25-2.26)

For every candidate reading (spline type and end conditions, sampling of the residual, the
statistic, the target) this prints, per m, the metric at Table 2.5's printed knots divided by the
printed LMS value, with the range over the knots' 3-decimal rounding box
(:func:`design.muscle.spline_evidence.rounding_band`); ``*`` marks a printed value inside that
range. Column ``m6@T2.6`` evaluates m = 6 at the unrounded knots recovered from Table 2.6's
coefficients (:func:`~design.muscle.spline_evidence.knots_from_table_2_6`), whose 1-sigma
uncertainty, propagated from the 2-decimal rounding of the coefficients, is printed first.

A reading reproduces the table when every row is inside its band. The last line is
``consistent: <number of such readings> tried: <number tried>``. Runs in a few seconds;
``--smoke`` (tests/test_bench_smoke.py) evaluates the first three readings only.
"""

# smoke: slow (its --smoke run took 2.7 s of CPU, interpreter start included: issue 23's fast set)
from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from scipy.interpolate import (  # noqa: E402
    Akima1DInterpolator,
    CubicSpline,
    LSQUnivariateSpline,
    PchipInterpolator,
)

from design.muscle.curves import GAUSS_C, SPLINE_X0, SPLINE_XM, TABLE_2_5, TABLE_2_6, SplineCurve  # noqa: E402,E501
from design.muscle.spline_evidence import knots_from_table_2_6, rounding_band  # noqa: E402


def target(x, c=GAUSS_C, w=0.5):
    return np.exp(c * np.abs((x - 1.0) / w) ** 3)


def interpolant(kind, c=GAUSS_C, w=0.5, zero_ends=False):
    """knots -> callable spline of the given kind through the target at the knots."""
    def build(knots, x_data=None, y_data=None):
        xs = np.concatenate([[SPLINE_X0], knots, [SPLINE_XM]])
        ys = target(xs, c, w)
        if zero_ends:
            ys[[0, -1]] = 0.0
        if kind == "pchip":
            return PchipInterpolator(xs, ys)
        if kind == "akima":
            return Akima1DInterpolator(xs, ys)
        if kind == "makima":
            return Akima1DInterpolator(xs, ys, method="makima")
        if kind == "linear":
            return lambda q: np.interp(q, xs, ys)
        if kind == "lsq":  # least-squares cubic spline on these knots, not an interpolant
            return LSQUnivariateSpline(x_data, y_data, knots, k=3)
        if kind == "clamped-exact":  # end slopes of the Gaussian itself (~1e-4)
            d = 3 * abs(c) * 0.75 ** 2 / w * target(SPLINE_X0, c, w) * np.array([1.0, -1.0])
            return CubicSpline(xs, ys, bc_type=((1, d[0]), (1, d[1])))
        bc = {"clamped": "clamped", "natural": "natural", "not-a-knot": "not-a-knot",
              "clamped/natural": ((1, 0.0), (2, 0.0)),
              "natural/clamped": ((2, 0.0), (1, 0.0))}[kind]
        return CubicSpline(xs, ys, bc_type=bc)
    return build


def metric(kind="clamped", n=1000, ends=True, a=SPLINE_X0, b=SPLINE_XM, stat="rms",
           c=GAUSS_C, w=0.5, zero_ends=False):
    x = np.linspace(a, b, n) if ends else np.linspace(a, b, n + 2)[1:-1]
    y = target(x, c, w)
    build = interpolant(kind, c, w, zero_ends)

    def f(knots):
        s = build(np.asarray(knots, dtype=float), x, y)
        inside = (x >= SPLINE_X0) & (x <= SPLINE_XM)
        r = y - np.where(inside, s(np.clip(x, SPLINE_X0, SPLINE_XM)), 0.0)
        if stat == "rms":
            return float(np.sqrt(np.mean(r * r)))
        if stat == "rms n-1":
            return float(np.sqrt(np.sum(r * r) / (r.size - 1)))
        if stat == "std":
            return float(np.std(r, ddof=1))
        if stat == "mae":
            return float(np.mean(np.abs(r)))
        if stat == "continuous L2":  # trapezoid of r^2 over [a, b], as an RMS
            return float(np.sqrt(np.trapezoid(r * r, x) / (b - a)))
        raise ValueError(stat)
    return f


CANDIDATES = {
    "clamped, 1000 pts incl. ends (ours)": {},
    **{f"{k}, 1000 pts": {"kind": k} for k in
       ("clamped-exact", "natural", "not-a-knot", "clamped/natural", "natural/clamped", "pchip",
        "akima", "makima", "linear", "lsq")},
    "clamped, end values 0": {"zero_ends": True},
    **{f"clamped, {n} pts{'' if e else ' excl. ends'}": {"n": n, "ends": e}
       for n in (30, 40, 45, 50, 100, 101, 999, 1001, 10000) for e in (True, False)},
    "clamped, 1000 pts excl. ends": {"ends": False},
    "clamped, continuous L2 (20001 pts)": {"n": 20001, "stat": "continuous L2"},
    **{f"clamped, sampled on [{a}, {2 - a:g}]": {"a": a, "b": 2 - a}
       for a in (0.0, 0.2, 0.24, 0.26, 0.3, 0.5)},
    **{f"clamped, statistic {s}": {"stat": s} for s in ("rms n-1", "std", "mae")},
    **{f"clamped, c = {c}": {"c": c} for c in (-2.99, -3.0)},
    **{f"clamped, w = {w}": {"w": w} for w in (0.499, 0.501)},
}


def covariance_of_table_2_6_knots(knots):
    """1-sigma of the knots fitted to Table 2.6: coefficient rounding is uniform within ±0.005
    (sigma 0.01/sqrt(12)), propagated through the Jacobian of the 24 coefficients."""
    k0 = np.asarray(knots)
    free = np.flatnonzero(~np.isclose(k0, 1.0))
    cols = []
    for i in free:
        e = np.zeros_like(k0)
        e[i] = 1e-6
        cols.append((np.array(SplineCurve.clamped(k0 + e).power_coefficients())
                     - np.array(SplineCurve.clamped(k0 - e).power_coefficients())).ravel() / 2e-6)
    jac = np.array(cols).T
    return (0.01 / np.sqrt(12)) ** 2 * np.linalg.inv(jac.T @ jac), free


def main(argv: list[str] | None = None) -> None:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--smoke", action="store_true", help="the first three readings only")
    args = ap.parse_args(argv)
    candidates = dict(list(CANDIDATES.items())[:3]) if args.smoke else CANDIDATES
    t26 = knots_from_table_2_6()
    cov, free = covariance_of_table_2_6_knots(t26.knots)
    sig = np.sqrt(np.diag(cov))
    print("m = 6 knots from Table 2.6:", ", ".join(f"{k:.5f}" for k in t26.knots),
          f"(1-sigma {', '.join(f'{s:.1e}' for s in sig)}); max / rms coefficient residual "
          f"{t26.max_coefficient_residual:.4f} / {t26.rms_coefficient_residual:.4f} "
          f"(2-decimal rounding: max 0.005, rms 0.0029); {len(TABLE_2_6)} polynomials")
    print(f"{'reading':40s} " + " ".join(f"{'m' + str(m):>22s}" for m in TABLE_2_5)
          + f" {'m6@T2.6':>16s}")
    n_ok = 0
    for label, kw in candidates.items():
        f = metric(**kw)
        cells, ok = [], True
        for knots, printed in TABLE_2_5.values():
            b = rounding_band(f, knots)
            inside = b.contains(printed)
            ok &= inside
            cells.append(f"{b.value / printed:.4f}[{b.low / printed:.4f},{b.high / printed:.4f}]"
                         + ("*" if inside else " "))
        # m = 6 at the Table 2.6 knots, +-3 sigma box
        b6 = rounding_band(f, t26.knots, half_unit=float(3 * sig.max()))
        p6 = TABLE_2_5[6][1]
        in6 = b6.contains(p6)
        ok &= in6
        cells.append(f"{b6.value / p6:.4f}±{(b6.high - b6.low) / 2 / p6:.4f}"
                     + ("*" if in6 else " "))
        n_ok += ok
        print(f"{label:40s} " + " ".join(f"{c:>22s}" for c in cells) + ("  ALL" if ok else ""))
    print(f"consistent: {n_ok} tried: {len(candidates)}")


if __name__ == "__main__":
    main()
