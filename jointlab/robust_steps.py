"""The robust gate of ``jointlab check --confidence C`` / ``--worst-case`` (docs/robust.md).

Every check row of the nominal check gets ``nominal`` (its nominal achieved value), ``bound``
(the value the gate compares with the requirement), ``p_pass`` (the Monte Carlo probability that
the spec holds; None where the spec is not sampled) and ``method``; ``pass`` becomes the robust
verdict (``nominal_pass`` keeps the nominal one). With ``--confidence C`` a spec passes when its
one-sided C bound holds (``min``: the (1 - C) quantile >= required; ``max``: the C quantile <=
required; ``range``: both; ``stable``: P(stable) >= C). With ``--worst-case`` the bound is the
worst value over the box. The three methods and the data of the report go to ``robust.json``
(a :class:`design.drive.robust.artifact.RobustArtifact`).

May import: control, numpy, scipy, :mod:`design.drive.artifacts`, :mod:`design.drive.plant`,
:mod:`design.drive.robust`, :mod:`design.drive.robust.artifact`,
:mod:`design.drive.robust.loops`,
:mod:`design.drive.robust.uncertainty`, :mod:`design.drive.routh_region`, :mod:`sysid.serial`
and the standard library.
"""

from __future__ import annotations

import dataclasses
import math
import re
import time
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from design.drive.artifacts import CheckRow
from design.drive.plant import DEFAULT_OPTIONS, PIGains
from design.drive.robust import linearised, montecarlo, worstcase
from design.drive.robust.artifact import RobustArtifact
from design.drive.robust.loops import LoopSetup, bode_responses
from design.drive.robust.uncertainty import uncertain_model
from sysid.serial import plain

#: the box half-width of the identified parameters, in standard deviations (log scale)
BOX_SIGMA = 3.0
_BODE = {"speed": np.logspace(0, 3.7, 120), "torque": np.logspace(-1, 2.9, 120)}


@dataclass(frozen=True)
class RobustOptions:
    """The gate's settings from the command line."""

    confidence: float | None = None
    worst_case: bool = False
    samples: int = 2000
    seed: int = 0
    scheduler: str | None = None

    @property
    def active(self) -> bool:
        return self.confidence is not None or self.worst_case

    @property
    def level(self) -> float:
        return 0.95 if self.confidence is None else float(self.confidence)


def project_options(project) -> RobustOptions | None:
    """The gate of ``jointlab run`` from the project's ``[design.robust]`` (None without it): a
    one-sided bound at ``confidence`` (0.95) from ``samples`` (200) draws, seed ``seed`` (0),
    evaluated in the drive worker itself (``serial``: the run already has its processes)."""
    table = project.design.get("robust")
    if table is None:
        return None
    return RobustOptions(confidence=float(table.get("confidence", 0.95)),
                         samples=int(table.get("samples", 200)), seed=int(table.get("seed", 0)),
                         scheduler="serial")


_ROW = re.compile(r"^(?P<base>[a-z_]+)(?: \((?P<tag>continuous|discrete)\))?$")
_METRIC = {"phase_margin": "phase_margin_deg", "overshoot": "overshoot",
           "settling_time": "settling_time_s", "crossover_frequency": "crossover_first_rad_s",
           "bandwidth": "bandwidth_rad_s", "stable": "stability_degree"}


def _row_key(row: CheckRow) -> str | None:
    """The verdict key of a speed/torque check row (None: not a sampled loop number)."""
    m = _ROW.match(row.name)
    if row.loop not in ("speed", "torque") or not m:
        return None
    base, tag = m["base"], m["tag"]
    if base == "routh_hurwitz":
        return f"{row.loop}.continuous.stability_degree"
    if base in _METRIC and tag:
        return f"{row.loop}.{tag}.{_METRIC[base]}"
    return None


def _per_draw(row: CheckRow, metrics: dict, setup: LoopSetup) -> np.ndarray | None:
    """The achieved value of ``row`` for every draw (stability rows: True/False)."""
    key = _row_key(row)
    if key is not None:
        v = np.asarray(metrics[key], float)
        return v > 0 if key.endswith("stability_degree") else v
    if row.loop == "speed" and row.name == "control_signal_final":
        return setup.speed_spec.max_speed_rad_s / np.asarray(metrics["speed.plant_dc_gain"])
    if row.loop == "speed" and row.name == "control_signal_initial":
        n = len(next(iter(metrics.values())))
        return np.full(n, setup.speed.k * setup.speed_spec.speed_step_rad_s)
    return None


def _passes(row: CheckRow, x: np.ndarray) -> np.ndarray:
    req, kind = row.required, row.kind
    with np.errstate(invalid="ignore"):
        if kind == "equal":
            return x == req
        x = np.asarray(x, float)
        if kind == "min":
            return x >= float(req)
        if kind == "max":
            return x <= float(req)
        return (x >= float(req[0])) & (x <= float(req[1]))


def quantile(x: np.ndarray, q: float, worst: float) -> float:
    """Order-statistic quantile (numpy's ``inverted_cdf``) with undefined values (unstable
    draws) counted as ``worst``."""
    x = np.where(np.isnan(x), worst, np.asarray(x, float))
    return float(np.quantile(x, q, method="inverted_cdf"))


def _mc_bound(row: CheckRow, x: np.ndarray, c: float):
    kind = row.kind
    if kind == "equal":
        return float(np.mean(x))
    if kind == "min":
        return quantile(x, 1 - c, -math.inf)
    if kind == "max":
        return quantile(x, c, math.inf)
    return (quantile(x, 1 - c, -math.inf), quantile(x, c, math.inf))


def _bound_passes(row: CheckRow, bound, c: float) -> bool:
    kind, req = row.kind, row.required
    if bound is None:
        return False
    if kind == "equal":
        return bool(bound >= c) if not isinstance(bound, bool) else bound == req
    if kind == "range":
        return bool(req[0] <= bound[0] and bound[1] <= req[1])
    return bool(bound >= req) if kind == "min" else bool(bound <= req)


def _bound_value(bound):
    """A bound as a check row holds it: a flag, a float (NaN: undefined, None) or a range."""
    if isinstance(bound, bool | np.bool_):
        return bool(bound)
    if isinstance(bound, tuple):
        return tuple(float(b) for b in bound)
    b = float(bound)
    return None if math.isnan(b) else b


def unsampled(row: CheckRow, *, method: str, why: str) -> CheckRow:
    """A row the Monte Carlo does not sample, in the robust table's form: its bound is its
    achieved value, ``p_pass`` None, ``method`` says what decided it (``"nominal"``; a measured
    loop's ``"measured"``, whose interval is the FRF's, not the identification's)."""
    return dataclasses.replace(row, nominal=row.achieved, nominal_pass=row.passed,
                               bound=row.achieved, method=method,
                               note=(row.note + "; " if row.note else "") + why)


def setup_for(project, specs, gains: tuple[PIGains, PIGains]) -> LoopSetup:
    sspec, tspec, _ = specs
    return LoopSetup(speed=gains[0], torque=gains[1], speed_spec=sspec, torque_spec=tspec,
                     options=DEFAULT_OPTIONS)


def apply(rows: list[CheckRow], *, model, sources, identified, setup: LoopSetup,
          options: RobustOptions, progress) -> tuple[list[CheckRow], RobustArtifact]:
    """The robust rows and the robust.json artifact."""
    t0 = time.perf_counter()
    um = uncertain_model(model, sources, identified)
    c = options.level
    progress("robust: linearised sensitivities (delta method)")
    lin = linearised.delta_method(um, setup)
    progress(f"robust: Monte Carlo, {options.samples} draws, seed {options.seed}")
    mc = montecarlo.run(um, setup, samples=options.samples, seed=options.seed,
                        scheduler=options.scheduler, bode=_BODE, progress=progress)
    wc = ks = box = None
    if options.worst_case:
        box = worstcase.make_box(um, BOX_SIGMA, lin.sensitivity)
        progress(f"robust: worst case over the box of {len(box.names)} parameters "
                 f"({2 ** len(box.names)} vertices)")
        keys: list[tuple[str, str]] = [("speed.plant_dc_gain", "min")]
        for r in rows:
            k = _row_key(r)
            if k is None:
                continue
            kinds = (("min", "max") if r.kind == "range" else
                     ("min",) if r.kind in ("min", "equal") else ("max",))
            keys += [(k, kind) for kind in kinds if (k, kind) not in keys]
        wc = worstcase.worst_values(um, setup, box, keys)
        progress("robust: Kharitonov / edge theorem on the continuous torque loop")
        ks = worstcase.robust_stability_torque(um, setup, box)
    out_rows = []
    for r in rows:
        x = _per_draw(r, mc.metrics, setup)
        if x is None:
            out_rows.append(unsampled(r, method="nominal",
                                      why="not sampled: checked on the nominal model only"))
            continue
        p_pass = float(np.mean(_passes(r, x)))
        if _row_key(r) is None and bool(np.all(x == x[0])):
            # k·ω_step, ω_max/G_ω(0): no uncertain parameter enters (every draw the same)
            bound, method = float(x[0]), "exact (no uncertain parameter)"
        elif options.worst_case:
            bound, method = _wc_bound(r, wc, ks, setup)
        else:
            bound, method = _mc_bound(r, x, c), f"monte_carlo(n={options.samples}, c={c:g})"
        out_rows.append(dataclasses.replace(
            r, nominal=r.achieved, nominal_pass=r.passed, bound=_bound_value(bound),
            p_pass=p_pass, method=method, passed=_bound_passes(r, bound, c)))
    data = _artifact(um, lin, mc, wc, ks, box, rows, setup, options)
    data["checks"] = [r.to_dict() for r in out_rows]
    data["routh_region"] = routh_band(um, setup, mc.values[:24])
    nom = bode_responses([um.nominal], setup, _BODE)
    for key, entry in data["bode"].items():
        H = nom[key][0]
        entry["nominal_mag"] = plain(20 * np.log10(np.abs(H)))
        entry["nominal_phase"] = plain(np.degrees(np.unwrap(np.angle(H))))
    progress(f"robust: done in {time.perf_counter() - t0:.1f} s ({mc.scheduler})")
    # the JSON-plain pieces read into their records (the one converter's rule for inf and NaN)
    artifact = RobustArtifact.from_dict(
        {"artifact": RobustArtifact.ARTIFACT, "version": RobustArtifact.VERSION, **data})
    return out_rows, artifact


#: scan points of the band's rows, one per decade of (1e-12, 1] i_max: the cells between the
#: exact crossing candidates (design.drive.routh_region) are only split by them, and each
#: boundary is polished by Brent's method to 1e-10; 48 points moved the band by <= 1.01e-10
#: relative (the Brent bracket), at 4x the cells' eigenvalue work (docs/benchmarks.md)
_BAND_SCAN = 13


def routh_band(um, setup: LoopSetup, draws: np.ndarray) -> dict[str, Any]:
    """The (k, i) stability region of the continuous torque PI (Routh, Section 5.3.2) for the
    nominal drive and its band over ``draws`` (the parameter-induced boundary band)."""
    import control as ct
    import scipy.signal

    from design.drive.robust.loops import torque_loops
    from design.drive.routh_region import pi_characteristic_polynomial, stability_region

    ks = np.unique(np.concatenate([np.logspace(0, 2, 13), [setup.torque.k]]))
    rows = np.vstack([um.nominal_values, draws])
    Lc, _ = torque_loops(um.models(rows), setup)
    A, B, C, D = Lc[1]
    curves = []
    for j in range(len(rows)):
        num, den = scipy.signal.ss2tf(A[j], B[j], C[j], D[j])
        char = pi_characteristic_polynomial(ct.tf(num[0], den))
        # only the region is read here: no per-cell Routh cross-check
        region = stability_region(char, ks, i_max=1e5, n_scan=_BAND_SCAN, check_routh=False)
        curves.append([np.nan if v is None else v for v in region.i_upper])  # None: no stable i
    curves = np.array(curves, float)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # a k with no stable i: all NaN
        lo, hi = np.nanmin(curves[1:], axis=0), np.nanmax(curves[1:], axis=0)
    return plain({"k": ks, "nominal": curves[0], "band_min": lo,
                       "band_max": hi, "n_drives": len(rows) - 1,
                       "gains": setup.torque.to_dict()})


def _wc_bound(r: CheckRow, wc: dict, ks: dict, setup: LoopSetup):
    key = _row_key(r)
    method = "worst_case(vertices+optimisation)"
    if key is None:                    # control_signal_final: the smallest G_omega(0)
        return setup.speed_spec.max_speed_rad_s / wc["speed.plant_dc_gain|min"].value, method
    if r.kind == "equal":
        if key == "torque.continuous.stability_degree":
            return ks["verdict"] != "unstable in the box", ks["method"]
        v = wc[key + "|min"].value
        return bool(np.isfinite(v) and v > 0), method
    if r.kind == "range":
        return (wc[key + "|min"].value, wc[key + "|max"].value), method
    return wc[key + ("|min" if r.kind == "min" else "|max")].value, method


def _artifact(um, lin, mc, wc, ks, box, rows, setup, options) -> dict[str, Any]:
    qs = (0.05, 0.25, 0.5, 0.75, 0.95)
    c = options.level
    metrics = {}
    for key, v in mc.metrics.items():
        v = np.asarray(v, float)
        fin = v[np.isfinite(v)]
        lo_l, hi_l = (lin.interval(key, 2 * c - 1) if key in lin.stderr else (None, None))
        metrics[key] = {
            "nominal": lin.nominal.get(key), "linearised_stderr": lin.stderr.get(key),
            "linearised_interval": [lo_l, hi_l],
            "sensitivity": dict(zip(lin.names, lin.sensitivity[key].tolist(), strict=True)),
            "quantiles": {str(q): (float(np.quantile(fin, q, method="inverted_cdf"))
                                   if fin.size else None) for q in qs},
            "mc_interval": ([float(np.quantile(fin, 1 - c, method="inverted_cdf")),
                             float(np.quantile(fin, c, method="inverted_cdf"))]
                            if fin.size else [None, None]),
            "n_defined": int(fin.size)}
    hist = {}
    for loop, tag in (("speed", "continuous"), ("speed", "discrete"), ("torque", "continuous"),
                      ("torque", "discrete")):
        hist[f"{loop}.{tag}"] = {m: [float(x) for x in mc.metrics[f"{loop}.{tag}.{m}"]
                                     if np.isfinite(x)]
                                 for m in ("phase_margin_deg", "crossover_first_rad_s")}
    bode = {}
    for loop, w in _BODE.items():
        for tag in ("continuous", "discrete"):
            k = f"{loop}.{tag}.bode"
            n = len(mc.bode[k + ".mag_min"])
            bode[f"{loop}.{tag}"] = {"omega": w[:n].tolist(),
                                     **{s: mc.bode[f"{k}.{s}"].tolist() for s in
                                        ("mag_min", "mag_max", "phase_min", "phase_max")}}
    return plain({
        "confidence": c, "mode": "worst_case" if options.worst_case else "confidence",
        "uncertainty": um.to_dict(),
        "monte_carlo": {"samples": options.samples, "seed": options.seed,
                        "scheduler": mc.scheduler, "workers": mc.n_workers,
                        "wall_time_s": mc.wall_time_s},
        "metrics": metrics, "histograms": hist, "bode": bode,
        "box": box.to_dict() if box else None,
        "worst_case": {k: v.to_dict() for k, v in wc.items()} if wc else None,
        "robust_stability_torque": ks,
        "gains": {"speed": setup.speed.to_dict(), "torque": setup.torque.to_dict()},
        "specs": {"speed": setup.speed_spec.to_dict(), "torque": setup.torque_spec.to_dict()},
        "validity": {
            "linearised": "first order around the nominal drive: valid while each verdict "
                          "number is close to linear over the parameters' spread",
            "monte_carlo": "no linearity assumed; sampling error of a q-quantile ~ "
                           "sqrt(q(1-q)/n)/density",
            "worst_case": f"box ±{BOX_SIGMA:g}σ (log scale) of the identified parameters and "
                          "the bounds of the unidentifiable ones; vertices + local "
                          "optimisation (a found bound); Kharitonov on the coefficient hull "
                          "(sufficient) for the continuous torque loop"},
    })
