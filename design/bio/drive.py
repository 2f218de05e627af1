"""The controllers on the drive twin (thesis Sections 5.3.3-5.4, Figs. 5.16-5.22).

The outer law runs every 6 ms inside :func:`sysid.simulate.simulate_cascade` (torque PI every
4 ms on the Tustin ECM estimate of the quantised torsion, speed PI every 1 ms on the backward
difference of the quantised motor encoder; plant discretised exactly (ZOH) at 1 ms):

* PD (eq. 5.12): ``τ_des = k_p e_p - d_p ω_L`` with k_p switched 10 → 100 at t = 5 s, d_p = 0.1
  (Section 5.4.1);
* bio-inspired (eq. 5.13): ``τ_des = [F_M,2 - F_M,1] r`` from :class:`BioController` on the
  elbow muscles with α = ϑ_L, ω = the 6 ms backward difference of ϑ_L and the GTO signal
  τ_L = -τ̂_L (the torque the environment puts on the lever is minus the elastomer torque,
  quasi-statically); K_CNS,des 3 → 25 N·m/rad at 5 s in the step test (Fig. 5.19), 3 N·m/rad
  in the disturbance tests (Figs. 5.20-5.22).

Environment: a horizontal lever (no gravity) of inertia 5e-3 kg·m² on the output. The thesis gives
no lever data. Scanning the lever inertia (docs/bio_control.md, "Chapter 5"): with the elbow's
J_arm = 0.06125 kg·m² on the drive (CASE 1 of Fig. 5.2) the PD of Section 5.4.1 (d_p = 0.1) is
almost undamped and Fig. 5.16 is not reproduced; at 5e-3 kg·m² PD behaves as in Figs. 5.16-5.18,
the bio-inspired law is stable (its GTO set-point offset is what keeps it stable: the same K_c,
B_c without it are not), and the linearised impedance comparison gives 59 and 307 rad/s against
the thesis's 60 and 300 (a match found by this scan, i.e. a fitted, not an independent, number).
Disturbances, applied by "a user" in the thesis (Fig. 5.15), are taken
from Fig. 4.9: 2 N·m at 4 rad/s (slow), 2 N·m at 40 rad/s (fast), -5 N·m pulses of 20 ms.
The twin's ``tau_l`` opposes positive load motion, so a torque ``d(t)`` on the lever is
``tau_l = -d(t)``.

May import: numpy, :mod:`design.bio.common`, :mod:`design.bio.controller`,
:mod:`design.muscle.model`, :mod:`sysid.models`, :mod:`sysid.simulate`, :mod:`sysid.serial`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from design.bio.common import Claim, Integrator, NotReproduced, Series
from design.bio.controller import BioController, BioGains
from design.muscle.model import MuscleSet, elbow
from sysid.firmware import Cascade, Measurements
from sysid.models import DriveModel
from sysid.serial import Record, plain
from sysid.simulate import Environment, Sensors, SimResult, simulate_cascade_runs

#: A run's metrics: numbers, or numbers per joint angle (keys like "+0.4").
Metrics = dict[str, float | dict[str, float]]


@dataclass(frozen=True)
class DriveExperimentConfig(Record):
    """Shared settings of the Chapter 5 experiments."""

    duration: float = 10.0
    t_switch: float = 5.0
    lever_inertia: float = 5e-3
    step_amplitude: float = 0.4
    step_duration: float = 1.25
    hold: float = -0.3
    kp_low: float = 10.0
    kp_high: float = 100.0
    d_p: float = 0.1
    k_low: float = 3.0
    k_high: float = 25.0
    slow: tuple[float, float] = (2.0, 4.0)    # amplitude N·m, rad/s
    fast: tuple[float, float] = (2.0, 40.0)
    pulse_amplitude: float = -5.0
    pulse_duration: float = 0.020
    pulses_at: tuple[float, ...] = (2.0, 4.0, 6.0, 8.0)
    gto_threshold: float = 0.3
    encoder_bits: int = 12

    def steps(self, t: float) -> float:
        k = int(math.floor(t / self.step_duration))
        return self.step_amplitude if k % 2 == 0 else -self.step_amplitude

    def reference(self, disturbance: str, t: np.ndarray) -> np.ndarray:
        """The position reference over the samples ``t``: :meth:`steps` without a
        disturbance, else the hold; the same numbers as ``steps`` per sample (the same
        division and floor)."""
        if disturbance == "none":
            even = np.floor(t / self.step_duration) % 2 == 0
            return np.where(even, self.step_amplitude, -self.step_amplitude)
        return np.full(t.shape, float(self.hold))

    def disturbance(self, kind: str) -> Callable[[np.ndarray], np.ndarray]:
        """Torque on the lever (positive direction) as a vectorised function of t."""
        if kind == "none":
            return lambda t: np.zeros_like(np.asarray(t, float))
        if kind in ("slow", "fast"):
            amp, w = getattr(self, kind)
            return lambda t: amp * np.sin(w * np.asarray(t, float))
        if kind == "pulses":
            def pulses(t):
                t = np.asarray(t, float)
                out = np.zeros_like(t)
                for tp in self.pulses_at:
                    out = np.where((t >= tp) & (t < tp + self.pulse_duration),
                                   self.pulse_amplitude, out)
                return out
            return pulses
        raise ValueError(f"unknown disturbance {kind!r}")


class BioDriveLaw:
    """``law(t, Measurements) -> τ_des`` for :func:`simulate_cascade`: the bio-inspired
    controller's net torque (eq. 5.13); keeps every sample for the report."""

    def __init__(self, controller: BioController) -> None:
        self.controller = controller
        self.samples: list = []

    def __call__(self, t: float, meas: Measurements) -> float:
        out = self.controller.step(t, meas.theta_l, meas.omega_l, -meas.tau_hat)
        self.samples.append(out)
        return out.tau_net


class SwitchedPDLaw:
    """Eq. (5.12) with k_p switched at ``t_switch`` (Section 5.4.1)."""

    def __init__(self, *, kp_low: float, kp_high: float, d_p: float, t_switch: float,
                 ref: Callable[[float], float]) -> None:
        self.kp_low, self.kp_high, self.d_p, self.t_switch, self.ref = (
            kp_low, kp_high, d_p, t_switch, ref)

    def __call__(self, t: float, meas: Measurements) -> float:
        kp = self.kp_low if t < self.t_switch else self.kp_high
        return kp * (self.ref(t) - meas.theta_l) - self.d_p * meas.omega_l


@dataclass(frozen=True)
class DriveRun(Record):
    """One experiment: figure, controller, disturbance, series, metrics and claims."""

    figure: str
    controller: str
    disturbance: str
    series: tuple[Series, ...]
    metrics: Metrics
    claims: tuple[Claim, ...]
    integrator: Integrator
    not_reproduced: tuple[NotReproduced, ...] = ()


_INTEGRATOR = Integrator("exact ZOH discretisation of the drive twin (sysid.simulate), "
                         "discrete cascade 1/4/6 ms", 1e-3, 6e-3)


def _runs(model: DriveModel, cfg: DriveExperimentConfig, plans, cascade: Cascade | None):
    """The twin runs of ``plans`` (``(law, disturbance)`` each), stepped together
    (:func:`sysid.simulate.simulate_cascade_runs`: every run the same as alone, bit for bit)."""
    def load(kind):
        dist = cfg.disturbance(kind)
        return lambda t: -dist(t)
    return simulate_cascade_runs(model, duration=cfg.duration, laws=[law for law, _ in plans],
                                 tau_l=[load(kind) for _, kind in plans],
                                 cascade=cascade or Cascade(),
                                 environment=Environment(inertia=cfg.lever_inertia),
                                 sensors=Sensors(encoder_bits=cfg.encoder_bits))


def _deviation(r, ref, lo, hi):
    m = (r.t >= lo) & (r.t < hi)
    return float(np.max(np.abs(r.theta_l_true[m] - ref[m])))


def _rise_time(r, ref, cfg, lo, hi):
    """Mean time from each step change in [lo, hi) until θ_L is within 10 % of the step
    (2·amplitude) of the new reference; a step never reached counts its whole duration."""
    times = []
    k0 = int(math.ceil(lo / cfg.step_duration - 1e-9))
    t_step = k0 * cfg.step_duration
    while t_step + cfg.step_duration <= hi + 1e-9:
        if t_step > 0:
            m = (r.t >= t_step) & (r.t < t_step + cfg.step_duration)
            close = np.abs(r.theta_l_true[m] - ref[m]) < 0.2 * cfg.step_amplitude
            idx = np.flatnonzero(close)
            times.append(float(r.t[m][idx[0]] - t_step) if idx.size else cfg.step_duration)
        t_step += cfg.step_duration
    return float(np.mean(times))


def _settled_error(r, ref, cfg, lo, hi, sign: float = 0.0):
    """Mean |θ_L - ref| over the last 20 % of every step that lies in [lo, hi) (with ``sign``
    ±1: only the steps to that side)."""
    phase = np.mod(r.t, cfg.step_duration)
    m = (r.t >= lo) & (r.t < hi) & (phase > 0.8 * cfg.step_duration)
    if sign:
        m &= np.sign(ref) == sign
    return float(np.mean(np.abs(r.theta_l_true[m] - ref[m])))


def _cycles(t: np.ndarray, period: float, lo: float, hi: float) -> list[np.ndarray]:
    """Masks of the whole periods of a periodic load that lie in [lo, hi)."""
    k0 = int(math.ceil(lo / period - 1e-9))
    return [(t >= k * period) & (t < (k + 1) * period)
            for k in range(k0, int(math.floor(hi / period + 1e-9)))]


_FIGURES = {("PD", "none"): "Fig. 5.16", ("PD", "slow"): "Fig. 5.17",
            ("PD", "fast"): "Fig. 5.18", ("bio", "none"): "Fig. 5.19",
            ("bio", "slow"): "Fig. 5.20", ("bio", "fast"): "Fig. 5.21",
            ("bio", "pulses"): "Fig. 5.22"}


def pd_experiment(model: DriveModel, disturbance: str, *,
                  config: DriveExperimentConfig | None = None,
                  cascade: Cascade | None = None) -> DriveRun:
    """Figs. 5.16 (``"none"``: ±0.4 rad steps), 5.17 (``"slow"``) and 5.18 (``"fast"``)."""
    cfg = config or DriveExperimentConfig()
    law = _pd_law(cfg, disturbance)
    return _pd_run(cfg, disturbance, _runs(model, cfg, [(law, disturbance)], cascade)[0])


def _figure(controller: str, disturbance: str) -> str:
    fig = _FIGURES.get((controller, disturbance))
    if fig is None:
        raise ValueError(f"no {controller} experiment with the disturbance {disturbance!r}")
    return fig


def _pd_law(cfg: DriveExperimentConfig, disturbance: str) -> SwitchedPDLaw:
    _figure("PD", disturbance)   # an unknown disturbance fails before the run
    if disturbance == "none":
        ref_fn = cfg.steps
    else:
        def ref_fn(t):
            return cfg.hold
    return SwitchedPDLaw(kp_low=cfg.kp_low, kp_high=cfg.kp_high, d_p=cfg.d_p,
                         t_switch=cfg.t_switch, ref=ref_fn)


def _pd_run(cfg: DriveExperimentConfig, disturbance: str, r: SimResult) -> DriveRun:
    """The PD experiment's series, metrics and claims from its twin run."""
    fig = _figure("PD", disturbance)
    ref = cfg.reference(disturbance, r.t)
    ts, T = cfg.t_switch, cfg.duration
    if disturbance == "none":
        before = _rise_time(r, ref, cfg, 0.0, ts)
        after = _rise_time(r, ref, cfg, ts, T)
        metrics = {"rise_time_kp_low_s": before, "rise_time_kp_high_s": after,
                   "settled_error_kp_low_rad": _settled_error(r, ref, cfg, 0.0, ts),
                   "settled_error_kp_high_rad": _settled_error(r, ref, cfg, ts, T)}
        claims = (Claim(f"{fig}: with k_p = 100 the lever reaches the alternating positions "
                        "faster (rise-time ratio high/low)", after / before, 1.0, "<"),
                  Claim(f"{fig}: with k_p = 10 the lever goes slowly to the positions (settled "
                        "|error| ratio low/high)", metrics["settled_error_kp_low_rad"]
                        / metrics["settled_error_kp_high_rad"], 2.0, ">"))
        missed = ()
    else:
        before = _deviation(r, ref, 1.0, ts)
        after = _deviation(r, ref, ts + 1.0, T)
        metrics = {"max_deviation_kp_low_rad": before, "max_deviation_kp_high_rad": after}
        claims = (Claim(f"{fig}: with k_p = 100 the lever keeps its position better "
                        "(max deviation ratio high/low)", after / before, 1.0, "<"),)
        missed = ()
    series = (Series.of("theta_l", "rad", r.t, r.theta_l), Series.of("theta_ref", "rad", r.t, ref),
              Series.of("tau_des", "N·m", r.t, r.tau_des),
              Series.of("tau_hat", "N·m", r.t, r.tau_hat),
              Series.of("disturbance", "N·m", r.t, cfg.disturbance(disturbance)(r.t)))
    return DriveRun(figure=fig, controller="PD (eq. 5.12)", disturbance=disturbance,
                    series=series, metrics=metrics, claims=claims, integrator=_INTEGRATOR,
                    not_reproduced=missed)


def bio_experiment(model: DriveModel, disturbance: str, *,
                   config: DriveExperimentConfig | None = None, cascade: Cascade | None = None,
                   setup: MuscleSet | None = None, gains: BioGains | None = None) -> DriveRun:
    """Figs. 5.19 (``"none"``: ±0.4 rad steps, K 3 → 25 at 5 s), 5.20 (``"slow"``), 5.21
    (``"fast"``) and 5.22 (``"pulses"``), K_CNS = 3 N·m/rad, hold at -0.3 rad."""
    cfg = config or DriveExperimentConfig()
    casc = cascade or Cascade()
    law = _bio_law(cfg, disturbance, casc, setup=setup, gains=gains)
    return _bio_run(cfg, disturbance, law, _runs(model, cfg, [(law, disturbance)], casc)[0])


def _bio_law(cfg: DriveExperimentConfig, disturbance: str, casc: Cascade, *,
             setup: MuscleSet | None = None, gains: BioGains | None = None) -> BioDriveLaw:
    _figure("bio", disturbance)  # an unknown disturbance fails before the run
    g = gains or BioGains(tau_load_min=cfg.gto_threshold)
    if disturbance == "none":
        ref_fn = cfg.steps

        def k_ref(t):
            return cfg.k_low if t < cfg.t_switch else cfg.k_high
    else:
        def ref_fn(t):
            return cfg.hold

        def k_ref(t):
            return cfg.k_low
    return BioDriveLaw(BioController(setup or elbow(), dt=casc.dt_position, alpha_ref=ref_fn,
                                     k_ref=k_ref, gains=g))


def _bio_run(cfg: DriveExperimentConfig, disturbance: str, law: BioDriveLaw,
             r: SimResult) -> DriveRun:
    """The bio-inspired experiment's series, metrics and claims from its twin run."""
    fig = _figure("bio", disturbance)
    ctrl = law.controller
    ref = cfg.reference(disturbance, r.t)
    ts_ = np.array([s.t for s in law.samples])
    kc = np.array([s.k_comp for s in law.samples])
    kd = np.array([s.k_des for s in law.samples])
    T, tsw = cfg.duration, cfg.t_switch

    def mean_in(v, lo, hi):
        m = (ts_ >= lo) & (ts_ < hi)
        return float(v[m].mean())

    if disturbance == "none":
        before = _rise_time(r, ref, cfg, 0.0, tsw)
        after = _rise_time(r, ref, cfg, tsw, T)
        k_after = mean_in(kc, tsw + 1.0, T)
        lin = ctrl.lin
        k_full = {f"{a:+.1f}": lin.coefficients(a, 0.0).stiffness((1.0, 1.0))
                  for a in (-cfg.step_amplitude, cfg.step_amplitude)}
        tau_full = {f"{a:+.1f}": lin.torque(a, 0.0, (1.0, 1.0))
                    for a in (-cfg.step_amplitude, cfg.step_amplitude)}
        metrics = {"rise_time_k3_s": before, "rise_time_k25_s": after,
                   "stiffness_at_full_coactivation": k_full,
                   "torque_at_full_coactivation": tau_full,
                   "settled_error_k3_rad": _settled_error(r, ref, cfg, 0.0, tsw),
                   "settled_error_k25_rad": _settled_error(r, ref, cfg, tsw, T),
                   "stiffness_mean_after_switch": k_after,
                   "stiffness_mean_before_switch": mean_in(kc, 0.5, tsw)}
        # one claim per sentence of the text (Section 5.4, Fig. 5.19); "reached": the settled
        # error within 20 % of the step amplitude, the rise time's band
        band = 0.2 * cfg.step_amplitude
        err = {(side, sign): _settled_error(r, ref, cfg, *span, sign=sign)
               for side, span in (("low", (0.0, tsw)), ("high", (tsw, T)))
               for sign in (-1.0, 1.0)}
        late = (r.t >= tsw) & (np.mod(r.t, cfg.step_duration) > 0.8 * cfg.step_duration)
        theta_late = float(np.mean(r.theta_l_true[late]))
        metrics.update({"settled_error_k3_minus_rad": err["low", -1.0],
                        "settled_error_k3_plus_rad": err["low", 1.0],
                        "settled_error_k25_worst_rad": max(err["high", -1.0],
                                                           err["high", 1.0]),
                        "theta_l_settled_mean_k25_rad": theta_late})
        saturation = (
            "with the elbow muscles (Table 2.3, eq. 2.14) full co-activation gives "
            f"{k_full['-0.4']:.1f} N·m/rad at -0.4 rad and {k_full['+0.4']:.1f} N·m/rad "
            f"at +0.4 rad (with a net torque of {tau_full['+0.4']:.1f} N·m there), so "
            "K_des = 25 drives both activations to 1 and the Renshaw saturation leaves "
            "the reciprocal (position) part no authority")
        claims = (
            Claim(f"{fig}: for low desired stiffness +0.4 rad cannot be reached (settled "
                  "|error| at +0.4 before the switch, rad)", err["low", 1.0], band, ">"),
            Claim(f"{fig}: after the switch the stiffness rises towards K_des = 25 "
                  "(|mean K - 25| / 25)", abs(k_after - cfg.k_high) / cfg.k_high, 0.3, "<"),
        )
        missed = (
            NotReproduced(Claim(f"{fig}: for low desired stiffness -0.4 rad is reached "
                                "successfully (settled |error| at -0.4 before the switch, rad)",
                                err["low", -1.0], band, "<"),
                          "before the switch the GTO signal -tau_hat carries the lever's "
                          "inertial torque during the steps, so K_S lifts the stiffness to "
                          f"{metrics['stiffness_mean_before_switch']:.1f} N·m/rad instead of 3 "
                          "and the co-contraction pulls the lever towards its equilibrium"),
            NotReproduced(Claim(f"{fig}: after the switch the system reaches both desired "
                                "positions ±0.4 rad (worst settled |error| after the switch, "
                                "rad)", metrics["settled_error_k25_worst_rad"], band, "<"),
                          f"the lever sits near {theta_late:+.2f} rad: {saturation}, so it "
                          "rests at the full co-activation equilibrium"),
            NotReproduced(Claim(f"{fig}: with K_des = 25 the lever reacts faster "
                                "(rise-time ratio after/before)", after / before, 1.0, "<"),
                          f"{saturation}; before the switch the GTO signal -tau_hat carries "
                          "the lever's inertial torque during the steps, so K_S already lifts "
                          "the stiffness above 3"),
        )
    else:
        k_mean = mean_in(kc, 1.0, T)
        kd_mean = mean_in(kd, 1.0, T)
        metrics = {"stiffness_mean": k_mean, "desired_stiffness_mean": kd_mean,
                   "stiffness_max": float(kc[ts_ >= 1.0].max()),
                   "max_deviation_rad": _deviation(r, ref, 1.0, T)}
        claims = _disturbance_claims(fig, disturbance, cfg, r, ts_, kd, metrics)
        missed = ()
    series = (Series.of("theta_l", "rad", r.t, r.theta_l), Series.of("theta_ref", "rad", r.t, ref),
              Series.of("tau_des", "N·m", r.t, r.tau_des),
              Series.of("tau_hat", "N·m", r.t, r.tau_hat),
              Series.of("disturbance", "N·m", r.t, cfg.disturbance(disturbance)(r.t)),
              Series.of("k_comp", "N·m/rad", ts_, kc), Series.of("k_des", "N·m/rad", ts_, kd))
    return DriveRun(figure=fig, controller="bio-inspired (eq. 5.13)", disturbance=disturbance,
                    series=series, metrics=metrics, claims=claims, integrator=_INTEGRATOR,
                    not_reproduced=missed)


def _disturbance_claims(fig: str, disturbance: str, cfg: DriveExperimentConfig, r,
                        ts_: np.ndarray, kd: np.ndarray, metrics: dict) -> tuple[Claim, ...]:
    """The claims of Figs. 5.20-5.22, one per sentence of the text (Section 5.4), on the
    desired stiffness K_des the adaptive block sets (eqs. 4.7-4.8)."""
    k0 = cfg.k_low
    if disturbance == "slow":
        # "the desired position is modified such that the link follows the trajectory imposed
        # by the external load"; "the adaptive block increases the desired stiffness as long
        # as the error remains high"; "when the error reduces, the stiffness decreases back to
        # the desired value" — per whole period of the load after the first second
        m = r.t >= 1.0
        follows = float(np.corrcoef(r.theta_l_true[m] - cfg.hold,
                                    cfg.disturbance("slow")(r.t[m]))[0, 1])
        cycles = _cycles(ts_, 2 * math.pi / cfg.slow[1], 1.0, cfg.duration)
        rise = min(float(kd[c].max()) for c in cycles) / k0
        back = max(float(kd[c].min()) for c in cycles) / k0 - 1.0
        metrics.update({"deviation_load_correlation": follows,
                        "load_periods": float(len(cycles)),  # Metrics hold floats
                        "desired_stiffness_peak_min_ratio": rise,
                        "desired_stiffness_return_max_excess": back})
        return (Claim(f"{fig}: the link follows the trajectory imposed by the load "
                      "(correlation of θ_L − θ_hold with the load)", follows, 0.8, ">"),
                Claim(f"{fig}: the adaptive block increases the desired stiffness while the "
                      "error is high (smallest peak K_des / K_CNS over the load periods)",
                      rise, 1.5, ">"),
                Claim(f"{fig}: when the error reduces the stiffness decreases back to the set "
                      "value (largest min K_des / K_CNS − 1 over the load periods)", back,
                      0.05, "<"))
    if disturbance == "fast":
        return (Claim(f"{fig}: the desired stiffness automatically increases (mean K_des / "
                      "K_CNS)", metrics["desired_stiffness_mean"] / k0, 1.5, ">"),)
    # "desired joint stiffness increases when the disturbance is applied": within 0.5 s of
    # every pulse
    peaks = [float(kd[(ts_ >= tp) & (ts_ < tp + 0.5)].max()) for tp in cfg.pulses_at
             if tp < cfg.duration]
    metrics["desired_stiffness_pulse_peak_min_ratio"] = min(peaks) / k0
    return (Claim(f"{fig}: the desired stiffness increases when the disturbance is applied "
                  "(smallest peak K_des / K_CNS after a pulse)", min(peaks) / k0, 1.5, ">"),)


@dataclass(frozen=True)
class DriveExperiments(Record):
    """Figs. 5.16-5.22 and the cross-experiment claims (adaptation against the disturbance).

    ``cascade`` is :meth:`sysid.simulate.Cascade.to_dict` of the cascade the runs used (a
    sysid object, kept in its own JSON form)."""

    config: DriveExperimentConfig
    runs: tuple[DriveRun, ...]
    claims: tuple[Claim, ...]
    cascade: dict[str, Any] = field(default_factory=dict)
    not_reproduced: tuple[NotReproduced, ...] = ()


def drive_experiments(model: DriveModel | None = None, *,
                      config: DriveExperimentConfig | None = None,
                      cascade: Cascade | None = None) -> DriveExperiments:
    """All seven experiments of Section 5.4 on the drive twin."""
    model = model or DriveModel.thesis()
    cfg = config or DriveExperimentConfig()
    casc = cascade or Cascade()
    pd_kinds, bio_kinds = ("none", "slow", "fast"), ("none", "slow", "fast", "pulses")
    pd_laws = [_pd_law(cfg, d) for d in pd_kinds]
    bio_laws = [_bio_law(cfg, d, casc) for d in bio_kinds]
    # the seven runs share the plant, the cascade settings and the sensors: one stack
    sims = _runs(model, cfg, list(zip(pd_laws + bio_laws, pd_kinds + bio_kinds, strict=True)), casc)
    runs = [_pd_run(cfg, d, r) for d, r in zip(pd_kinds, sims[:len(pd_kinds)], strict=True)]
    bio = {d: _bio_run(cfg, d, law, r)
           for d, law, r in zip(bio_kinds, bio_laws, sims[len(pd_kinds):],
                                   strict=True)}
    runs += list(bio.values())
    ks = bio["slow"].metrics["stiffness_mean"]
    kf = bio["fast"].metrics["stiffness_mean"]
    kp = bio["pulses"].metrics["stiffness_max"]
    claims = (
        Claim("Figs. 5.20/5.21: the fast disturbance raises the stiffness more than the slow "
              "one (mean K fast / slow)", kf / ks, 1.5, ">"),
        Claim("Fig. 5.22: the impulses raise the stiffness (max K / K_CNS)", kp / cfg.k_low,
              1.5, ">"),
    )
    return DriveExperiments(config=cfg, runs=tuple(runs), claims=claims,
                            cascade=plain(casc.to_dict()))


__all__ = ["DriveExperimentConfig", "BioDriveLaw", "SwitchedPDLaw", "DriveRun",
           "DriveExperiments", "pd_experiment", "bio_experiment", "drive_experiments"]
