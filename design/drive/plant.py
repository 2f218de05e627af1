"""Plants of the cascade (thesis Sections 5.3-5.3.4) as python-control LTI systems.

Every function takes a :class:`sysid.models.DriveModel` (identified or the thesis defaults) and
returns a ``control.StateSpace`` with named inputs, outputs and states. The derivations, the
state counts (why the torque closed loop is 7th order and the impedance 8th order) and the
choices made where the thesis is silent are in ``docs/design.md``.

Conventions (as in :mod:`sysid.models`): ``theta_s = theta_m/N - theta_l`` is the elastomer
torsion, ``tau_s = ECM * theta_s`` the elastomer torque (the torque the ECM estimator of the
microcontroller reconstructs, so ``tau_hat = tau_s`` in continuous time when the controller's
ECM equals the plant's), ``tau_l`` the external load torque that opposes positive load motion
(eq. 5.15).

Actuation of the speed plant ``G_omega`` (Fig. 5.10):

* ``"torque"`` (default): the speed PI output is the motor torque ``tau_m`` (N·m), applied by an
  ideal current loop; ``electrics=True`` adds the current loop as the motor's electrical lag
  ``L/R`` (the back-EMF compensated duty of the twin, :meth:`sysid.models.Motor.duty_for_torque`).
  Table 5.8's ``k_omega = 0.00312`` is in N·m per rad/s in this reading (as in the drive twin).
* ``"duty"``: the speed PI output is the duty cycle ``u`` in [-1, 1] driving ``u*V_supply``
  through the motor's R-L circuit with back-EMF; ``G_omega(0) = k_t V/(R F_vd + k_t k_e)``
  with friction kept (664 rad/s per unit duty, −56 dB) and ``V/k_e`` = 727 rad/s (−57 dB) with
  the friction compensated by the feed-forward, the default here; either is the "≈ −60 dB" of
  Fig. 5.11.

Load: ``"free"`` (the output shaft carries the drive's own output inertia ``J_l`` plus an
optional ``J_extra``, e.g. the lever) or ``"clamped"`` (``theta_l = 0``).

The rigid-body mode of a free load (a common shift of every angle changes nothing) is removed:
the load angle is replaced by the torsion ``theta_s`` (and, three-mass, the gearbox angle by the
gearbox torsion), after which the motor angle drives nothing and is dropped when no requested
output needs it. The remaining realisation is minimal for the outputs used here, so the closed
loops have no spurious pole at the origin.

The loops' firmware filters (``speed_filters``, ``torque_filters``, :mod:`design.drive.filters`)
sit on their PI's output wherever the loop is closed (the torque plant, the cascade under the
position law).

May import: control, numpy, scipy, :mod:`design.drive.filters`, :mod:`sysid.errors`,
:mod:`sysid.friction_models`, :mod:`sysid.models`, :mod:`sysid.serial` and the standard library.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import control as ct
import numpy as np
import scipy.signal

from design.drive.filters import FirmwareFilter, filter_system, firmware_controller
from sysid.errors import DataError, ProjectError
from sysid.friction_models import CoulombViscousFriction
from sysid.models import DriveModel
from sysid.serial import Record

__all__ = [
    "PIGains",
    "PDGains",
    "PlantOptions",
    "DEFAULT_OPTIONS",
    "impedance_from_loop",
    "ACTUATIONS",
    "LOADS",
    "drive_block",
    "drive_block_matrices",
    "speed_plant",
    "pi_controller",
    "speed_closed_loop",
    "torque_plant",
    "torque_closed_loop",
    "outer_closed_loop",
    "intrinsic_impedance",
    "closed_loop_impedance",
    "pd_law",
    "minimal_order",
]

ACTUATIONS = ("torque", "duty")
LOADS = ("free", "clamped")
_DRIVE_OUTPUTS = ("omega_m", "theta_m", "theta_s", "tau_s", "theta_l", "omega_l")


@dataclass(frozen=True)
class PIGains(Record):
    """PI gains ``C(s) = k + i/s`` (eqs. 5.10, 5.11); the zero is at ``i/k`` rad/s."""

    k: float
    i: float

    def __post_init__(self) -> None:
        for name in ("k", "i"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise DataError(f"PI gain {name!r} must be a finite number >= 0, got {v!r}")
        object.__setattr__(self, "k", float(self.k))
        object.__setattr__(self, "i", float(self.i))

    @property
    def zero_rad_s(self) -> float:
        return self.i / self.k if self.k > 0 else math.inf



@dataclass(frozen=True)
class PDGains(Record):
    """Position PD of eq. (5.12): ``tau_des = k_p (theta_ref - theta_l) - d_p omega_l``.

    ``k_p`` is the virtual spring (N·m/rad), ``d_p`` the virtual damper (N·m·s/rad).
    """

    k_p: float
    d_p: float

    def __post_init__(self) -> None:
        for name in ("k_p", "d_p"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise DataError(f"PD gain {name!r} must be a finite number >= 0, got {v!r}")
        object.__setattr__(self, "k_p", float(self.k_p))
        object.__setattr__(self, "d_p", float(self.d_p))



@dataclass(frozen=True)
class PlantOptions(Record):
    """How the drive is modelled for the design (docs/design.md, "Plant choices").

    ``actuation``: ``"duty"`` (default; the speed-PI output scales the duty cycle, Section
    5.3.1) or ``"torque"`` (ideal current loop). ``electrics``: with torque actuation, add the
    back-EMF compensated current loop as the lag ``L/R``. ``friction_compensated``: the
    feed-forward ``S_v,ff`` cancels the motor friction (the thesis's assumption) so the plant
    keeps no motor friction; False keeps ``friction.viscous``. ``J_extra``: inertia added at a
    free load (a lever), kg·m².
    """

    actuation: str = "duty"
    electrics: bool = False
    friction_compensated: bool = True
    J_extra: float = 0.0

    def __post_init__(self) -> None:
        _check(self.actuation, ACTUATIONS, "actuation")
        if not (math.isfinite(self.J_extra) and self.J_extra >= 0):
            raise DataError(f"J_extra must be finite and >= 0, got {self.J_extra!r}")




def _check(value: str, allowed: tuple[str, ...], what: str) -> None:
    if value not in allowed:
        raise ProjectError(f"{what} must be one of {', '.join(allowed)}; got {value!r}")


def _hashable(*args) -> bool:
    """True when ``args`` can key a cache (frozen dataclasses of floats are hashable)."""
    try:
        hash(args)
    except TypeError:
        return False
    return True


#: the default plant choices (duty actuation, friction compensated)
DEFAULT_OPTIONS = PlantOptions()


def minimal_order(sys: ct.StateSpace, *, tol: float = 1e-9) -> int:
    """Order of a minimal realisation of a SISO system (numerator/denominator cancellation is
    not used: controllable and observable subspaces from the staircase decomposition)."""
    tf = ct.ss2tf(sys)
    den = np.trim_zeros(np.asarray(tf.den[0][0], float), "f")
    num = np.trim_zeros(np.asarray(tf.num[0][0], float), "f")
    poles = np.roots(den)
    zeros = np.roots(num) if num.size > 1 else np.zeros(0)
    n = poles.size
    used = np.zeros(zeros.size, bool)
    for p in poles:
        if zeros.size == 0:
            break
        d = np.abs(zeros - p) / max(1.0, abs(p))
        d[used] = np.inf
        j = int(np.argmin(d))
        if d[j] < 1e-6:
            used[j] = True
            n -= 1
    return int(n)


def drive_block(model: DriveModel, *, load: str = "free",
                options: PlantOptions = DEFAULT_OPTIONS,
                outputs: tuple[str, ...] = ("omega_m", "theta_s", "tau_s")) -> ct.StateSpace:
    """The drive mechanics (+ motor electrics) with inputs ``[act, "tau_l"]``: the matrices
    of :func:`drive_block_matrices` as a named python-control StateSpace."""
    A, B, C, D, states = _drive_block(model, load=load, options=options, outputs=outputs)
    act = "u" if options.actuation == "duty" else "tau_m"
    return ct.ss(A, B, C, D, inputs=[act, "tau_l"], outputs=list(outputs), states=states,
                 name=f"drive_{load}")


def drive_block_matrices(model: DriveModel, *, load: str = "free",
                         options: PlantOptions = DEFAULT_OPTIONS,
                         outputs: tuple[str, ...] = ("omega_m", "theta_s", "tau_s")
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, C, D)`` of :func:`drive_block` without building the StateSpace (the robust
    gate stacks them for hundreds of draws, :mod:`design.drive.robust.loops`)."""
    return _drive_block(model, load=load, options=options, outputs=outputs)[:4]


def _drive_block(model: DriveModel, *, load: str, options: PlantOptions,
                 outputs: tuple[str, ...]) -> tuple:
    """The drive mechanics (+ motor electrics) with inputs ``[act, "tau_l"]``.

    ``act`` is ``"tau_m"`` (torque actuation) or ``"u"`` (duty). Outputs are chosen from
    ``omega_m, theta_m, theta_s, tau_s, theta_l, omega_l`` (``theta_l``/``omega_l`` only for a
    free load). The motor friction is compensated by the feed-forward
    ``S_v,ff = F_vd omega + F_vs sign(omega)`` of Section 5.3.1 (``friction_compensated``, the
    thesis's assumption) or kept as its viscous part.
    """
    _check(load, LOADS, "load")
    bad = [o for o in outputs if o not in _DRIVE_OUTPUTS]
    if bad:
        raise DataError(f"drive_block: unknown output(s) {bad}; choose from {_DRIVE_OUTPUTS}")
    if load == "clamped" and ({"theta_l", "omega_l"} & set(outputs)):
        raise DataError("drive_block: theta_l/omega_l are zero with a clamped load")
    duty = options.actuation == "duty"
    with_rl = duty or options.electrics
    if options.friction_compensated:
        model = dataclasses.replace(model, friction=CoulombViscousFriction(F_vd=0.0, F_vs=0.0))
    lin = model.linear_plant(clamp="load" if load == "clamped" else None, electrics=with_rl,
                             J_extra=options.J_extra if load == "free" else 0.0)
    A, B, C, D = lin.A.copy(), lin.B[:, :2].copy(), lin.C.copy(), lin.D[:, :2].copy()
    states = list(lin.states)
    if with_rl and not duty:
        # torque command through the back-EMF compensated current loop: the terminal voltage
        # v = R tau_cmd/k_t + k_e omega_m, so L di/dt = R (tau_cmd/k_t - i): a first-order lag.
        mot = model.motor
        ii, iw = states.index("i_m"), states.index("omega_m")
        A[ii, iw] += mot.k_e / mot.L
        B[:, 0] = B[:, 0] * mot.R / mot.k_t
    elif duty:
        B[:, 0] = B[:, 0] * model.motor.V_supply
    # relative coordinates: angle states other than theta_m become torsions theta_m/N - angle
    n = len(states)
    T = np.eye(n)
    im = states.index("theta_m")
    for name in ("theta_g", "theta_l"):
        if name in states:
            j = states.index(name)
            T[j, :] = 0.0
            T[j, im] = 1.0 / model.N
            T[j, j] = -1.0
            states[j] = {"theta_g": "delta_g", "theta_l": "theta_s"}[name]
    Ti = np.linalg.inv(T)
    A, B, C = T @ A @ Ti, T @ B, C @ Ti
    oi = {s: i for i, s in enumerate(lin.outputs)}
    rows = [oi[o] for o in outputs]
    C, D = C[rows], D[rows]
    # drop theta_m when nothing depends on it (free load: the rigid-body mode)
    scale = max(1.0, float(np.max(np.abs(A))))
    if (np.all(np.abs(A[:, im]) <= 1e-12 * scale)
            and np.all(np.abs(C[:, im]) <= 1e-12 * max(1.0, float(np.max(np.abs(C)))))):
        keep = [j for j in range(n) if j != im]
        A, B, C = A[np.ix_(keep, keep)], B[keep], C[:, keep]
        states = [states[j] for j in keep]
    return A, B, C, D, states


def speed_plant(model: DriveModel, *, load: str = "free",
                options: PlantOptions = DEFAULT_OPTIONS) -> ct.StateSpace:
    """``G_omega(s)``: control signal (duty ``u`` or ``tau_m``) -> motor speed ``omega_m``."""
    blk = drive_block(model, load=load, options=options, outputs=("omega_m",))
    return ct.ss(blk.A, blk.B[:, :1], blk.C, blk.D[:, :1], inputs=[blk.input_labels[0]],
                 outputs=["omega_m"], states=blk.state_labels, name="G_omega")


def pi_controller(gains: PIGains, *, inp: str, out: str, name: str,
                  filters: tuple[FirmwareFilter, ...] = ()) -> ct.StateSpace:
    """``C(s) = k + i/s`` as a one-state StateSpace (state: the integral of the error); with
    ``filters``, THE firmware controller (:func:`design.drive.filters.firmware_controller`:
    the filters' prototypes on the PI's output) with these signal names."""
    if not filters:
        return ct.ss([[0.0]], [[1.0]], [[gains.i]], [[gains.k]], inputs=[inp], outputs=[out],
                     states=[f"{name}_int"], name=name)
    K = firmware_controller(gains, filters)
    return ct.ss(K.A, K.B, K.C, K.D, inputs=[inp], outputs=[out],
                 states=[f"{name}_x{j}" for j in range(K.nstates)], name=name)


def _connect(parts: list, inplist: list[str], outlist: list[str], name: str) -> ct.StateSpace:
    """``control.interconnect`` with the external signals keeping their names."""
    return ct.interconnect(parts, inplist=inplist, outlist=outlist, inputs=inplist,
                           outputs=outlist, name=name)


def _rename(W: ct.StateSpace, rename: dict[str, str], name: str) -> ct.StateSpace:
    return ct.ss(W.A, W.B, W.C, W.D, inputs=list(W.input_labels),
                 outputs=[rename.get(o, o) for o in W.output_labels],
                 states=list(W.state_labels), name=name)


def speed_closed_loop(model: DriveModel, speed: PIGains, *, load: str = "free",
                      options: PlantOptions = DEFAULT_OPTIONS,
                      outputs: tuple[str, ...] = ("omega_m", "theta_s", "tau_s"),
                      speed_filters: tuple[FirmwareFilter, ...] = ()) -> ct.StateSpace:
    """Speed loop closed with ``C_omega`` (eq. 5.10; with the ``speed_filters`` on its
    output): inputs ``omega_ref``, ``tau_l``; outputs ``outputs`` plus the control signal
    (``u`` or ``tau_m``)."""
    outs = tuple(dict.fromkeys(("omega_m",) + tuple(outputs)))
    blk = drive_block(model, load=load, options=options, outputs=outs)
    act = blk.input_labels[0]
    C = pi_controller(speed, inp="e_omega", out=act, name="C_omega", filters=speed_filters)
    err = ct.summing_junction(inputs=["omega_ref", "-omega_m"], output="e_omega")
    return _connect([blk, C, err], ["omega_ref", "tau_l"], list(outs) + [act], "W_omega")


def torque_plant(model: DriveModel, speed: PIGains, *, load: str = "clamped",
                 options: PlantOptions = DEFAULT_OPTIONS,
                 speed_filters: tuple[FirmwareFilter, ...] = ()) -> ct.StateSpace:
    """The plant of the torque PI: ``omega_ref`` (the torque PI output, Fig. 5.8(c): a
    velocity-sourced SEA) -> closed speed loop (with its ``speed_filters``) -> drive -> ECM ->
    ``tau_hat``."""
    _check(load, LOADS, "load")
    key = (model, speed, load, options, tuple(speed_filters))
    if _hashable(*key):
        A, B, C, D, labels = _torque_plant_matrices(*key)
    else:  # pragma: no cover - every DriveModel of the package is hashable
        A, B, C, D, labels = _torque_plant_matrices.__wrapped__(*key)
    return ct.ss(A, B, C, D, inputs=["omega_ref"], outputs=["tau_hat"], states=list(labels),
                 name="G_tau")


@functools.lru_cache(maxsize=16)
def _torque_plant_matrices(model: DriveModel, speed: PIGains, load: str,
                           options: PlantOptions,
                           speed_filters: tuple[FirmwareFilter, ...]) -> tuple:
    """(A, B, C, D, state labels) of :func:`torque_plant`, read-only, cached per arguments
    (one design evaluates the same plant a dozen times)."""
    W = speed_closed_loop(model, speed, load=load, options=options,
                          outputs=("omega_m", "tau_s"), speed_filters=speed_filters)
    j = W.output_labels.index("tau_s")
    mats = tuple(np.array(M, dtype=float) for M in (W.A, W.B[:, :1], W.C[[j]], W.D[[j], :1]))
    for M in mats:
        M.setflags(write=False)
    return (*mats, tuple(W.state_labels))


def _cascade_parts(model, speed, torque, load, options, outs, filters=((), ())):
    """The cascade's blocks; ``filters``: the (speed, torque) loops' firmware filters."""
    blk = drive_block(model, load=load, options=options, outputs=outs)
    act = blk.input_labels[0]
    Cw = pi_controller(speed, inp="e_omega", out=act, name="C_omega", filters=filters[0])
    ew = ct.summing_junction(inputs=["omega_ref", "-omega_m"], output="e_omega")
    Ct = pi_controller(torque, inp="e_tau", out="omega_ref", name="C_tau", filters=filters[1])
    et = ct.summing_junction(inputs=["tau_des", "-tau_s"], output="e_tau")
    return [blk, Cw, ew, Ct, et]


def torque_closed_loop(model: DriveModel, speed: PIGains, torque: PIGains, *,
                       load: str = "clamped", options: PlantOptions = DEFAULT_OPTIONS,
                       outputs: tuple[str, ...] = ()) -> ct.StateSpace:
    """``W_tau``: inputs ``tau_des``, ``tau_l``; outputs ``tau_hat``, then ``outputs`` (drive
    signals) and ``omega_ref`` (the torque PI output). State counts: docs/design.md."""
    _check(load, LOADS, "load")
    key = (model, speed, torque, load, options, tuple(outputs))
    if _hashable(*key):
        A, B, C, D, ins, outs, states = _torque_closed_loop_matrices(*key)
    else:  # pragma: no cover - every DriveModel of the package is hashable
        A, B, C, D, ins, outs, states = _torque_closed_loop_matrices.__wrapped__(*key)
    return ct.ss(A, B, C, D, inputs=list(ins), outputs=list(outs), states=list(states),
                 name="W_tau")


@functools.lru_cache(maxsize=16)
def _torque_closed_loop_matrices(model: DriveModel, speed: PIGains, torque: PIGains,
                                 load: str, options: PlantOptions,
                                 outputs: tuple[str, ...]) -> tuple:
    """Read-only matrices and labels of :func:`torque_closed_loop`, cached per arguments (the
    bio-inspired impedance comparison closes its law on the same loop for every co-activation).
    """
    outs = tuple(dict.fromkeys(("omega_m", "tau_s") + tuple(outputs)))
    parts = _cascade_parts(model, speed, torque, load, options, outs)
    rest = [o for o in outs if o != "tau_s" and (o in outputs)]
    W = _rename(_connect(parts, ["tau_des", "tau_l"], ["tau_s"] + rest + ["omega_ref"],
                         "W_tau"), {"tau_s": "tau_hat"}, "W_tau")
    mats = tuple(np.array(M, dtype=float) for M in (W.A, W.B, W.C, W.D))
    for M in mats:
        M.setflags(write=False)
    return (*mats, tuple(W.input_labels), tuple(W.output_labels), tuple(W.state_labels))


def pd_law(gains: PDGains) -> ct.TransferFunction:
    """The PD law of eq. (5.12) as ``K(s) = k_p + d_p s`` on ``theta_ref - theta_l``."""
    return ct.tf([gains.d_p, gains.k_p], [1.0])


@functools.lru_cache(maxsize=16)
def _cascade_free(model: DriveModel, speed: PIGains, torque: PIGains,
                  options: PlantOptions, filters: tuple = ((), ())) -> tuple:
    """The cascade on a free load with the outer law open: inputs ``tau_des``, ``tau_l``;
    outputs ``theta_l``, ``omega_l``, ``tau_s``. Cached per (model, gains, options): the PD
    grids of Sections 5.3.3/5.3.4 close this one system with a hundred static gains.
    Returned as read-only arrays ``(A, B, C, D, state_labels)``."""
    outs = ("omega_m", "tau_s", "theta_l", "omega_l")
    parts = _cascade_parts(model, speed, torque, "free", options, outs, filters)
    W = _connect(parts, ["tau_des", "tau_l"], ["theta_l", "omega_l", "tau_s"], "W_open")
    mats = tuple(np.array(M, dtype=float) for M in (W.A, W.B, W.C, W.D))
    for M in mats:
        M.setflags(write=False)
    return (*mats, tuple(W.state_labels))


def _filtered_input(A, B, C, D, F: ct.StateSpace) -> tuple[np.ndarray, ...]:
    """The open cascade ``(A, B, C, D)`` with the SISO ``F`` in series on its first input
    (the position law's firmware filters on ``tau_des``): states ``[x; x_F]``."""
    Af, Bf, Cf, Df = (np.atleast_2d(np.asarray(M, float)) for M in (F.A, F.B, F.C, F.D))
    n, m = A.shape[0], Af.shape[0]
    b_u = B[:, :1]
    A2 = np.block([[A, b_u @ Cf], [np.zeros((m, n)), Af]])
    B2 = np.block([[b_u * Df[0, 0], B[:, 1:]], [Bf, np.zeros((m, B.shape[1] - 1))]])
    C2 = np.hstack([C, D[:, :1] @ Cf])
    D2 = np.hstack([D[:, :1] * Df[0, 0], D[:, 1:]])
    return A2, B2, C2, D2


def _close_pd(model: DriveModel, speed: PIGains, torque: PIGains, outer: PDGains,
              options: PlantOptions, filters: tuple = ((), ())) -> ct.StateSpace:
    """Eq. (5.12) closed on the cached open cascade by plain state-space algebra:
    ``tau_des = k_p theta_ref - k_p theta_l - d_p omega_l`` (a static law, so the closed loop
    has the open cascade's states in the same order as ``control.interconnect`` gives).
    ``filters``: the (speed, torque[, position]) loops' firmware filters; the position ones
    (their continuous prototypes) sit between the law and the torque loop's reference, their
    states last; the ``tau_des`` output is the demand after them."""
    inner = tuple(filters[:2])
    if _hashable(model, speed, torque, options, inner):
        A, B, C, D, labels = _cascade_free(model, speed, torque, options, inner)
    else:  # pragma: no cover - every DriveModel of the package is hashable
        A, B, C, D, labels = _cascade_free.__wrapped__(model, speed, torque, options, inner)
    F = filter_system(filters[2]) if len(filters) > 2 and filters[2] else None
    if F is not None:
        A, B, C, D = _filtered_input(A, B, C, D, F)
        labels = tuple(labels) + tuple(f"position_filter[{j}]"
                                       for j in range(A.shape[0] - len(labels)))
    K = np.array([outer.k_p, outer.d_p])           # on (theta_l, omega_l), rows 0 and 1
    b_u, b_l = B[:, 0], B[:, 1]
    den = 1.0 + K @ D[:2, 0]
    if abs(den) <= 1e-12:   # pragma: no cover - the drive has no feed-through to theta_l
        raise DataError("the PD law makes an algebraic loop with the cascade (1 + K D = 0)")
    f_x = -(K @ C[:2]) / den                        # tau_des = f_x x + f_r theta_ref + f_l tau_l
    f_r = outer.k_p / den
    f_l = -(K @ D[:2, 1]) / den
    Acl = A + np.outer(b_u, f_x)
    Bcl = np.column_stack([b_u * f_r, b_l + b_u * f_l])
    out_x, out_d = f_x, np.array([f_r, f_l])        # tau_des: the law's output ...
    if F is not None:                               # ... through the position filters
        n_f = int(F.nstates)
        Cf = np.zeros(A.shape[0])
        Cf[-n_f:] = np.asarray(F.C, float)[0]
        Df = float(np.asarray(F.D, float)[0, 0])
        out_x, out_d = Cf + Df * f_x, Df * out_d
    Ccl = np.vstack([C + np.outer(D[:, 0], f_x), out_x])
    Dcl = np.vstack([np.column_stack([D[:, 0] * f_r, D[:, 1] + D[:, 0] * f_l]), out_d])
    return ct.ss(Acl, Bcl, Ccl, Dcl, inputs=["theta_ref", "tau_l"],
                 outputs=["theta_l", "omega_l", "tau_hat", "tau_des"], states=list(labels),
                 name="W_p")


def outer_closed_loop(model: DriveModel, speed: PIGains, torque: PIGains,
                      outer: PDGains | ct.TransferFunction | ct.StateSpace, *,
                      options: PlantOptions = DEFAULT_OPTIONS,
                      speed_filters: tuple[FirmwareFilter, ...] = (),
                      torque_filters: tuple[FirmwareFilter, ...] = (),
                      position_filters: tuple[FirmwareFilter, ...] = ()) -> ct.StateSpace:
    """The whole cascade with an outer torque law on a free load. ``outer`` is
    :class:`PDGains` (eq. 5.12: ``tau_des = k_p (theta_ref - theta_l) - d_p omega_l``, the
    derivative on the measured speed only) or any proper continuous SISO LTI ``K(s)`` with
    ``tau_des = K(s) (theta_ref - theta_l)``. Inputs ``theta_ref``, ``tau_l``; outputs
    ``theta_l``, ``omega_l``, ``tau_hat``, ``tau_des``.

    The PD law is closed on a cached open cascade (:func:`_close_pd`, equal to the
    ``control.interconnect`` result to round-off, tests/test_plant.py); a dynamic law is
    interconnected. ``speed_filters``, ``torque_filters``, ``position_filters`` (PD only):
    the loops' firmware filters."""
    filters = (tuple(speed_filters), tuple(torque_filters))
    if isinstance(outer, PDGains):
        return _close_pd(model, speed, torque, outer, options,
                         filters + ((tuple(position_filters),) if position_filters else ()))
    if position_filters:
        raise DataError("position_filters are for the PD law; put them in a dynamic outer law")
    outs = ("omega_m", "tau_s", "theta_l", "omega_l")
    parts = _cascade_parts(model, speed, torque, "free", options, outs, filters)
    if not isinstance(outer, ct.TransferFunction | ct.StateSpace) or outer.ninputs != 1 \
            or outer.noutputs != 1:
        raise DataError("outer law must be PDGains or a SISO control.TransferFunction")
    if outer.dt not in (None, 0):
        raise DataError("outer law must be continuous for the continuous cascade")
    Ks = ct.ss(outer)
    parts.append(ct.ss(Ks.A, Ks.B, Ks.C, Ks.D, inputs=["e_p"], outputs=["tau_des"],
                       name="K"))
    parts.append(ct.summing_junction(inputs=["theta_ref", "-theta_l"], output="e_p"))
    W = _connect(parts, ["theta_ref", "tau_l"], ["theta_l", "omega_l", "tau_s", "tau_des"],
                 "W_p")
    return _rename(W, {"tau_s": "tau_hat"}, "W_p")


def intrinsic_impedance(model: DriveModel, *, J_extra: float = 0.0) -> ct.TransferFunction:
    """``Z_L(s) = J_L s + d_L + ECM(s)/s`` (eq. 5.16): motor at rest, output impedance."""
    ecm = model.ecm
    J = model.J_l + J_extra
    num = np.polyadd(np.polymul([J, model.d_l, 0.0], ecm.den), ecm.num)
    den = np.polymul([1.0, 0.0], ecm.den)
    return ct.tf(num, den, inputs="omega_l", outputs="tau", name="Z_intrinsic")


def impedance_from_loop(W: ct.StateSpace) -> ct.TransferFunction:
    """``Z = -T_L/Omega_L`` (eq. 5.14) from a closed loop with input ``tau_l`` and output
    ``omega_l`` (reference held at 0): ``Z = -1/H``."""
    i, j = W.input_labels.index("tau_l"), W.output_labels.index("omega_l")
    # scipy's ss2tf is what control.ss2tf runs without slycot (same coefficients), minus the
    # per-call wrapper cost (a failed slycot import each time)
    num2, den = scipy.signal.ss2tf(np.asarray(W.A), np.asarray(W.B)[:, i:i + 1],
                                   np.asarray(W.C)[[j]], np.asarray(W.D)[[j], i:i + 1])
    num = np.trim_zeros(np.asarray(num2[0], float), "f")
    den = np.trim_zeros(np.asarray(den, float), "f")
    if num.size == 0:
        raise DataError("the load speed does not respond to the load torque")
    return ct.tf(-den, num, inputs="omega_l", outputs="tau", name="Z_closed_loop")


def closed_loop_impedance(model: DriveModel, speed: PIGains, torque: PIGains,
                          outer: PDGains | ct.TransferFunction | ct.StateSpace, *,
                          options: PlantOptions = DEFAULT_OPTIONS,
                          speed_filters: tuple[FirmwareFilter, ...] = (),
                          torque_filters: tuple[FirmwareFilter, ...] = (),
                          position_filters: tuple[FirmwareFilter, ...] = ()
                          ) -> ct.TransferFunction:
    """``Z_L(s) = -T_L/(s Theta_L)`` (eq. 5.14) of the controlled joint with an outer law; for
    the PD law the denominator of ``Omega_L/T_L`` is the thesis's 8th order (plus the loops'
    filter states; ``position_filters``: the PD's)."""
    return impedance_from_loop(outer_closed_loop(model, speed, torque, outer, options=options,
                                                 speed_filters=speed_filters,
                                                 torque_filters=torque_filters,
                                                 position_filters=position_filters))
