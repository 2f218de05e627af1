"""The Fig. 4.9 scenario: the bio-inspired controller on the elbow model (thesis Section 4.3).

Plant: the elbow of Tables 2.2/2.3, eq. (2.11) ``J ω' = τ_net + τ_ext`` with τ_ext the
disturbance acting on the lever (positive direction), integrated by classical RK4 with a fixed
step of 1 ms; the controller (Table 4.2) runs every 1 ms and holds its activations over the step
(the muscle torque itself is re-evaluated inside every RK4 stage).

Scenario (Section 4.3, Fig. 4.8), with the choices the text leaves open (docs/bio_control.md):

* α_des: a raised-cosine "sinusoid" ``-0.3 + A (1 - cos(π t / 3))``, A = 0.25 rad, for t < 6 s
  (continuous and smooth into the hold), then α_des = -0.3 rad; K_CNS,des = 3 N·m/rad;
* collision, 2-4 s: a stiff spring K_x = 10⁴ N/m at the lever tip (l = 0.35 m, i.e.
  K_x l² = 1225 N·m/rad) acting as an obstacle at α = -0.1 rad (force only while α > -0.1);
* 8-12 s: τ_L = 2 sin(4 (t - 8)) N·m; 12-16 s: τ_L = 2 sin(40 (t - 12)) N·m;
* 16-20 s: two pulses of -5 N·m, 20 ms, at 17 s and 19 s.

Gravity is left out (the forearm moves in a horizontal plane), so that the GTO signal τ_L of
eqs. (4.3)/(4.8) is the disturbance alone; the GTO measures every external torque on the lever,
including the obstacle's.

May import: numpy, :mod:`design.bio.common`, :mod:`design.bio.controller`,
:mod:`design.bio.fastmuscle`, :mod:`design.muscle.model`, :mod:`sysid.serial`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, replace

import numpy as np

from design.bio.common import Claim, Integrator, NotReproduced, Series
from design.bio.controller import BioController, BioGains
from design.bio.fastmuscle import LinearisedJoint
from design.muscle.model import MuscleSet, elbow
from sysid.serial import Record


@dataclass(frozen=True)
class Fig49Config(Record):
    """Scenario settings (module docstring); every value has the thesis's or a stated choice."""

    duration: float = 20.0
    dt: float = 1e-3
    k_ref: float = 3.0
    alpha_hold: float = -0.3
    amplitude: float = 0.25
    t_sinusoid_end: float = 6.0
    obstacle_alpha: float = -0.1
    obstacle_k_x: float = 1.0e4
    obstacle_window: tuple[float, float] = (2.0, 4.0)
    slow_load: tuple[float, float, float, float] = (8.0, 12.0, 2.0, 4.0)   # start, end, amp, w
    fast_load: tuple[float, float, float, float] = (12.0, 16.0, 2.0, 40.0)
    pulses_at: tuple[float, ...] = (17.0, 19.0)
    pulse_amplitude: float = -5.0
    pulse_duration: float = 0.020
    alpha0: float = -0.3

    def alpha_des(self, t: float) -> float:
        if t < self.t_sinusoid_end:
            return self.alpha_hold + self.amplitude * (1.0 - math.cos(math.pi * t / 3.0))
        return self.alpha_hold

    def load(self, t: float) -> float:
        tau = 0.0
        for start, end, amp, w in (self.slow_load, self.fast_load):
            if start <= t < end:
                tau += amp * math.sin(w * (t - start))
        for tp in self.pulses_at:
            if tp <= t < tp + self.pulse_duration:
                tau += self.pulse_amplitude
        return tau

    def obstacle(self, t: float, alpha: float, lever: float) -> float:
        lo, hi = self.obstacle_window
        if lo <= t < hi and alpha > self.obstacle_alpha:
            return -self.obstacle_k_x * lever * lever * (alpha - self.obstacle_alpha)
        return 0.0


@dataclass(frozen=True)
class PhaseMean(Record):
    """Stiffness and error over one phase ``t = (start, end)`` of the Fig. 4.9 scenario."""

    t: tuple[float, float]
    k_comp: float
    k_comp_max: float
    k_des: float
    abs_e_alpha_mean: float


@dataclass(frozen=True)
class Fig49Phases(Record):
    """The phases of the Fig. 4.9 scenario (module docstring), one :class:`PhaseMean` each."""

    free_tracking: PhaseMean
    collision: PhaseMean
    hold: PhaseMean
    slow_load: PhaseMean
    fast_load: PhaseMean
    pulses: PhaseMean


@dataclass(frozen=True)
class Fig49Result(Record):
    """Fig. 4.9: series, phase means and claims."""

    config: Fig49Config
    gains: BioGains
    series: tuple[Series, ...]
    phase_means: Fig49Phases
    claims: tuple[Claim, ...]
    integrator: Integrator
    figure: str = "Fig. 4.9"
    not_reproduced: tuple[NotReproduced, ...] = ()

    def fig_4_9(self) -> dict[str, float]:
        """The acceptance numbers of Fig. 4.9 (``muscle.json``'s ``fig_4_9``)."""
        pm = self.phase_means
        return {"stiffness_slow_load_mean": pm.slow_load.k_comp,
                "stiffness_fast_load_mean": pm.fast_load.k_comp,
                "stiffness_reference": self.config.k_ref,
                "stiffness_collision_mean": pm.collision.k_comp,
                "stiffness_pulses_max": pm.pulses.k_comp_max,
                "desired_stiffness_slow_load_mean": pm.slow_load.k_des,
                "desired_stiffness_fast_load_mean": pm.fast_load.k_des}


def simulate_fig_4_9(*, config: Fig49Config | None = None, gains: BioGains | None = None,
                     setup: MuscleSet | None = None) -> Fig49Result:
    """Run the Fig. 4.9 scenario (RK4, 1 ms; controller at 1 ms)."""
    cfg = config or Fig49Config()
    setup = setup or elbow()
    g = gains or BioGains()
    ctrl = BioController(setup, dt=cfg.dt, alpha_ref=cfg.alpha_des, k_ref=cfg.k_ref, gains=g)
    rows, _ = _fig_4_9_rows(cfg, setup, ctrl, _loads(cfg))
    return _fig_4_9_result(cfg, g, rows)


#: the recorded signals of a Fig. 4.9 run, the columns of its rows
_NAMES = ("alpha", "omega", "alpha_des", "tau_ext", "k_comp", "k_des", "a1", "a2", "tau_net",
          "e_alpha")


def _loads(cfg: Fig49Config) -> list[tuple[float, float, float, bool, bool, bool]]:
    """The load at every step's t, t + h/2 and t + h (the RK4's instants) and whether those
    instants are in the obstacle's window (outside it the obstacle's torque is 0.0 whatever
    the angle), for every run of ``cfg`` (the readings of eq. 4.8 share them)."""
    h = cfg.dt
    half = 0.5 * h
    lo, hi = cfg.obstacle_window
    out = []
    for t in (np.arange(int(round(cfg.duration / h))) * h).tolist():
        t_mid, t_end = t + half, t + h
        out.append((cfg.load(t), cfg.load(t_mid), cfg.load(t_end), lo <= t < hi,
                    lo <= t_mid < hi, lo <= t_end < hi))
    return out


@dataclass(frozen=True)
class _Branch:
    """A Fig. 4.9 run before its first step whose GTO signal passes ``tau_load_min``: up to
    there K_S = 0 (eq. 4.8), so every reading of the window unit has these numbers bit for
    bit and may go on from here."""

    i: int
    x: float
    v: float
    controller: BioController
    rows: np.ndarray


def _fig_4_9_rows(cfg: Fig49Config, setup: MuscleSet, ctrl: BioController,
                  loads: list[tuple[float, float, float]], *, start: _Branch | None = None,
                  branch: bool = False, stop: bool = False) -> tuple[np.ndarray, _Branch | None]:
    """The rows (one per step, columns ``_NAMES``) of the Fig. 4.9 run of ``ctrl`` (in its
    start state, or from ``start`` on); with ``branch`` also the run's :class:`_Branch`
    (``stop``: only up to it; no rows then)."""
    lin = LinearisedJoint(setup)
    J, lever = setup.J, setup.l
    n = int(round(cfg.duration / cfg.dt))
    h = cfg.dt
    rows = np.empty((n, len(_NAMES)))
    t_l = (np.arange(n) * h).tolist()
    i0, x, v = 0, cfg.alpha0, 0.0
    if start is not None:
        i0, x, v = start.i, start.x, start.v
        rows[:i0] = start.rows
    at = None
    threshold = ctrl.g.tau_load_min if branch else math.inf
    torque, obstacle = lin.pair_torque(), cfg.obstacle
    half = 0.5 * h
    for i in range(i0, n):
        t = t_l[i]
        load_t, load_mid, load_end, on_t, on_mid, on_end = loads[i]
        obst_t = obstacle(t, x, lever) if on_t else 0.0
        tau_ext = load_t + obst_t                              # the GTO signal
        if abs(tau_ext) > threshold:   # the window unit matters from this step on
            at = _Branch(i, x, v, ctrl.branch(ctrl.g), rows[:i].copy())
            threshold = math.inf
            if stop:
                return rows[:0], at
        out = ctrl.step(t, x, v, tau_ext)
        a = (out.a1, out.a2)
        rows[i] = (x, v, out.alpha_des, tau_ext, out.k_comp, out.k_des, out.a1, out.a2,
                   out.tau_net, out.e_alpha)
        # rk4_step on (alpha, omega)' = (omega, (tau_net + load + obstacle) / J), written out:
        # the same operations in the same order, the load at t, t + h/2 and t + h evaluated
        # once (per scenario), the obstacle only inside its window (0.0 outside, as it
        # returns); the first stage's muscle torque is the controller's tau_net
        # (the same sum of the same products: LinearisedJoint.torque at (alpha, omega) for
        # these activations)
        t_mid = t + half
        k1x, k1v = v, (out.tau_net + load_t + obst_t) / J
        x2, v2 = x + half * k1x, v + half * k1v
        k2x, k2v = v2, (torque(x2, v2, a) + load_mid
                        + (obstacle(t_mid, x2, lever) if on_mid else 0.0)) / J
        x3, v3 = x + half * k2x, v + half * k2v
        k3x, k3v = v3, (torque(x3, v3, a) + load_mid
                        + (obstacle(t_mid, x3, lever) if on_mid else 0.0)) / J
        x4, v4 = x + h * k3x, v + h * k3v
        k4x, k4v = v4, (torque(x4, v4, a) + load_end
                        + (obstacle(t + h, x4, lever) if on_end else 0.0)) / J
        x, v = (x + h / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x),
                v + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v))
    return rows, at


def _fig_4_9_result(cfg: Fig49Config, g: BioGains, rows: np.ndarray) -> Fig49Result:
    """Fig. 4.9's phase means, claims and series from a run's rows."""
    t_arr = np.arange(rows.shape[0]) * cfg.dt
    rec = {key: rows[:, j] for j, key in enumerate(_NAMES)}
    names = _NAMES

    def window(lo, hi):
        return (t_arr >= lo) & (t_arr < hi)

    phases = {"free_tracking": (0.0, 2.0), "collision": cfg.obstacle_window,
              "hold": (6.0, 8.0), "slow_load": cfg.slow_load[:2],
              "fast_load": cfg.fast_load[:2], "pulses": (16.0, 20.0)}
    phase = {}
    for name, (lo, hi) in phases.items():
        m = window(lo, hi)
        phase[name] = PhaseMean(t=(float(lo), float(hi)),
                                k_comp=float(rec["k_comp"][m].mean()),
                                k_comp_max=float(rec["k_comp"][m].max()),
                                k_des=float(rec["k_des"][m].mean()),
                                abs_e_alpha_mean=float(np.abs(rec["e_alpha"][m]).mean()))
    means = Fig49Phases(**phase)
    # position error against the set point without the compliant offset (tracking)
    pre = window(1.0, 2.0)
    hold = window(7.0, 8.0)
    k_ref = cfg.k_ref
    slow, fast = means.slow_load.k_comp, means.fast_load.k_comp
    claims = (
        Claim("Fig. 4.9: under the slow load (4 rad/s) the stiffness stays low: mean K / K_ref "
              "(the steady position offset at -0.3 rad alone feeds K_S about 1.8 N·m/rad)",
              slow / k_ref, 2.5, "<"),
        Claim("Fig. 4.9: the fast load (40 rad/s) raises the stiffness: mean K fast / slow",
              fast / slow, 2.0, ">"),
        Claim("Fig. 4.9: the collision raises the stiffness: mean K (2-4 s) / K_ref",
              means.collision.k_comp / k_ref, 1.2, ">"),
        Claim("Fig. 4.9: the pulses raise the stiffness: max K (16-20 s) / K_ref",
              means.pulses.k_comp_max / k_ref, 1.5, ">"),
        Claim("Fig. 4.9: the obstacle holds the lever near -0.1 rad (max alpha in 2.2-4 s, rad)",
              float(rec["alpha"][window(2.2, 4.0)].max()), cfg.obstacle_alpha + 0.05, "<"),
        Claim("Fig. 4.9: position held at -0.3 rad before the loads (max |alpha + 0.3|, 7-8 s)",
              float(np.abs(rec["alpha"][hold] - cfg.alpha_hold).max()), 0.05, "<"),
        Claim("Fig. 4.9: the lever follows the sinusoid before the collision "
              "(max |alpha - alpha_des|, 1-2 s, rad)",
              float(np.abs(rec["alpha"][pre] - rec["alpha_des"][pre]).max()), 0.1, "<"),
    )
    fast_m = window(*cfg.fast_load[:2])
    fast_offset = float(np.abs(rec["alpha"][fast_m].mean() - cfg.alpha_hold))
    missed = (NotReproduced(Claim("Fig. 4.9: the raised stiffness reduces the disturbance on "
                                  "the position under the fast load (|mean alpha - alpha_des|, "
                                  "12-16 s, rad)", fast_offset, 0.05, "<"),
                            "K_des rises to about 36 N·m/rad, above the 20-21 N·m/rad the elbow "
                            "muscles give near -0.3..0 rad: both activations saturate (Renshaw "
                            "cell), the reciprocal part loses its authority and the lever drifts "
                            "to the full co-activation equilibrium near 0 rad (the 40 rad/s "
                            "oscillation itself stays within about ±0.06 rad)"),)
    units = {"alpha": "rad", "omega": "rad/s", "alpha_des": "rad", "tau_ext": "N·m",
             "k_comp": "N·m/rad", "k_des": "N·m/rad", "a1": "1", "a2": "1", "tau_net": "N·m",
             "e_alpha": "rad"}
    series = tuple(Series.of(k, units[k], t_arr, rec[k]) for k in names)
    return Fig49Result(config=cfg, gains=g, series=series, phase_means=means, claims=claims,
                       integrator=Integrator("RK4 (fixed step), controller ZOH", cfg.dt, cfg.dt),
                       not_reproduced=missed)


#: Readings of eq. (4.8)'s window integral compared by :func:`window_unit_sensitivity`:
#: the time unit of ∫|e_α| dt (1e-3: milliseconds, the default; 1.0: seconds; 1/57.3 s: the
#: same numbers as seconds with e_α in degrees).
WINDOW_READINGS = {"milliseconds (default)": 1e-3, "seconds": 1.0,
                   "seconds, e_alpha in degrees": 1.0 / math.degrees(1.0)}


@dataclass(frozen=True)
class WindowReading(Record):
    """Fig. 4.9's phase stiffness under one reading of eq. (4.8)'s window integral."""

    window_time_unit_s: float
    stiffness_slow_load_mean: float
    stiffness_fast_load_mean: float
    stiffness_collision_mean: float
    stiffness_pulses_max: float
    fast_load_position_offset_rad: float


def fig_4_9_readings(*, config: Fig49Config | None = None, gains: BioGains | None = None,
                     done: Fig49Result | None = None) -> Iterator[tuple[str, Fig49Result]]:
    """Fig. 4.9 under each reading of eq. (4.8)'s window integral (``WINDOW_READINGS``, in its
    order: the default first), one ``(label, result)`` at a time. The readings agree bit for
    bit up to the first step whose GTO signal passes ``tau_load_min`` (K_S = 0 in all of them
    until then: 2 s of the 20), so each one after the first goes on from the first one's
    state there; the load is evaluated once for all. ``done``: the first reading's run already
    made (its configuration and gains), taken instead of running it again (only its part up
    to that step is simulated, for the others)."""
    base = gains or BioGains()
    cfg = config or Fig49Config()
    setup = elbow()
    loads = _loads(cfg)
    first = None
    for label, unit in WINDOW_READINGS.items():
        g = replace(base, window_time_unit_s=unit)
        if first is None:   # the first reading, in full (or taken from ``done``)
            first = g
            ctrl = BioController(setup, dt=cfg.dt, alpha_ref=cfg.alpha_des, k_ref=cfg.k_ref,
                                 gains=g)
            reuse = done is not None and done.config == cfg and done.gains == g
            rows, at = _fig_4_9_rows(cfg, setup, ctrl, loads, branch=True, stop=reuse)
            yield label, done if reuse else _fig_4_9_result(cfg, g, rows)
            continue
        same_start = at is not None and replace(g, window_time_unit_s=unit) == replace(
            first, window_time_unit_s=unit)
        ctrl = (at.controller.branch(g) if same_start else
                BioController(setup, dt=cfg.dt, alpha_ref=cfg.alpha_des, k_ref=cfg.k_ref,
                              gains=g))
        rows, _ = _fig_4_9_rows(cfg, setup, ctrl, loads, start=at if same_start else None)
        yield label, _fig_4_9_result(cfg, g, rows)


def window_readings(runs: Iterable[tuple[str, Fig49Result]]) -> dict[str, WindowReading]:
    """Each run's phase stiffness as a :class:`WindowReading`, by label."""
    out = {}
    for label, r in runs:
        pm = r.phase_means
        out[label] = WindowReading(
            window_time_unit_s=r.gains.window_time_unit_s,
            stiffness_slow_load_mean=pm.slow_load.k_comp,
            stiffness_fast_load_mean=pm.fast_load.k_comp,
            stiffness_collision_mean=pm.collision.k_comp,
            stiffness_pulses_max=pm.pulses.k_comp_max,
            fast_load_position_offset_rad=r.not_reproduced[0].claim.value)
    return out


def window_unit_sensitivity(*, config: Fig49Config | None = None,
                            gains: BioGains | None = None,
                            done: Fig49Result | None = None) -> dict[str, WindowReading]:
    """Fig. 4.9's phase stiffness under the three readings of eq. (4.8) (docs/bio_control.md),
    by :func:`fig_4_9_readings` (``done``: its default reading's run, already made)."""
    return window_readings(fig_4_9_readings(config=config, gains=gains, done=done))


__all__ = ["Fig49Config", "Fig49Result", "PhaseMean", "WindowReading", "simulate_fig_4_9",
           "fig_4_9_readings", "window_readings", "window_unit_sensitivity", "WINDOW_READINGS"]
