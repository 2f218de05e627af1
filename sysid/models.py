"""The drive twin's parts: elastomer coupling, gearbox, motor and the drive model.

The friction models are in :mod:`sysid.friction_models` (the drive model holds one of them); the
validation helpers and the parts' JSON round trip in :mod:`sysid.parts`.

Everything here is a frozen dataclass with thesis defaults, validated on construction, with a
JSON round trip (``to_dict()`` / ``from_dict()``). References are to chapter 5 of the thesis
(Annunziata, "Bio-inspired control concepts for elastic rotatory joint drives", PhD thesis,
Bielefeld University, 2013); the derivations are in ``docs/drive_model.md``.

Sign conventions (docs/interface.md, "Canonical log signals"):

* ``theta_m`` motor angle (high-speed side), ``theta_g`` gearbox output angle, ``theta_l`` load
  angle, ``theta_s = theta_g - theta_l`` elastomer torsion.
* ``tau_s = ECM * theta_s`` is the torque the elastomer transmits to the load (eq. 5.1).
* ``tau_l`` in the LTI models is the external load torque of eq. (5.5): it *opposes* positive
  load motion, ``J_l * theta_l'' = tau_s - d_l * omega_l - tau_l``.
* Friction torques oppose motion: ``tau_DF(omega) > 0`` for ``omega > 0``.

Nothing here imports matplotlib; the only heavy dependency is python-control for the LTI forms.

May import: control, numpy, :mod:`sysid.errors`, :mod:`sysid.friction_models`,
:mod:`sysid.parts` and the standard library.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar

import control
import numpy as np

from sysid.errors import ArtifactError, ProjectError
from sysid.friction_models import CoulombViscousFriction, FrictionModel, friction_from_dict
from sysid.parts import Part, check_positive

__all__ = [
    "ECM",
    "LinearGearbox",
    "CubicGearbox",
    "Motor",
    "DriveModel",
    "LinearPlant",
    "gearbox_from_dict",
    "MODEL_KINDS",
]

MODEL_KINDS = ("rigid", "two_mass", "three_mass")


# ---------------------------------------------------------------------------------------------
# elastomer coupling model, eq. (5.1), Table 5.2
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ECM(Part):
    """Elastomer coupling model (Section 5.1.2, eq. 5.1, Table 5.2).

    Two Kelvin-Voigt elements (spring ``k_i`` parallel to damper ``d_i``) in series with a spring
    ``k3``: ``1/ECM(s) = 1/(k1 + d1 s) + 1/(k2 + d2 s) + 1/k3``. ``ECM(s)`` maps the torsion
    ``theta_s`` (rad) to the transmitted torque ``tau_s`` (N·m)::

        ECM(s) = k3 (d1 s + k1)(d2 s + k2)
                 / (d1 d2 s² + (k1 d2 + k2 d1 + k3 d1 + k3 d2) s + k1 k2 + k1 k3 + k2 k3)

    State space (:meth:`state_space`): states are the deflections ``x1, x2`` (rad) of the two
    Kelvin-Voigt elements; the series spring carries ``tau_s = k3 (theta_s - x1 - x2)`` and each
    element obeys ``d_i x_i' = tau_s - k_i x_i``. No derivative of the input is needed and the
    direct feed-through is ``k3`` (the instantaneous stiffness).
    """

    k1: float = 217.89
    k2: float = 32.30
    k3: float = 99.52
    d1: float = 124.42
    d2: float = 771.19

    kind: ClassVar[str | None] = "ecm"

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, check_positive("ECM", f.name, getattr(self, f.name)))

    # -- transfer function and derived numbers ------------------------------------------------
    @property
    def num(self) -> list[float]:
        """Numerator coefficients of ECM(s), highest power first."""
        k1, k2, k3, d1, d2 = self.k1, self.k2, self.k3, self.d1, self.d2
        return [k3 * d1 * d2, k3 * (k1 * d2 + k2 * d1), k3 * k1 * k2]

    @property
    def den(self) -> list[float]:
        """Denominator coefficients of ECM(s), highest power first."""
        k1, k2, k3, d1, d2 = self.k1, self.k2, self.k3, self.d1, self.d2
        return [d1 * d2, k1 * d2 + k2 * d1 + k3 * d1 + k3 * d2, k1 * k2 + k1 * k3 + k2 * k3]

    def tf(self) -> control.TransferFunction:
        """ECM(s) as a python-control TransferFunction, torsion (rad) -> torque (N·m)."""
        return control.tf(self.num, self.den, inputs="theta_s", outputs="tau_s", name="ECM")

    @property
    def static_stiffness(self) -> float:
        """ECM(0) = 1/(1/k1 + 1/k2 + 1/k3) in N·m/rad (≈ 21.9 for Table 5.2)."""
        return 1.0 / (1.0 / self.k1 + 1.0 / self.k2 + 1.0 / self.k3)

    @property
    def high_frequency_stiffness(self) -> float:
        """lim ECM(jω) for ω -> ∞ = k3 (the dampers lock, only the series spring deflects)."""
        return self.k3

    def frequency_response(self, omega: Any) -> np.ndarray:
        """ECM(jω) (complex, N·m/rad) on the angular frequencies ``omega`` (rad/s)."""
        s = 1j * np.asarray(omega, dtype=float)
        return 1.0 / (1.0 / (self.k1 + self.d1 * s) + 1.0 / (self.k2 + self.d2 * s) + 1.0 / self.k3)

    def impedance(self, omega: Any) -> np.ndarray:
        """Mechanical impedance Z(jω) = ECM(jω)/(jω) (N·m·s/rad), velocity -> torque one-port.

        Passive for every positive parameter set: ``Re Z(jω) = Im ECM(jω)/ω`` and
        ``Im(1/ECM) = Σ Im 1/(k_i + j d_i ω) = -Σ d_i ω/(k_i² + d_i² ω²) <= 0``, so
        ``Im ECM = -|ECM|² Im(1/ECM) >= 0`` (eq. 5.16 uses this term for the intrinsic impedance).
        """
        omega = np.asarray(omega, dtype=float)
        return self.frequency_response(omega) / (1j * omega)

    def state_space(self) -> control.StateSpace:
        """States ``x1, x2`` (Kelvin-Voigt deflections, rad); input theta_s, output tau_s."""
        A, B, C, D = self.matrices()
        return control.ss(A, B, C, D, inputs=["theta_s"], outputs=["tau_s"],
                          states=["x1", "x2"], name="ECM")

    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, C, D) of :meth:`state_space` as numpy arrays."""
        k1, k2, k3, d1, d2 = self.k1, self.k2, self.k3, self.d1, self.d2
        A = np.array([[-(k1 + k3) / d1, -k3 / d1], [-k3 / d2, -(k2 + k3) / d2]])
        B = np.array([[k3 / d1], [k3 / d2]])
        C = np.array([[-k3, -k3]])
        D = np.array([[k3]])
        return A, B, C, D

    def steady_state(self, theta_s: float) -> np.ndarray:
        """Kelvin-Voigt deflections ``[x1, x2]`` at rest under a constant torsion."""
        tau = self.static_stiffness * theta_s
        return np.array([tau / self.k1, tau / self.k2])

    def energy(self, x1: Any, x2: Any, tau_s: Any) -> np.ndarray:
        """Elastic energy (J) stored in the three springs: ½k1x1² + ½k2x2² + ½tau_s²/k3."""
        return 0.5 * (self.k1 * np.square(x1) + self.k2 * np.square(x2)
                      + np.square(tau_s) / self.k3)


# ---------------------------------------------------------------------------------------------
# gearbox torsional stiffness, Section 5.2.1, Table 5.5
# ---------------------------------------------------------------------------------------------

# Flexspline structural damping d_FS is not identified in the thesis ("can be neglected",
# Section 5.2.1). 0.03 N·m·s/rad gives the three-mass gearbox mode (k_FS = 5718 N·m/rad against
# J_tot,G = 4.35e-6 kg·m², ω ≈ 3.6e4 rad/s) a damping ratio of ≈ 0.1; see docs/drive_model.md.
D_FS_DEFAULT = 0.03


@dataclass(frozen=True)
class LinearGearbox(Part):
    """``tau_k,FS,L = k_fs * delta`` with ``delta = theta_m/N - theta_g`` (Table 5.5: 5718)."""

    k_fs: float = 5718.0
    d_fs: float = D_FS_DEFAULT
    kind: ClassVar[str | None] = "linear"

    def __post_init__(self) -> None:
        object.__setattr__(self, "k_fs", check_positive("LinearGearbox", "k_fs", self.k_fs))
        object.__setattr__(self, "d_fs", check_positive("LinearGearbox", "d_fs", self.d_fs,
                                                         allow_zero=True))

    @property
    def stiffness(self) -> float:
        """Small-torsion (tangent at 0) stiffness, N·m/rad."""
        return self.k_fs

    def torque(self, torsion: Any) -> np.ndarray:
        return self.k_fs * np.asarray(torsion, dtype=float)

    def tangent_stiffness(self, torsion: Any) -> np.ndarray:
        return np.full_like(np.asarray(torsion, dtype=float), self.k_fs)


@dataclass(frozen=True)
class CubicGearbox(Part):
    """``tau_k,FS,C = k_fs1*delta + k_fs3*delta³`` (Table 5.5: 4834 N·m/rad, 4710e5 N·m/rad³)."""

    k_fs1: float = 4834.0
    k_fs3: float = 4710e5
    d_fs: float = D_FS_DEFAULT
    kind: ClassVar[str | None] = "cubic"

    def __post_init__(self) -> None:
        object.__setattr__(self, "k_fs1", check_positive("CubicGearbox", "k_fs1", self.k_fs1))
        object.__setattr__(self, "k_fs3", check_positive("CubicGearbox", "k_fs3", self.k_fs3,
                                                          allow_zero=True))
        object.__setattr__(self, "d_fs", check_positive("CubicGearbox", "d_fs", self.d_fs,
                                                         allow_zero=True))

    @property
    def stiffness(self) -> float:
        return self.k_fs1

    def torque(self, torsion: Any) -> np.ndarray:
        d = np.asarray(torsion, dtype=float)
        return self.k_fs1 * d + self.k_fs3 * d ** 3

    def tangent_stiffness(self, torsion: Any) -> np.ndarray:
        d = np.asarray(torsion, dtype=float)
        return self.k_fs1 + 3.0 * self.k_fs3 * d ** 2


_GEARBOXES: dict[str, type] = {c.kind: c for c in (LinearGearbox, CubicGearbox)}


def gearbox_from_dict(data: Mapping[str, Any]) -> LinearGearbox | CubicGearbox:
    kind = data.get("type") if isinstance(data, Mapping) else None
    if kind not in _GEARBOXES:
        raise ArtifactError(f"gearbox: 'type' must be one of {sorted(_GEARBOXES)}, got {kind!r}")
    return _GEARBOXES[kind].from_dict(data)


# ---------------------------------------------------------------------------------------------
# motor electrics (Maxon EC 45 flat, 50 W, 24 V; Section 5.1.1)
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Motor(Part):
    """BLDC motor electrics: duty ``u`` in [-1, 1] -> ``u * V_supply`` -> R-L -> i -> ``k_t i``.

    ``L di/dt = u V_supply - R i - k_e omega_m``, ``tau_m = k_t i`` (SI units, ``k_e = k_t``).
    Datasheet-style values for a Maxon EC 45 flat 50 W 24 V (docs/drive_model.md, "Motor"):
    ``k_t = 33.0 mN·m/A`` and ``R = 0.69 Ω`` chosen so that the mechanical time constant
    ``R J_eff / k_t²`` with the Table 5.7 motor-side inertia is the 11.8 ms of footnote 2 in
    Section 5.2.2; ``L = 0.5 mH``; no-load speed ``V/k_e ≈ 727 rad/s`` against the catalogue's
    700 rad/s maximum (Table 5.8 footnote 8). ``i_max = 4.5 A`` makes ``N k_t i_max ≈ 14.9 N·m``,
    the ~15 N·m maximum output torque of Table 5.1.
    """

    R: float = 0.69
    L: float = 0.5e-3
    k_t: float = 33.0e-3
    V_supply: float = 24.0
    i_max: float = 4.5
    omega_max: float = 700.0
    kind: ClassVar[str | None] = None

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, check_positive("Motor", f.name,
                                                             getattr(self, f.name)))

    @property
    def k_e(self) -> float:
        """Back-EMF constant (V·s/rad), equal to ``k_t`` in SI units."""
        return self.k_t

    @property
    def tau_max(self) -> float:
        """Largest motor torque the current limit allows, ``k_t * i_max`` (N·m)."""
        return self.k_t * self.i_max

    @property
    def electrical_time_constant(self) -> float:
        """``L / R`` (s)."""
        return self.L / self.R

    @property
    def no_load_speed(self) -> float:
        """``V_supply / k_e`` (rad/s)."""
        return self.V_supply / self.k_e

    def mechanical_time_constant(self, inertia: float) -> float:
        """``R J / k_t²`` (s) for a rotor-side inertia ``J`` (kg·m²)."""
        return self.R * inertia / self.k_t ** 2

    def duty_for_torque(self, tau: Any, omega: Any) -> np.ndarray:
        """Duty that gives torque ``tau`` in steady state at speed ``omega`` (not clipped).

        Static inverse of the electrics with back-EMF compensation:
        ``u = (R tau / k_t + k_e omega) / V_supply``.
        """
        return (self.R * np.asarray(tau, dtype=float) / self.k_t
                + self.k_e * np.asarray(omega, dtype=float)) / self.V_supply


# ---------------------------------------------------------------------------------------------
# the drive
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class LinearPlant:
    """A continuous LTI plant as plain matrices with signal names (``x' = Ax + Bw, y = Cx + Dw``).

    Built by :meth:`DriveModel.linear_plant`; :meth:`ss` turns it into a python-control system.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]

    def ss(self, *, inputs: tuple[str, ...] | None = None, name: str | None = None
           ) -> control.StateSpace:
        """python-control StateSpace, optionally restricted to some inputs (by name)."""
        cols = list(range(len(self.inputs))) if inputs is None else \
            [self.inputs.index(n) for n in inputs]
        return control.ss(self.A, self.B[:, cols], self.C, self.D[:, cols],
                          states=list(self.states), inputs=[self.inputs[c] for c in cols],
                          outputs=list(self.outputs), name=name)

    def index(self, state: str) -> int:
        return self.states.index(state)

    def to_dict(self) -> dict[str, Any]:
        return {"A": self.A.tolist(), "B": self.B.tolist(), "C": self.C.tolist(),
                "D": self.D.tolist(), "states": list(self.states), "inputs": list(self.inputs),
                "outputs": list(self.outputs)}


# Load-side (output bearing) friction d_L: not identified in the thesis (eq. 5.16 keeps it as a
# symbol). 1e-3 N·m·s/rad is 1/1500 of the motor viscous friction reflected to the output
# (F_vd N² = 1.49 N·m·s/rad) and damps the free-load elastomer mode (k3 against J_tot,L,drive,
# ω ≈ 4.4e3 rad/s) with ζ ≈ 0.02; see docs/drive_model.md.
D_L_DEFAULT = 1.0e-3

_OUTPUTS = ("theta_m", "omega_m", "theta_g", "theta_s", "theta_l", "omega_l", "tau_s")


@dataclass(frozen=True)
class DriveModel:
    """The elastic joint drive (Sections 5.1.3 and 5.2).

    ``J_m``, ``J_g``, ``J_l`` are J_tot,M, J_tot,G, J_tot,L,drive (kg·m²; Table 5.7 by default,
    :meth:`cad` for Table 5.4). ``model`` selects the LTI structure: ``"rigid"`` (one inertia,
    ``J_eff + J_l/N²``), ``"two_mass"`` (eq. 5.5, rigid gearbox, ECM states) or ``"three_mass"``
    (eqs. 5.2-5.4 with the flexspline spring-damper; a cubic gearbox is linearised at zero
    torsion in the LTI form and kept nonlinear in the simulator).
    """

    N: float = 100.0
    J_m: float = 18.64e-6
    J_g: float = 4.35e-6
    J_l: float = 5.21e-6
    friction: FrictionModel = field(default_factory=CoulombViscousFriction)
    ecm: ECM = field(default_factory=ECM)
    gearbox: LinearGearbox | CubicGearbox = field(default_factory=LinearGearbox)
    d_l: float = D_L_DEFAULT
    motor: Motor = field(default_factory=Motor)
    model: str = "two_mass"

    def __post_init__(self) -> None:
        for name in ("N", "J_m", "J_g", "J_l"):
            object.__setattr__(self, name, check_positive("DriveModel", name,
                                                           getattr(self, name)))
        object.__setattr__(self, "d_l", check_positive("DriveModel", "d_l", self.d_l,
                                                        allow_zero=True))
        if self.model not in MODEL_KINDS:
            raise ProjectError(f"DriveModel: 'model' must be one of {list(MODEL_KINDS)}, got "
                               f"{self.model!r}")
        for name, types in (("friction", (FrictionModel,)), ("ecm", (ECM,)),
                            ("gearbox", (LinearGearbox, CubicGearbox)), ("motor", (Motor,))):
            if not isinstance(getattr(self, name), types):
                raise ProjectError(f"DriveModel: {name!r} must be a "
                                   f"{' or '.join(t.__name__ for t in types)}, got "
                                   f"{type(getattr(self, name)).__name__}")

    # -- constructors -------------------------------------------------------------------------
    @classmethod
    def thesis(cls, *, model: str = "two_mass") -> DriveModel:
        """Gray-box identified drive: Table 5.7 inertias and friction, Table 5.2 ECM, Table 5.5."""
        return cls(model=model)

    @classmethod
    def cad(cls, *, model: str = "two_mass") -> DriveModel:
        """CAD/catalogue inertias of Table 5.4 with the friction fit of Table 5.6."""
        return cls(J_m=15.8e-6, J_g=3.7e-6, J_l=4.3e-6,
                   friction=CoulombViscousFriction.table_5_6(), model=model)

    # -- derived numbers ----------------------------------------------------------------------
    @property
    def J_eff(self) -> float:
        """Motor-side inertia with a rigid gearbox, ``J_m + J_g/N²`` (eq. 5.5, 5.6)."""
        return self.J_m + self.J_g / self.N ** 2

    @property
    def mechanical_time_constant(self) -> float:
        """Motor ``R J_eff / k_t²`` (s); ≈ 11.8 ms for the defaults (Section 5.2.2, fn. 2)."""
        return self.motor.mechanical_time_constant(self.J_eff)

    # -- JSON ---------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {"N": float(self.N), "J_m": float(self.J_m), "J_g": float(self.J_g),
                "J_l": float(self.J_l), "d_l": float(self.d_l), "model": self.model,
                "friction": self.friction.to_dict(), "ecm": self.ecm.to_dict(),
                "gearbox": self.gearbox.to_dict(), "motor": self.motor.to_dict()}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> DriveModel:
        if not isinstance(data, Mapping):
            raise ArtifactError(f"DriveModel: expected a JSON object, got {type(data).__name__}")
        allowed = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - allowed)
        if unknown:
            raise ArtifactError(f"DriveModel: unknown key(s) {unknown}; allowed keys are "
                                f"{sorted(allowed)}")
        kw: dict[str, Any] = {k: data[k] for k in ("N", "J_m", "J_g", "J_l", "d_l", "model")
                              if k in data}
        if "friction" in data:
            kw["friction"] = friction_from_dict(data["friction"])
        if "ecm" in data:
            kw["ecm"] = ECM.from_dict(data["ecm"])
        if "gearbox" in data:
            kw["gearbox"] = gearbox_from_dict(data["gearbox"])
        if "motor" in data:
            kw["motor"] = Motor.from_dict(data["motor"])
        return cls(**kw)

    # -- linear models ------------------------------------------------------------------------
    def linear_plant(self, *, model: str | None = None, clamp: str | None = None,
                     electrics: bool = False, J_extra: float = 0.0, k_env: float = 0.0,
                     d_env: float = 0.0, gearbox_stiffness: float | None = None) -> LinearPlant:
        """Continuous linear plant with every input the simulator needs.

        Inputs, in order: ``tau_m`` (N·m; or ``v``, the terminal voltage, when ``electrics``),
        ``tau_l`` (external load torque, opposing load motion, eq. 5.5), ``tau_f`` (the
        non-viscous motor friction, held by the simulator), ``tau_gnl`` (non-linear part of the
        gearbox spring torque, three-mass only, held by the simulator).

        Friction is linearised as viscous (``friction.viscous``: F_vd or F_vl). ``clamp`` is
        ``None``, ``"load"`` (theta_l = 0: no load states) or ``"gearbox"`` (theta_g = 0, motor
        and gearbox only, as in the clamp test of Section 5.2.1; no elastomer). ``J_extra``,
        ``k_env``, ``d_env`` add an inertia, a spring ``k_env * theta_l`` and a damper at the
        load (an environment). ``gearbox_stiffness`` overrides the gearbox stiffness (tangent
        linearisation of a cubic gearbox in the simulator).

        Outputs: theta_m, omega_m, theta_g, theta_s, theta_l, omega_l, tau_s (tau_s is the
        elastomer torque; with ``clamp="gearbox"`` it is the gearbox torque at the clamp).
        """
        model = self.model if model is None else model
        if model not in MODEL_KINDS:
            raise ProjectError(f"DriveModel: 'model' must be one of {list(MODEL_KINDS)}, got "
                               f"{model!r}")
        if clamp not in (None, "load", "gearbox"):
            raise ProjectError(f"DriveModel: clamp must be None, 'load' or 'gearbox', got "
                               f"{clamp!r}")
        for name, v in (("J_extra", J_extra), ("k_env", k_env), ("d_env", d_env)):
            check_positive("DriveModel.linear_plant", name, v, allow_zero=True)
        if clamp == "gearbox" and model == "rigid":
            raise ProjectError("DriveModel: a clamped gearbox needs the gearbox spring; set "
                               "model = \"two_mass\" or \"three_mass\" in [drive] (both reduce "
                               "to motor + gearbox spring against the clamp)")
        N, Jm, Jg = self.N, self.J_m, self.J_g
        Jl = self.J_l + J_extra
        dl = self.d_l + d_env
        Fv = self.friction.viscous
        k1, k2, k3, d1, d2 = (self.ecm.k1, self.ecm.k2, self.ecm.k3, self.ecm.d1, self.ecm.d2)
        kfs = self.gearbox.stiffness if gearbox_stiffness is None else float(gearbox_stiffness)
        dfs = self.gearbox.d_fs

        if clamp == "gearbox":
            states = ["theta_m", "omega_m"]
        elif model == "rigid":
            states = ["theta_m", "omega_m"] if clamp is None else []
        elif model == "two_mass":
            states = ["theta_m", "omega_m", "x1", "x2"]
        else:
            states = ["theta_m", "omega_m", "theta_g", "omega_g", "x1", "x2"]
        if clamp is None and model != "rigid":
            states += ["theta_l", "omega_l"]
        if model == "rigid" and clamp == "load":
            raise ProjectError("DriveModel: the rigid model with a clamped load has no motion; "
                               "set model = \"two_mass\" in [drive]")
        if electrics:
            states.append("i_m")
        n = len(states)
        ix = {s: i for i, s in enumerate(states)}
        inputs = ["v" if electrics else "tau_m", "tau_l", "tau_f", "tau_gnl"]
        A = np.zeros((n, n))
        B = np.zeros((n, 4))
        C = np.zeros((len(_OUTPUTS), n))
        D = np.zeros((len(_OUTPUTS), 4))
        oi = {s: i for i, s in enumerate(_OUTPUTS)}

        def add(coeffs: dict[str, float], row: np.ndarray, scale: float) -> None:
            """row += scale * coeffs (coefficients keyed by state name; absent states skipped)."""
            for name, c in coeffs.items():
                if name in ix:
                    row[ix[name]] += scale * c

        # motor torque source: direct input or the R-L circuit (column 0 of B drives omega_m)
        im = ix["omega_m"]
        A[ix["theta_m"], im] = 1.0

        if clamp == "gearbox":
            # J_eff' theta_m'' = tau_m - tau_GL/N - F theta_m', tau_GL = k_fs theta_m/N + d_fs..
            J = Jm
            A[im, ix["theta_m"]] = -kfs / N ** 2 / J
            A[im, im] = -(Fv + dfs / N ** 2) / J
            B[im, 0] = 1.0 / J
            B[im, 2] = -1.0 / J
            B[im, 3] = -1.0 / (N * J)
            C[oi["theta_m"], ix["theta_m"]] = 1.0
            C[oi["omega_m"], im] = 1.0
            C[oi["tau_s"], ix["theta_m"]] = kfs / N
            C[oi["tau_s"], im] = dfs / N
            D[oi["tau_s"], 3] = 1.0
        elif model == "rigid":
            J = self.J_eff + Jl / N ** 2
            A[im, ix["theta_m"]] = -k_env / N ** 2 / J
            A[im, im] = -(Fv + dl / N ** 2) / J
            B[im, 0] = 1.0 / J
            B[im, 1] = -1.0 / (N * J)
            B[im, 2] = -1.0 / J
            C[oi["theta_m"], ix["theta_m"]] = 1.0
            C[oi["omega_m"], im] = 1.0
            C[oi["theta_g"], ix["theta_m"]] = 1.0 / N
            C[oi["theta_l"], ix["theta_m"]] = 1.0 / N
            C[oi["omega_l"], im] = 1.0 / N
        else:
            # elastomer torque tau_s = k3 (theta_g - theta_l - x1 - x2), theta_g = theta_m/N
            # in the two-mass model
            g = {"theta_m": 1.0 / N} if model == "two_mass" else {"theta_g": 1.0}
            tau_s = {**g, "x1": -1.0, "x2": -1.0}
            if "theta_l" in ix:
                tau_s["theta_l"] = -1.0
            tau_s = {k: k3 * v for k, v in tau_s.items()}
            if model == "two_mass":
                J = self.J_eff
                add(tau_s, A[im], -1.0 / (N * J))
                A[im, im] += -Fv / J
                B[im, 0] = 1.0 / J
                B[im, 2] = -1.0 / J
            else:
                J = Jm
                ig = ix["omega_g"]
                A[ix["theta_g"], ig] = 1.0
                # tau_GL = k_fs (theta_m/N - theta_g) + d_fs (omega_m/N - omega_g) + tau_gnl
                gl = {"theta_m": kfs / N, "theta_g": -kfs, "omega_m": dfs / N, "omega_g": -dfs}
                add(gl, A[im], -1.0 / (N * J))
                A[im, im] += -Fv / J
                B[im, 0] = 1.0 / J
                B[im, 2] = -1.0 / J
                B[im, 3] = -1.0 / (N * J)
                add(gl, A[ig], 1.0 / Jg)
                add(tau_s, A[ig], -1.0 / Jg)
                B[ig, 3] = 1.0 / Jg
            # Kelvin-Voigt elements: d_i x_i' = tau_s - k_i x_i
            add(tau_s, A[ix["x1"]], 1.0 / d1)
            A[ix["x1"], ix["x1"]] += -k1 / d1
            add(tau_s, A[ix["x2"]], 1.0 / d2)
            A[ix["x2"], ix["x2"]] += -k2 / d2
            if "theta_l" in ix:
                il = ix["omega_l"]
                A[ix["theta_l"], il] = 1.0
                add(tau_s, A[il], 1.0 / Jl)
                A[il, il] += -dl / Jl
                A[il, ix["theta_l"]] += -k_env / Jl
                B[il, 1] = -1.0 / Jl
            # outputs
            C[oi["theta_m"], ix["theta_m"]] = 1.0
            C[oi["omega_m"], im] = 1.0
            if model == "two_mass":
                C[oi["theta_g"], ix["theta_m"]] = 1.0 / N
            else:
                C[oi["theta_g"], ix["theta_g"]] = 1.0
            C[oi["theta_s"]] = C[oi["theta_g"]]
            if "theta_l" in ix:
                C[oi["theta_l"], ix["theta_l"]] = 1.0
                C[oi["omega_l"], ix["omega_l"]] = 1.0
                C[oi["theta_s"], ix["theta_l"]] = -1.0
            add(tau_s, C[oi["tau_s"]], 1.0)

        if clamp == "gearbox":
            C[oi["theta_s"]] = 0.0
        if electrics:
            ii = ix["i_m"]
            mot = self.motor
            A[im, ii] = B[im, 0] * mot.k_t     # torque k_t i enters where tau_m did
            B[im, 0] = 0.0
            A[ii, ii] = -mot.R / mot.L
            A[ii, im] = -mot.k_e / mot.L
            B[ii, 0] = 1.0 / mot.L
        if model == "rigid":
            # elastomer torque of a rigid chain: what the load needs,
            # tau_s = J_l theta_l'' + (d_l + d_env) omega_l + k_env theta_l + tau_l
            C[oi["tau_s"]] = Jl / N * A[im]
            C[oi["tau_s"], im] += dl / N
            C[oi["tau_s"], ix["theta_m"]] += k_env / N
            D[oi["tau_s"]] = Jl / N * B[im]
            D[oi["tau_s"], 1] += 1.0
        return LinearPlant(A=A, B=B, C=C, D=D, states=tuple(states), inputs=tuple(inputs),
                           outputs=_OUTPUTS)

    def state_space(self, *, model: str | None = None, clamp: str | None = None,
                    electrics: bool = False) -> control.StateSpace:
        """LTI drive (friction linearised as viscous) with inputs ``tau_m`` (or ``v``) and
        ``tau_l`` and outputs theta_m, omega_m, theta_g, theta_s, theta_l, omega_l, tau_s.

        ``model`` defaults to ``self.model``: ``"rigid"``, ``"two_mass"`` (eq. 5.5) or
        ``"three_mass"`` (eqs. 5.2-5.4). States are listed in ``docs/drive_model.md``.
        """
        plant = self.linear_plant(model=model, clamp=clamp, electrics=electrics)
        return plant.ss(inputs=(plant.inputs[0], "tau_l"),
                        name=f"drive_{model or self.model}")
