"""The drive twin: nonlinear elastic joint drive, sensors and the discrete cascade (Section 5.3).

Plant. The linear part of the drive (:meth:`sysid.models.DriveModel.linear_plant`: inertias,
viscous friction, ECM states, gearbox spring, environment spring, optionally the motor R-L
circuit) is discretised *exactly* at the base step ``dt`` (zero-order hold, matrix exponential
of the augmented matrix). Everything non-linear is an input held over one step:

* the non-viscous motor friction (Coulomb / Stribeck / asymmetric part), with a stick-slip rule
  that makes the motor stop exactly instead of chattering (:func:`sysid.discrete.held_friction`);
* the cubic part of a cubic gearbox (tangent linearisation: the discretisation is recomputed,
  and cached, for the tangent stiffness on a 0.1 % grid, and the remainder is held);
* gravity of a lever with a mass, ``m g l sin(theta_l)``, and the user's external torque.

The stiff load-side elastomer mode (k3 against J_tot,L,drive, ≈ 4.4e3 rad/s, nearly undamped)
and the three-mass gearbox mode (≈ 3.6e4 rad/s) are far above the 1 kHz Nyquist frequency; the
exact discretisation is stable and exact at the samples for them, where an explicit integrator at
1 ms would diverge (docs/drive_model.md, "Discretisation").

Sensors (Section 5.1.1): 12-bit absolute encoders (quantum 2π/4096) on the motor (theta_m), the
elastomer torsion (theta_s) and the output (theta_l); motor speed by backward difference of the
quantised motor angle at the speed-loop rate; motor current with optional Gaussian noise from a
``numpy.random.Generator`` passed in.

Cascade (Section 5.3, Table 5.8): position PD (eq. 5.12) or any outer law every 6 ms ->
``tau_des`` saturated to ±8 N·m -> torque PI (eq. 5.11) every 4 ms on the discrete (Tustin) ECM
estimate of the measured torsion -> motor speed reference saturated to ±700 rad/s -> speed PI
(eq. 5.10) every 1 ms plus friction feed-forward ``F_vd ω + F_vs sign(ω)`` -> motor torque
command saturated to ``k_t i_max`` -> applied as torque (ideal current loop) or as a duty cycle.
With ``Cascade(speed_output="duty")`` the speed PI outputs the duty cycle itself (the design
stage's reading of eq. 5.10, :mod:`design.drive.plant`), see :class:`Cascade`.

Imports numpy, pandas, :mod:`sysid.discrete` (the simulator core), :mod:`sysid.firmware`
(the cascade it runs), :mod:`sysid.models`; never matplotlib.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import pandas as pd

from sysid.discrete import held_friction, zoh
from sysid.errors import DataError, ProjectError
from sysid.firmware import Cascade, CascadeFirmware, Measurements
from sysid.models import CubicGearbox, DriveModel

__all__ = [
    "Sensors",
    "Environment",
    "SimResult",
    "DiscretePlant",
    "simulate",
    "simulate_cascade",
    "simulate_cascade_runs",
    "step_sequence",
    "CANONICAL_SIGNALS",
]

CANONICAL_SIGNALS = ("t", "theta_m", "omega_m", "omega_m_ref", "tau_m", "i_m", "u", "theta_g",
                     "theta_s", "theta_l", "tau_l", "tau_des")
EXTRA_SIGNALS = ("omega_l", "tau_hat", "tau_ext", "theta_l_ref", "theta_m_true", "omega_m_true",
                 "theta_s_true", "theta_l_true", "i_m_true", "tau_m_true")

Profile = float | Sequence[float] | np.ndarray | Callable[[Any], Any] | None


# ---------------------------------------------------------------------------------------------
# configuration objects
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Sensors:
    """Sensor model (Section 5.1.1).

    ``encoder_bits``: resolution of the three absolute encoders (12 bit: quantum 2π/4096 rad);
    ``0`` disables quantisation. ``current_noise_std``: standard deviation (A) of white noise on
    the measured current; needs ``rng`` in the simulate call when positive.
    """

    encoder_bits: int = 12
    current_noise_std: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.encoder_bits, int) or self.encoder_bits < 0:
            raise ProjectError(f"Sensors: encoder_bits must be a non-negative integer, got "
                               f"{self.encoder_bits!r}")
        if not (math.isfinite(self.current_noise_std) and self.current_noise_std >= 0):
            raise ProjectError(f"Sensors: current_noise_std must be >= 0, got "
                               f"{self.current_noise_std!r}")

    @property
    def quantum(self) -> float:
        """Encoder quantum in rad (0 when quantisation is off)."""
        return 0.0 if self.encoder_bits == 0 else 2.0 * math.pi / 2 ** self.encoder_bits

    def to_dict(self) -> dict[str, Any]:
        return {"encoder_bits": self.encoder_bits,
                "current_noise_std": float(self.current_noise_std)}


@dataclass(frozen=True)
class Environment:
    """What the drive output is attached to.

    ``clamp``: ``None`` (free output), ``"load"`` (theta_l held at 0, torque through the
    elastomer) or ``"gearbox"`` (gearbox output held at 0, no elastomer: the clamp test of
    Section 5.2.1, ``tau_l`` is then the gearbox torque). ``inertia``: extra load inertia
    (kg·m²). ``lever_mass`` at ``lever_length``: a lever with a point mass (adds m l² and the
    gravity torque ``m g l sin(theta_l)``, theta_l = 0 hanging down, Section 5.1.2 experiment).
    ``stiffness``/``damping``/``theta0``: an environment spring-damper
    ``k (theta_l - theta0) + d omega_l`` (kept in the exact linear part).
    """

    clamp: str | None = None
    inertia: float = 0.0
    lever_mass: float = 0.0
    lever_length: float = 0.0
    gravity: float = 9.81
    stiffness: float = 0.0
    damping: float = 0.0
    theta0: float = 0.0

    def __post_init__(self) -> None:
        if self.clamp not in (None, "load", "gearbox"):
            raise ProjectError(f"Environment: clamp must be None, 'load' or 'gearbox', got "
                               f"{self.clamp!r}")
        for f in fields(self):
            if f.name in ("clamp", "theta0"):
                continue
            v = getattr(self, f.name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ProjectError(f"Environment: {f.name!r} must be finite and >= 0, got {v!r}")
        if self.clamp is not None and (self.inertia or self.lever_mass or self.stiffness
                                       or self.damping):
            raise ProjectError("Environment: a clamped output cannot also carry a load; set "
                               "clamp=None or remove inertia/lever/spring")

    @classmethod
    def clamped(cls, *, at: str = "load") -> Environment:
        return cls(clamp=at)

    @classmethod
    def lever(cls, *, mass: float, length: float, inertia: float = 0.0) -> Environment:
        return cls(lever_mass=mass, lever_length=length, inertia=inertia)

    @classmethod
    def spring(cls, *, stiffness: float, damping: float = 0.0, theta0: float = 0.0
               ) -> Environment:
        return cls(stiffness=stiffness, damping=damping, theta0=theta0)

    @property
    def J_extra(self) -> float:
        return self.inertia + self.lever_mass * self.lever_length ** 2

    def gravity_torque(self, theta_l: Any) -> Any:
        """``m g l sin(theta_l)`` (N·m), opposing positive load motion."""
        return self.lever_mass * self.gravity * self.lever_length * np.sin(theta_l)

    def to_dict(self) -> dict[str, Any]:
        return {f.name: (getattr(self, f.name) if f.name == "clamp"
                         else float(getattr(self, f.name))) for f in fields(self)}


def step_sequence(levels: Sequence[float], *, step_duration: float) -> Callable[[Any], Any]:
    """Piecewise constant profile: ``levels[j]`` on ``[j T, (j+1) T)``, last level held.

    E.g. the friction experiment of Section 5.2.2: speed steps of 2.5 s from -30 to 30 rad/s.
    """
    lv = np.asarray(levels, dtype=float)
    if lv.ndim != 1 or lv.size == 0 or not step_duration > 0:
        raise ProjectError("step_sequence: need a non-empty 1-D list of levels and "
                           "step_duration > 0")

    def profile(t: Any) -> Any:
        j = np.clip(np.floor(np.asarray(t, dtype=float) / step_duration).astype(int), 0,
                    lv.size - 1)
        return lv[j]

    return profile


# ---------------------------------------------------------------------------------------------
# result
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class SimResult:
    """A simulated record sampled at the base step.

    Canonical signals (docs/interface.md) are what the drive's sensors and controller would log:
    ``theta_m``, ``theta_s``, ``theta_l`` quantised encoder readings; ``theta_g`` =
    ``theta_s + theta_l`` from the two encoders (0 with a gearbox clamp); ``omega_m`` backward
    difference of the motor encoder; ``i_m`` measured current (noise), ``tau_m = k_t i_m``;
    ``u`` duty cycle; ``omega_m_ref`` speed reference; ``tau_des`` torque reference; ``tau_l``
    the true torque transmitted at the output (elastomer torque, or gearbox torque at a gearbox
    clamp) -- an ideal output torque sensor. Extras: ``omega_l`` (true), ``tau_hat`` (ECM
    estimate), ``tau_ext`` (external load torque, gravity/spring/user), ``theta_l_ref`` and the
    true ``*_true`` values. A signal that does not exist in a run (``u`` under torque actuation,
    ``omega_m_ref`` open loop, ...) is NaN and missing from ``available``. ``x`` is the plant
    state at every sample (rows) with column names ``states``
    (:meth:`sysid.models.DriveModel.linear_plant`).
    """

    t: np.ndarray
    theta_m: np.ndarray
    omega_m: np.ndarray
    omega_m_ref: np.ndarray
    tau_m: np.ndarray
    i_m: np.ndarray
    u: np.ndarray
    theta_g: np.ndarray
    theta_s: np.ndarray
    theta_l: np.ndarray
    tau_l: np.ndarray
    tau_des: np.ndarray
    omega_l: np.ndarray
    tau_hat: np.ndarray
    tau_ext: np.ndarray
    theta_l_ref: np.ndarray
    theta_m_true: np.ndarray
    omega_m_true: np.ndarray
    theta_s_true: np.ndarray
    theta_l_true: np.ndarray
    i_m_true: np.ndarray
    tau_m_true: np.ndarray
    x: np.ndarray
    states: tuple[str, ...]
    dt: float
    mode: str
    actuation: str
    available: tuple[str, ...]
    model: dict[str, Any]

    def to_frame(self, *, extras: bool = False, available_only: bool = False) -> pd.DataFrame:
        """DataFrame with the canonical columns (and the extras when asked)."""
        cols = list(CANONICAL_SIGNALS) + (list(EXTRA_SIGNALS) if extras else [])
        if available_only:
            cols = [c for c in cols if c in self.available]
        return pd.DataFrame({c: getattr(self, c) for c in cols})

    def to_dict(self) -> dict[str, Any]:
        """JSON-plain: signals as lists (NaN -> None, listed in ``available``), plus metadata."""
        out: dict[str, Any] = {"dt": float(self.dt), "mode": self.mode,
                               "actuation": self.actuation, "available": list(self.available),
                               "model": self.model, "states": list(self.states),
                               "x": self.x.tolist()}
        for c in CANONICAL_SIGNALS + EXTRA_SIGNALS:
            a = getattr(self, c)
            out[c] = [None if not math.isfinite(v) else v for v in a.tolist()]
        return out


# ---------------------------------------------------------------------------------------------
# the discretised plant
# ---------------------------------------------------------------------------------------------

class DiscretePlant:
    """The drive's linear part discretised exactly at ``dt``, with the held non-linear inputs.

    Inputs per step: column 0 the actuation (torque ``tau_m`` or voltage ``v``), 1 the external
    load torque, 2 the non-viscous motor friction, 3 the gearbox spring remainder.
    """

    _KGRID = 1e-3  # relative grid of the tangent-stiffness cache (cubic gearbox)

    def __init__(self, model: DriveModel, *, dt: float, environment: Environment,
                 electrics: bool) -> None:
        self.model, self.dt, self.env, self.electrics = model, float(dt), environment, electrics
        kind = model.model
        if environment.clamp == "gearbox" and kind == "rigid":
            kind = "two_mass"  # the clamp test needs the gearbox spring, rigid has none
        self.kind = kind
        self._kw = dict(model=kind, clamp=environment.clamp, electrics=electrics,
                        J_extra=environment.J_extra, k_env=environment.stiffness,
                        d_env=environment.damping)
        self.lin = model.linear_plant(**self._kw)
        self.Phi, self.Gamma = zoh(self.lin.A, self.lin.B, self.dt)
        self.nonlinear_gear = (isinstance(model.gearbox, CubicGearbox)
                               and (kind == "three_mass" or environment.clamp == "gearbox"))
        self._cache: dict[int, tuple[np.ndarray, np.ndarray, float, np.ndarray, np.ndarray]] = {}
        i_tau = self.lin.outputs.index("tau_s")
        self.c_tau, self.d_tau = self.lin.C[i_tau], self.lin.D[i_tau]
        self.states = self.lin.states

    def matrices_for(self, torsion: float
                     ) -> tuple[np.ndarray, np.ndarray, float, np.ndarray, np.ndarray]:
        """(Φ, Γ, held remainder, tau_s output row C, D) for the current gearbox torsion
        (cubic gearbox only)."""
        gb = self.model.gearbox
        k_tan = float(gb.tangent_stiffness(torsion))
        key = int(round(math.log(k_tan / gb.stiffness) / math.log1p(self._KGRID)))
        if key not in self._cache:
            k_q = gb.stiffness * (1.0 + self._KGRID) ** key
            lin = self.model.linear_plant(**self._kw, gearbox_stiffness=k_q)
            i_tau = lin.outputs.index("tau_s")
            self._cache[key] = (*zoh(lin.A, lin.B, self.dt), k_q, lin.C[i_tau], lin.D[i_tau])
        Phi, Gamma, k_q, c_tau, d_tau = self._cache[key]
        remainder = float(gb.torque(torsion)) - k_q * torsion
        return Phi, Gamma, remainder, c_tau, d_tau


def _profile(value: Profile, t: np.ndarray, name: str) -> np.ndarray | None:
    """Evaluate an input profile (constant, array of len(t) or callable of t) on the grid."""
    if value is None:
        return None
    if callable(value):
        try:
            out = np.asarray(value(t), dtype=float)
        except Exception:  # noqa: BLE001 - scalar-only callables are allowed
            out = None
        if out is None or out.shape != t.shape:
            out = np.array([float(value(float(ti))) for ti in t])
    else:
        out = np.asarray(value, dtype=float)
        if out.ndim == 0:
            out = np.full(t.shape, float(out))
        elif out.shape != t.shape:
            raise DataError(f"input {name!r}: expected {t.size} samples (one per step of the "
                            f"run), got shape {out.shape}; pass a constant, a callable of t or "
                            f"an array of that length")
    if not np.all(np.isfinite(out)):
        bad = np.flatnonzero(~np.isfinite(out))
        raise DataError(f"input {name!r} has {bad.size} non-finite values (first at step "
                        f"{bad[0]}); fix the profile")
    return out


# ---------------------------------------------------------------------------------------------
# the simulation loop
# ---------------------------------------------------------------------------------------------

def _time_grid(duration: float, dt: float) -> np.ndarray:
    if not (isinstance(duration, int | float) and duration > 0 and math.isfinite(duration)):
        raise ProjectError(f"simulate: duration must be positive, got {duration!r}")
    if not (isinstance(dt, int | float) and dt > 0):
        raise ProjectError(f"simulate: dt must be positive, got {dt!r}")
    n = int(round(duration / dt))
    return np.arange(n) * dt


#: the signals :func:`_run` records at every step, in its row order
_STEP_SIGNALS = ("theta_m", "omega_m", "theta_s", "theta_l", "theta_g", "i_m", "tau_m",
                 "i_m_true", "tau_m_true", "u", "tau_ext", "theta_m_true", "omega_m_true",
                 "theta_s_true", "theta_l_true", "omega_l")


def _run(model: DriveModel, t: np.ndarray, dt: float, *, environment: Environment,
         sensors: Sensors, rng: np.random.Generator | None, electrics: bool,
         controller: Callable, tau_user: np.ndarray | None, x0: Mapping[str, float] | None,
         mode: str) -> SimResult:
    """One run of the twin's step loop: :func:`_run_stack` of one."""
    return _run_stack(model, t, dt, environment=environment, sensors=sensors, rng=rng,
                      electrics=electrics, runs=[(controller, tau_user)], x0=x0, mode=mode)[0]


def _run_stack(model: DriveModel, t: np.ndarray, dt: float, *, environment: Environment,
               sensors: Sensors, rng: np.random.Generator | None, electrics: bool,
               runs: Sequence[tuple[Callable, np.ndarray | None]],
               x0: Mapping[str, float] | None, mode: str) -> list[SimResult]:
    """The twin's step loop for runs that share the plant, the sensors, the grid and the start,
    each with its own ``(controller, external load)``, stepped together.

    Several runs' states are one stack of shape (runs, n, 1): numpy's matmul of a matrix with
    it makes one BLAS matrix-vector product per run, the very call a run alone makes (on its
    state vector of shape (n,)), so every run equals its own loop bit for bit (a (runs, n) @
    (n, n) product would be one matrix-matrix product, which sums in another order); the
    scalar work (quantisers, the controller, the stick-slip rule, the records) stays per run,
    on Python floats. With ``rng`` the runs draw their current noise in their order, as the
    same runs one after the other would.
    """
    if sensors.current_noise_std > 0 and rng is None:
        raise ProjectError("simulate: Sensors.current_noise_std > 0 needs a seeded rng, e.g. "
                           "rng=numpy.random.default_rng(1)")
    plant = DiscretePlant(model, dt=dt, environment=environment, electrics=electrics)
    lin = plant.lin
    states = lin.states
    n, ns, nr = t.size, len(states), len(runs)
    one = nr == 1                 # a single run keeps plain vectors (fewer broadcasting costs)

    def stack(m: int) -> tuple[int, ...]:
        return (m,) if one else (nr, m, 1)

    x_start = np.zeros(ns)
    for key, val in (x0 or {}).items():
        if key not in states:
            raise ProjectError(f"simulate: x0 key {key!r} is not a state of this model; "
                               f"states are {list(states)}")
        x_start[states.index(key)] = float(val)
    Phi, Gamma = plant.Phi, plant.Gamma
    iw = states.index("omega_m")
    # output rows (C has no feed-through into the angles)
    oi = {s: i for i, s in enumerate(lin.outputs)}
    C_ang = lin.C[[oi["theta_m"], oi["theta_s"], oi["theta_l"], oi["omega_l"]]]
    g_f = Gamma[:, 2].copy() if one else Gamma[:, 2:3].copy()   # times each run's friction
    g_fw = [float(Gamma[iw, 2])] * nr
    i_i = states.index("i_m") if electrics else None
    gear_row = None
    if plant.nonlinear_gear:
        gear_row = np.zeros(ns)
        gear_row[states.index("theta_m")] = 1.0 / model.N
        if "theta_g" in states:
            gear_row[states.index("theta_g")] = -1.0
        if not one:
            gear_row = gear_row[None, :]
        # the tau_s output row of every step and run (it follows the tangent stiffness)
        CT, DT = np.empty((n, nr, 1, ns)), np.empty((n, nr, 1, 4))
    friction, motor, env = model.friction, model.motor, environment
    q = sensors.quantum
    free_load = "theta_l" in states
    lever = env.lever_mass > 0 and env.lever_length > 0
    k_env_theta0 = env.stiffness * env.theta0
    gearbox_clamp = env.clamp == "gearbox"
    rigid_free = model.model == "rigid" and env.clamp is None
    k_t = motor.k_t

    # the signals every step writes, one row per step and run (one assignment per step);
    # each run's rec holds views of its columns, so a controller's record of one still wins
    XS, WS = np.empty((n, nr, ns)), np.empty((n, nr, 4))
    XSk, WSk = XS.reshape(n, *stack(ns)), WS.reshape(n, *stack(4))
    RS = np.empty((n, nr, len(_STEP_SIGNALS)))
    RSf = RS.reshape(n, -1)
    recs, noises, users = [], [], []
    for r, (_, tau_user) in enumerate(runs):
        rec = {name: np.full(n, np.nan) for name in CANONICAL_SIGNALS + EXTRA_SIGNALS
               if name != "t"}
        rec.update({name: RS[:, r, j] for j, name in enumerate(_STEP_SIGNALS)})
        recs.append(rec)
        noise = (rng.standard_normal(n) * sensors.current_noise_std
                 if sensors.current_noise_std > 0 else np.zeros(n))
        noises.append(noise.tolist())
        users.append(None if tau_user is None else tau_user.tolist())
    controllers = [c for c, _ in runs]
    x = np.empty(stack(ns))
    xf = x.reshape(-1)
    xf[:] = np.tile(x_start, nr)
    rows_x = [xf[r * ns:(r + 1) * ns] for r in range(nr)]   # the state each controller sees
    w = np.zeros(stack(4))
    wf = w.reshape(-1)
    wf2 = wf[2::4]                                          # the friction inputs
    f_w = w[2:3] if one else w[:, 2:3]
    fx = np.empty(stack(ns))
    th_m_prev: list[float | None] = [None] * nr
    rng_r = range(nr)
    tl = t.tolist()

    for k in range(n):
        tk = tl[k]
        # the angles and the states as Python floats: the same values, and the per-step
        # scalar arithmetic (quantiser, speed difference, records) costs a fraction of numpy's
        ang = (C_ang @ x).ravel().tolist()
        xs = xf.tolist()
        XSk[k] = x
        wl, row, rec_ks = [], [], []
        for r in rng_r:
            a0, a1, a2, a3 = ang[4 * r:4 * r + 4]
            if q > 0:
                th_m, th_s, th_l = q * round(a0 / q), q * round(a1 / q), q * round(a2 / q)
            else:
                th_m, th_s, th_l = a0, a1, a2
            prev = th_m_prev[r]
            om_m = (th_m - (th_m if prev is None else prev)) / dt
            th_m_prev[r] = th_m
            # controller: actuation (torque or voltage) and what it wants recorded
            act, u, rec_k = controllers[r](k, tk, (th_m, om_m, th_s, th_l), rows_x[r])
            rec_ks.append(rec_k)
            # external load torque held over the step
            user = users[r]
            tau_ext = 0.0 if user is None else user[k]
            if free_load or rigid_free:
                if lever:
                    tau_ext += float(env.gravity_torque(a2))
                w1 = tau_ext - k_env_theta0
                tau_ext_total = tau_ext + env.stiffness * a2 + env.damping * a3
            else:
                w1 = 0.0
                tau_ext_total = math.nan
            wl += (act, w1, 0.0, 0.0)
            # record (true values at t_k, inputs held over [t_k, t_k + dt)); tau_l after
            # the loop
            i_true = xs[r * ns + i_i] if electrics else act / k_t
            i_meas = i_true + noises[r][k]
            row += (th_m, om_m, th_s, th_l, 0.0 if gearbox_clamp else th_s + th_l, i_meas,
                    k_t * i_meas, i_true, k_t * i_true, u, tau_ext_total, a0, xs[r * ns + iw],
                    a1, a2, a3)
        RSf[k] = row
        for r in rng_r:
            for key, val in rec_ks[r].items():
                recs[r][key][k] = val
        if gear_row is not None:
            mats = [plant.matrices_for(v) for v in np.ravel(gear_row @ x).tolist()]
            wl[3::4] = [m[2] for m in mats]
            if one:
                Phi, Gamma = mats[0][:2]
                g_f = Gamma[:, 2]
            else:
                Phi, Gamma = np.stack([m[0] for m in mats]), np.stack([m[1] for m in mats])
                g_f = Gamma[..., 2:3]
            for r, m in enumerate(mats):
                CT[k, r, 0], DT[k, r, 0] = m[3], m[4]
            g_fw = [float(m[1][iw, 2]) for m in mats]
        wf[:] = wl
        x_pred = Phi @ x + Gamma @ w
        xp = x_pred.ravel()[iw::ns].tolist()
        fl, stuck = [], []
        for r in rng_r:
            f, s = held_friction(friction, xs[r * ns + iw], xp[r], g_fw[r])
            fl.append(f)
            if s:
                stuck.append(r)
        wf2[:] = fl
        WSk[k] = w
        np.add(x_pred, np.multiply(g_f, f_w, fx), x)
        for r in stuck:
            xf[r * ns + iw] = 0.0
    # the transmitted torque C x + D w of every step: one dot product per step and run (the
    # call a step would make)
    X4, W4 = XS[..., None], WS[..., None]
    TAU = (plant.c_tau[None, :] @ X4 + plant.d_tau[None, :] @ W4 if gear_row is None
           else CT @ X4 + DT @ W4)
    out = []
    for r, rec in enumerate(recs):
        rec.update({name: RS[:, r, j].copy() for j, name in enumerate(_STEP_SIGNALS)})
        rec["tau_l"] = TAU[:, r, 0, 0].copy()
        available = tuple(["t"] + [c for c in CANONICAL_SIGNALS[1:] + EXTRA_SIGNALS
                                   if np.all(np.isfinite(rec[c]))])
        out.append(SimResult(t=t.copy(), x=XS[:, r].copy(), states=tuple(states),
                             dt=float(dt), mode=mode,
                             actuation="duty" if electrics else "torque", available=available,
                             model=model.to_dict(), **rec))
    return out


def simulate(model: DriveModel, *, duration: float, dt: float = 1e-3, tau_m: Profile = None,
             u: Profile = None, tau_l: Profile = None,
             environment: Environment | None = None, sensors: Sensors | None = None,
             rng: np.random.Generator | None = None,
             x0: Mapping[str, float] | None = None) -> SimResult:
    """Open-loop run: a motor torque profile ``tau_m`` (N·m, ideal current control) or a
    duty-cycle profile ``u`` (in [-1, 1], clipped; motor electrics simulated).

    Profiles are constants, arrays with one value per step, or callables of t (vectorised or
    scalar); each is held over its step. ``tau_l`` is an external load torque (N·m, opposing
    load motion). ``x0`` sets initial states by name (``model.linear_plant().states``).
    """
    if (tau_m is None) == (u is None):
        raise ProjectError("simulate: give exactly one of tau_m (torque actuation) or u "
                           "(duty-cycle actuation)")
    environment = environment or Environment()
    sensors = sensors or Sensors()
    _check_load(environment, tau_l)
    t = _time_grid(duration, dt)
    electrics = u is not None
    if electrics:
        prof = np.clip(_profile(u, t, "u"), -1.0, 1.0)
        V = model.motor.V_supply

        def controller(k, tk, meas, x):
            return V * prof[k], prof[k], {}
    else:
        prof = _profile(tau_m, t, "tau_m")

        def controller(k, tk, meas, x):
            return prof[k], math.nan, {}

    return _run(model, t, dt, environment=environment, sensors=sensors, rng=rng,
                electrics=electrics, controller=controller,
                tau_user=_profile(tau_l, t, "tau_l"), x0=x0, mode="open_loop")


def _check_load(environment: Environment, tau_l: Profile) -> None:
    if environment.clamp is not None and tau_l is not None:
        raise ProjectError(f"simulate: an external load torque tau_l cannot act on a clamped "
                           f"output (clamp={environment.clamp!r}); remove tau_l or the clamp")


def simulate_cascade(model: DriveModel, *, duration: float, omega_ref: Profile = None,
                     tau_des: Profile = None, theta_ref: Profile = None,
                     law: Callable[[float, Measurements], float] | None = None,
                     cascade: Cascade | None = None, dt: float | None = None,
                     actuation: str | None = None, tau_l: Profile = None,
                     environment: Environment | None = None, sensors: Sensors | None = None,
                     rng: np.random.Generator | None = None,
                     x0: Mapping[str, float] | None = None) -> SimResult:
    """Closed-loop run of the discrete cascade of Section 5.3, entered at one level.

    Give exactly one of ``omega_ref`` (motor speed reference, rad/s: speed loop only),
    ``tau_des`` (output torque reference, N·m: torque + speed loops), ``theta_ref`` (load angle
    reference, rad: PD position law of eq. 5.12 with ``cascade.k_p``, ``cascade.d_p``) or
    ``law`` (any outer law ``tau_des = law(t, measurements)`` called every
    ``cascade.dt_position``, e.g. the bio-inspired controller). ``actuation`` is ``"torque"``
    (the torque command is applied directly: an ideal current loop) or ``"duty"`` (duty
    ``u = (R tau/k_t + k_e omega_hat)/V`` clipped to [-1, 1], motor electrics simulated);
    ``None`` (default) means ``"torque"``, or ``"duty"`` when ``cascade.speed_output`` is
    ``"duty"`` (the speed PI then outputs the duty itself, see :class:`Cascade`; an explicit
    ``actuation="torque"`` with it is an error). The base step ``dt`` defaults to
    ``cascade.dt_speed``.
    """
    given = [n for n, v in (("omega_ref", omega_ref), ("tau_des", tau_des),
                            ("theta_ref", theta_ref), ("law", law)) if v is not None]
    if len(given) != 1:
        raise ProjectError(f"simulate_cascade: give exactly one of omega_ref, tau_des, "
                           f"theta_ref or law (got {given or 'none'})")
    return _cascade_runs(model, duration=duration, mode=given[0],
                         refs=[{"omega_ref": omega_ref, "tau_des": tau_des,
                                "theta_ref": theta_ref, "law": law, "tau_l": tau_l}],
                         cascade=cascade, dt=dt, actuation=actuation, environment=environment,
                         sensors=sensors, rng=rng, x0=x0)[0]


def simulate_cascade_runs(model: DriveModel, *, duration: float,
                          laws: Sequence[Callable[[float, Measurements], float]],
                          tau_l: Sequence[Profile] | None = None, cascade: Cascade | None = None,
                          dt: float | None = None, actuation: str | None = None,
                          environment: Environment | None = None,
                          sensors: Sensors | None = None, rng: np.random.Generator | None = None,
                          x0: Mapping[str, float] | None = None) -> list[SimResult]:
    """Several closed-loop runs of :func:`simulate_cascade` with an outer law each
    (``law=laws[i]``, ``tau_l=tau_l[i]``) that share everything else (model, cascade settings,
    environment, sensors, start), stepped together: every :class:`SimResult` equals its own
    :func:`simulate_cascade` call bit for bit (each law has its own cascade state), at a
    fraction of the per-step cost of the runs one after the other. With ``rng`` the runs draw
    their current noise in order, as those calls one after the other with the same generator
    would."""
    laws = list(laws)
    loads = [None] * len(laws) if tau_l is None else list(tau_l)
    if not laws or len(loads) != len(laws):
        raise ProjectError(f"simulate_cascade_runs: give one or more laws and as many tau_l "
                           f"profiles (got {len(laws)} laws, {len(loads)} tau_l)")
    return _cascade_runs(model, duration=duration, mode="law",
                         refs=[{"law": f, "tau_l": tl} for f, tl in zip(laws, loads, strict=True)],
                         cascade=cascade, dt=dt, actuation=actuation, environment=environment,
                         sensors=sensors, rng=rng, x0=x0)


def _cascade_runs(model: DriveModel, *, duration: float, mode: str, refs: list[dict[str, Any]],
                  cascade: Cascade | None, dt: float | None, actuation: str | None,
                  environment: Environment | None, sensors: Sensors | None,
                  rng: np.random.Generator | None, x0: Mapping[str, float] | None
                  ) -> list[SimResult]:
    """The cascade runs entered at ``mode``, one per entry of ``refs`` (its references by
    name, absent or None for the others, and its ``tau_l``), stepped together
    (:func:`_run_stack`)."""
    if actuation not in (None, "torque", "duty"):
        raise ProjectError(f"simulate_cascade: actuation must be 'torque' or 'duty', got "
                           f"{actuation!r}")
    cascade = cascade or Cascade()
    duty_pi = cascade.speed_output == "duty"
    if duty_pi and actuation == "torque":
        raise ProjectError("simulate_cascade: Cascade(speed_output='duty') makes the speed PI "
                           "output the duty cycle, which needs the motor electrics; use "
                           "actuation='duty' (or leave it out), or speed_output='torque' for "
                           "an ideal current loop")
    if actuation is None:
        actuation = "duty" if duty_pi else "torque"
    environment = environment or Environment()
    sensors = sensors or Sensors()
    for ref in refs:
        _check_load(environment, ref["tau_l"])
    dt = cascade.dt_speed if dt is None else float(dt)
    t = _time_grid(duration, dt)
    electrics = actuation == "duty"
    runs = []
    for ref in refs:
        controller = CascadeFirmware(cascade, ecm=model.ecm, motor=model.motor, dt=dt, mode=mode,
                                     electrics=electrics,
                                     w_ref=_profile(ref.get("omega_ref"), t, "omega_ref"),
                                     tau_ref=_profile(ref.get("tau_des"), t, "tau_des"),
                                     th_ref=_profile(ref.get("theta_ref"), t, "theta_ref"),
                                     law=ref.get("law"))
        runs.append((controller, _profile(ref["tau_l"], t, "tau_l")))
    return _run_stack(model, t, dt, environment=environment, sensors=sensors, rng=rng,
                      electrics=electrics, runs=runs, x0=x0, mode=mode)
