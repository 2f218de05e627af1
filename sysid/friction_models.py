"""The friction models of the motor side: one class, one name and one set of equations each.

Identification (:mod:`sysid.friction`, :mod:`sysid.idim`), the design's linearisation, the drive
twin (:mod:`sysid.simulate`) and the EMPS loop (:mod:`sysid.emps`) all evaluate friction through
these classes (thesis: Annunziata, "Bio-inspired control concepts for elastic rotatory joint
drives", PhD thesis, Bielefeld University, 2013, eqs. (5.8), (5.9), Tables 5.6 and 5.7).

=========================  ==========================================  =========================
``kind`` (project name)    τ_DF(ω)                                     parameters
=========================  ==========================================  =========================
``viscous`` (5.8)          F_vl·ω                                      F_vl
``coulomb_viscous`` (5.9)  F_vd·ω + F_vs·sgn(ω)                        F_vd, F_vs
``coulomb_viscous_asym``   F_vd_pos·ω + F_vs_pos (ω > 0),              F_vd_pos, F_vs_pos,
                           F_vd_neg·ω − F_vs_neg (ω < 0), 0 at rest    F_vd_neg, F_vs_neg
``stribeck``               F_vd·ω + sgn(ω)(F_vs + (F_s − F_vs)e^{−(ω/ω_s)²})  F_vd, F_vs, F_s, ω_s
=========================  ==========================================  =========================

Every model is written as ``torque(ω) = viscous·ω + sliding(ω)``: the twin keeps the ``viscous``
part in its linear plant and holds ``sliding`` over a step; at rest, static friction can supply
any torque in ``stick_band()``. ``slope(ω)`` is the analytic dτ/dω at ω ≠ 0 (the design's
linearisation at an operating point; the friction fit's effective variance) and
``param_jacobian(ω)`` the analytic ∂τ/∂p (the regressor of the linear-in-parameters models). The
fit evaluates trial parameter vectors, which may be unphysical, through :meth:`unchecked`.

Imports only numpy and :mod:`sysid.parts`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from sysid.errors import ArtifactError, ProjectError
from sysid.parts import Part, check_positive

__all__ = ["FrictionModel", "ViscousFriction", "CoulombViscousFriction", "AsymmetricFriction",
           "StribeckFriction", "FRICTION_MODELS", "friction_from_dict", "friction_from_params"]


class FrictionModel(Part):
    """Base of the friction models: ``torque(ω) = viscous·ω + sliding(ω)``, ``sign(0) = 0``."""

    kind: ClassVar[str]
    #: the project's name for the model is ``kind``; its parameters, in regressor order
    PARAMS: ClassVar[tuple[str, ...]] = ()
    #: whether τ is linear in the parameters (ordinary least squares fits it)
    LINEAR: ClassVar[bool] = True

    @property
    def viscous(self) -> float:  # pragma: no cover - overridden
        raise NotImplementedError

    def sliding(self, omega: Any) -> np.ndarray:  # pragma: no cover - overridden
        raise NotImplementedError

    def stick_band(self) -> tuple[float, float]:
        """(lowest, highest) friction torque static friction can supply at rest."""
        return (0.0, 0.0)

    def torque(self, omega: Any) -> np.ndarray:
        """Friction torque (N·m) at speed ``omega`` (rad/s); true sign, ``sign(0) = 0``."""
        omega = np.asarray(omega, dtype=float)
        return self.viscous * omega + self.sliding(omega)

    def slope(self, omega: Any) -> Any:
        """Analytic dτ/dω at ``omega`` ≠ 0 (a float for a scalar, an array for an array).

        The Coulomb term jumps at ω = 0, where no slope exists: a zero speed is an error.
        """
        w = np.asarray(omega, dtype=float)
        if self.stick_band() != (0.0, 0.0) and np.any(w == 0.0):
            raise ProjectError(f"{type(self).__name__}.slope: friction has no slope at "
                               "omega = 0 (the Coulomb term jumps there); linearise at a "
                               "non-zero operating speed")
        out = self._slope(w)
        return float(out) if w.ndim == 0 else out

    def _slope(self, w: np.ndarray) -> np.ndarray:
        return np.full_like(w, self.viscous)

    def param_jacobian(self, omega: Any) -> np.ndarray:
        """∂τ/∂p (n × len(PARAMS), columns in :attr:`PARAMS` order) at the speeds ``omega``."""
        return self.regressor(omega)

    @classmethod
    def regressor(cls, omega: Any) -> np.ndarray:  # pragma: no cover - overridden
        """τ = regressor(ω) @ p for the linear-in-parameters models."""
        raise NotImplementedError(f"{cls.kind} is not linear in its parameters")

    @property
    def vector(self) -> np.ndarray:
        """The parameters as an array, :attr:`PARAMS` order."""
        return np.array([getattr(self, n) for n in self.PARAMS], dtype=float)

    @classmethod
    def unchecked(cls, values: Sequence[float]):
        """The model with ``values`` (PARAMS order) and no physical validation: for evaluating
        a fitter's trial parameters, which may have the wrong sign."""
        obj = object.__new__(cls)
        for name, v in zip(cls.PARAMS, values, strict=True):
            object.__setattr__(obj, name, float(v))
        return obj


@dataclass(frozen=True)
class ViscousFriction(FrictionModel):
    """Linear friction ``tau_DF = F_vl * omega`` (eq. 5.8, Table 5.6: F_vl = 3.47e-4 N·m·s/rad)."""

    F_vl: float = 3.47e-4
    kind: ClassVar[str] = "viscous"
    PARAMS: ClassVar[tuple[str, ...]] = ("F_vl",)

    def __post_init__(self) -> None:
        object.__setattr__(self, "F_vl", check_positive("ViscousFriction", "F_vl", self.F_vl))

    @property
    def viscous(self) -> float:
        return self.F_vl

    def sliding(self, omega: Any) -> np.ndarray:
        return np.zeros_like(np.asarray(omega, dtype=float))

    @classmethod
    def regressor(cls, omega: Any) -> np.ndarray:
        return np.atleast_1d(np.asarray(omega, dtype=float))[:, None]


@dataclass(frozen=True)
class CoulombViscousFriction(FrictionModel):
    """``tau_DF = F_vd * omega + F_vs * sign(omega)`` (eq. 5.9).

    Defaults are the gray-box values of Table 5.7 (F_vd = 1.49e-4 N·m·s/rad, F_vs = 4.3e-3 N·m);
    :meth:`table_5_6` gives the friction-fit values (F_vs = 3.65e-3 N·m).
    """

    F_vd: float = 1.49e-4
    F_vs: float = 4.3e-3
    kind: ClassVar[str] = "coulomb_viscous"
    PARAMS: ClassVar[tuple[str, ...]] = ("F_vd", "F_vs")

    def __post_init__(self) -> None:
        for name in self.PARAMS:
            object.__setattr__(self, name, check_positive(type(self).__name__, name,
                                                          getattr(self, name), allow_zero=True))

    @classmethod
    def table_5_6(cls) -> CoulombViscousFriction:
        """Friction identification of Section 5.2.2 (Table 5.6)."""
        return cls(F_vd=1.49e-4, F_vs=3.65e-3)

    @property
    def viscous(self) -> float:
        return self.F_vd

    def sliding(self, omega: Any) -> np.ndarray:
        return self.F_vs * np.sign(np.asarray(omega, dtype=float))

    def stick_band(self) -> tuple[float, float]:
        return (-self.F_vs, self.F_vs)

    def branch(self, direction: int) -> tuple[float, float]:
        """(viscous coefficient, Coulomb level) of the direction ``+1`` or ``-1``."""
        return (self.F_vd, self.F_vs)

    @classmethod
    def regressor(cls, omega: Any) -> np.ndarray:
        w = np.atleast_1d(np.asarray(omega, dtype=float))
        return np.column_stack([w, np.sign(w)])


@dataclass(frozen=True)
class AsymmetricFriction(FrictionModel):
    """Coulomb plus viscous friction with its own levels per direction (``coulomb_viscous_asym``).

    ``tau_DF = F_vd_pos*omega + F_vs_pos`` (omega > 0), ``F_vd_neg*omega - F_vs_neg``
    (omega < 0), 0 at rest, where static friction holds any torque in
    ``[-F_vs_neg, F_vs_pos]``. The direction-independent offset is ``(F_vs_pos − F_vs_neg)/2``.
    Reduces to eq. (5.9) for equal levels. The linear plant of the twin carries the mean viscous
    coefficient; ``sliding`` holds the rest (exactly the Coulomb levels when F_vd_pos = F_vd_neg).
    """

    F_vd_pos: float = 1.49e-4
    F_vs_pos: float = 4.3e-3
    F_vd_neg: float = 1.49e-4
    F_vs_neg: float = 4.3e-3
    kind: ClassVar[str] = "coulomb_viscous_asym"
    PARAMS: ClassVar[tuple[str, ...]] = ("F_vd_pos", "F_vs_pos", "F_vd_neg", "F_vs_neg")

    def __post_init__(self) -> None:
        for name in self.PARAMS:
            object.__setattr__(self, name, check_positive("AsymmetricFriction", name,
                                                          getattr(self, name), allow_zero=True))

    @property
    def viscous(self) -> float:
        return 0.5 * (self.F_vd_pos + self.F_vd_neg)

    def sliding(self, omega: Any) -> np.ndarray:
        w = np.asarray(omega, dtype=float)
        v = self.viscous
        return np.where(w > 0, self.F_vs_pos + (self.F_vd_pos - v) * w,
                        np.where(w < 0, -self.F_vs_neg + (self.F_vd_neg - v) * w, 0.0))

    def stick_band(self) -> tuple[float, float]:
        return (-self.F_vs_neg, self.F_vs_pos)

    def branch(self, direction: int) -> tuple[float, float]:
        """(viscous coefficient, Coulomb level) of the direction ``+1`` or ``-1``."""
        return (self.F_vd_pos, self.F_vs_pos) if direction > 0 else (self.F_vd_neg,
                                                                      self.F_vs_neg)

    def _slope(self, w: np.ndarray) -> np.ndarray:
        return np.where(w > 0, self.F_vd_pos, self.F_vd_neg)

    @classmethod
    def regressor(cls, omega: Any) -> np.ndarray:
        w = np.atleast_1d(np.asarray(omega, dtype=float))
        pos, neg = (w > 0).astype(float), (w < 0).astype(float)
        return np.column_stack([w * pos, pos, w * neg, -neg])


@dataclass(frozen=True)
class StribeckFriction(FrictionModel):
    """Coulomb-viscous friction with a Stribeck peak (docs/interface.md parameter names).

    ``tau_DF = F_vd*omega + sign(omega) * (F_vs + (F_s - F_vs) * exp(-(omega/omega_s)²))``:
    break-away level ``F_s`` at rest, decaying to the Coulomb level ``F_vs`` over ``omega_s``
    (Gaussian Stribeck curve, exponent 2). ``F_s >= F_vs`` is not enforced (an inverted Stribeck
    curve is a legal fit result) but both must be non-negative.
    """

    F_vd: float = 1.49e-4
    F_vs: float = 4.3e-3
    F_s: float = 5.0e-3
    omega_s: float = 2.0
    kind: ClassVar[str] = "stribeck"
    PARAMS: ClassVar[tuple[str, ...]] = ("F_vd", "F_vs", "F_s", "omega_s")
    LINEAR: ClassVar[bool] = False

    def __post_init__(self) -> None:
        for name in ("F_vd", "F_vs", "F_s"):
            object.__setattr__(self, name, check_positive("StribeckFriction", name,
                                                          getattr(self, name), allow_zero=True))
        object.__setattr__(self, "omega_s", check_positive("StribeckFriction", "omega_s",
                                                           self.omega_s))

    @property
    def viscous(self) -> float:
        return self.F_vd

    def sliding(self, omega: Any) -> np.ndarray:
        omega = np.asarray(omega, dtype=float)
        level = self.F_vs + (self.F_s - self.F_vs) * np.exp(-np.square(omega / self.omega_s))
        return np.sign(omega) * level

    def stick_band(self) -> tuple[float, float]:
        return (-self.F_s, self.F_s)

    def _slope(self, w: np.ndarray) -> np.ndarray:
        e = np.exp(-(w / self.omega_s) ** 2)
        return self.F_vd - np.sign(w) * (self.F_s - self.F_vs) * e * 2 * w / self.omega_s ** 2

    def param_jacobian(self, omega: Any) -> np.ndarray:
        w = np.atleast_1d(np.asarray(omega, dtype=float))
        w_s = self.omega_s
        e = np.exp(-(w / w_s) ** 2)
        s = np.sign(w)
        return np.column_stack([w, s * (1 - e), s * e,
                                s * (self.F_s - self.F_vs) * e * 2 * w ** 2 / w_s ** 3])


#: kind (the project file's model name) -> class
FRICTION_MODELS: dict[str, type[FrictionModel]] = {
    c.kind: c for c in (ViscousFriction, CoulombViscousFriction, AsymmetricFriction,
                        StribeckFriction)}


def friction_from_dict(data: Mapping[str, Any]) -> FrictionModel:
    """Build a friction model from its ``to_dict()`` (dispatch on ``type``)."""
    kind = data.get("type") if isinstance(data, Mapping) else None
    if kind not in FRICTION_MODELS:
        raise ArtifactError(f"friction: 'type' must be one of {sorted(FRICTION_MODELS)}, got "
                            f"{kind!r}")
    return FRICTION_MODELS[kind].from_dict(data)


def friction_from_params(kind: str, values: Mapping[str, float]) -> FrictionModel:
    """The validated model ``kind`` with the parameter ``values`` (extra names ignored, e.g.
    the inertia of an IDIM fit); a missing parameter is a :class:`ProjectError`."""
    if kind not in FRICTION_MODELS:
        raise ProjectError(f"unknown friction model {kind!r}; known: "
                           f"{', '.join(FRICTION_MODELS)}")
    cls = FRICTION_MODELS[kind]
    missing = [n for n in cls.PARAMS if n not in values]
    if missing:
        raise ProjectError(f"friction model {kind!r} needs {', '.join(cls.PARAMS)}; missing "
                           f"{', '.join(missing)}")
    return cls(**{n: float(values[n]) for n in cls.PARAMS})
