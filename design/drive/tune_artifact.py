"""tune.json as a typed artifact (:class:`TuneArtifact`) and the curves the report's "Tuning"
section draws of it (:class:`TuneCurves`, made by :func:`tune_curves`).

``jointlab tune`` writes tune.json (docs/interface.md); the report reads it once into
:class:`TuneArtifact` and draws from it alone, so the curves of the project's and the tuned
speed loop are stored in it: the open loops built as ``check`` builds them
(:func:`design.drive.loops.speed_loops`: the PI, the loop's filters, the computation delay, the
ZOH plant and the backward-difference speed), their closed-loop steps, the sensitivity band
over the ``--robust`` scenarios and the measured FRFs of the loop as loops ``C·Ĝ`` with their
uncertainty discs.

May import numpy, python-control, :mod:`design.drive.filters`, :mod:`design.drive.loops`,
:mod:`design.drive.plant`, :mod:`design.drive.responses`, :mod:`design.drive.speccheck`,
:mod:`design.drive.specs`, :mod:`design.drive.stability` (the verdict), :mod:`design.drive.tune`
(its :class:`MeasuredLines`) and
:mod:`sysid`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from design.drive.filters import FirmwareFilter, firmware_controller
from design.drive.loops import speed_loops, speed_plant_discrete
from design.drive.plant import DEFAULT_OPTIONS, PDGains, PIGains, PlantOptions
from design.drive.responses import StepCurve, freqresp, step_curve
from design.drive.speccheck import SpecValue
from design.drive.specs import SpeedSpec
from design.drive.stability import analyse_loop
from design.drive.tune import MeasuredLines
from sysid.models import DriveModel
from sysid.serial import Artifact, Record

__all__ = ["LoopCurves", "MeasuredCurves", "ScenarioBand", "TuneCurves", "TuneRow",
           "TuneRobust", "TuneSolver", "TuneArtifact", "tune_curves"]

#: points of the frequency grid the curves are stored on (log-spaced, 1 rad/s to Nyquist)
N_OMEGA = 500
#: at most this many scenarios are stored as Nyquist curves (all of them make the band)
N_NYQUIST = 16


@dataclass(frozen=True)
class LoopCurves(Record):
    """One speed loop as ``check`` builds it: its ``gains`` and ``filters`` (labels), the open
    loops ``continuous`` and ``discrete`` (complex, on ``omega`` rad/s; the discrete one at
    ``e^{jωT}``) and the closed-loop unit steps (None: that closed loop is not stable)."""

    label: str
    gains: PIGains
    filters: tuple[str, ...]
    omega: tuple[float, ...]
    continuous: tuple[complex, ...]
    discrete: tuple[complex, ...]
    step_continuous: StepCurve | None
    step_discrete: StepCurve | None
    stable_continuous: bool
    stable_discrete: bool


@dataclass(frozen=True)
class ScenarioBand(Record):
    """The discrete loop with ``label``'s gains over ``count`` scenarios (the ``--robust``
    models): the smallest and the largest |S| per frequency of ``omega``, and (the tuned loop
    only) the open loops of up to :data:`N_NYQUIST` of the scenarios (evenly chosen) for the
    Nyquist plot."""

    label: str
    count: int
    omega: tuple[float, ...]
    s_min: tuple[float, ...]
    s_max: tuple[float, ...]
    nyquist: tuple[tuple[complex, ...], ...]


@dataclass(frozen=True)
class MeasuredCurves(Record):
    """A measured FRF of the loop as the open loops ``C·Ĝ`` of the project's (``before``) and
    the tuned controller (``after``, filters included) on its lines ``omega``, with the radius
    of each line's disc (``|C|·κ·std``, the confidence of the measured check)."""

    name: str
    omega: tuple[float, ...]
    before: tuple[complex, ...]
    after: tuple[complex, ...]
    radius_before: tuple[float, ...]
    radius_after: tuple[float, ...]


@dataclass(frozen=True)
class TuneCurves(Record):
    """What the report draws: the ``project``'s and the ``tuned`` loop, the scenario bands of
    both (empty without ``--robust``), the measured FRFs of the loop, the bound on max|S| the
    tuner held and the loop's sample time."""

    project: LoopCurves
    tuned: LoopCurves
    scenarios: tuple[ScenarioBand, ...]
    measured: tuple[MeasuredCurves, ...]
    modulus_margin_max: float
    sample_time_s: float


@dataclass(frozen=True)
class TuneRow(Record):
    """One ``check`` row of the tuned loop (before or after): as in checks.json."""

    name: str
    experiment: str | None
    required: SpecValue
    achieved: SpecValue
    passed: bool
    unit: str


@dataclass(frozen=True)
class TuneSolver(Record):
    """The NLP's solver, its final ``status``, IPOPT ``iterations`` (summed), exchange
    ``rounds`` and CPU seconds."""

    name: str
    status: str
    iterations: int
    rounds: int
    cpu_s: float


@dataclass(frozen=True)
class TuneRobust(Record):
    """``--robust``: the ``gate`` the result passed (``"worst_case"``: check --worst-case's
    search), how often it ran (``gate_rounds``) and the worst-case drives it added."""

    gate: str
    gate_rounds: int
    worst_case_drives: int


@dataclass(frozen=True)
class TuneArtifact(Artifact):
    """tune.json (docs/interface.md): the objective and the loop's check rows before and after,
    the gains (the project's, the start, the tuned), the filters of the tuned loop, the active
    constraints, the solver, and the ``curves`` the report draws (None in a tune.json without
    them)."""

    ARTIFACT: ClassVar[str] = "tune"

    kind: str
    loop: str
    objective: str
    objective_before: float
    objective_after: float
    #: PIGains (k, i); PDGains (k_p, d_p) for the position loop
    project_gains: PIGains | PDGains
    start: PIGains | PDGains
    gains: PIGains | PDGains
    filters: tuple[FirmwareFilter, ...]
    #: None for the position loop (no max|S| spec)
    modulus_margin_max: float | None
    constraints_before: tuple[TuneRow, ...]
    constraints_after: tuple[TuneRow, ...]
    active: tuple[str, ...]
    solver: TuneSolver
    #: the unit of objective_before/after ("1/s (the PI's i)", "rad/s" or "s")
    objective_unit: str = ""
    robust: TuneRobust | None = None
    curves: TuneCurves | None = None


def _stable(L) -> bool:
    """The unity-feedback closed loop of ``L`` is stable: check's own verdict (its closed-loop
    poles, never a cancelled unstable mode; design.drive.stability)."""
    return analyse_loop(L, name="tuned loop").stable


def _loop(model: DriveModel, label: str, gains: PIGains, spec: SpeedSpec,
          options: PlantOptions, w: np.ndarray) -> LoopCurves:
    Lc, Ld = speed_loops(model, gains, spec=spec, options=options)
    sc, sd = _stable(Lc), _stable(Ld)
    t_end = 2 * spec.settling_time_max_s
    return LoopCurves(label=label, gains=gains, filters=tuple(f.label for f in spec.filters),
                      omega=tuple(w), continuous=tuple(freqresp(Lc, w)),
                      discrete=tuple(freqresp(Ld, w)),
                      step_continuous=step_curve(Lc, t_end) if sc else None,
                      step_discrete=step_curve(Ld, t_end) if sd else None,
                      stable_continuous=sc, stable_discrete=sd)


def _bands(scenarios: Sequence[DriveModel], controllers: dict[str, np.ndarray], spec: SpeedSpec,
           options: PlantOptions, w: np.ndarray) -> tuple[ScenarioBand, ...]:
    if not scenarios:
        return ()
    # the plant does not depend on the controller: one response per scenario, both controllers
    P = np.array([freqresp(speed_plant_discrete(m, spec=spec, options=options), w)
                  for m in scenarios])
    pick = np.unique(np.linspace(0, len(scenarios) - 1, min(N_NYQUIST, len(scenarios)))
                     .round().astype(int))
    out = []
    for label, C in controllers.items():
        L = C[None, :] * P
        S = 1.0 / np.abs(1.0 + L)
        out.append(ScenarioBand(label=label, count=len(scenarios), omega=tuple(w),
                                s_min=tuple(S.min(axis=0)), s_max=tuple(S.max(axis=0)),
                                nyquist=tuple(tuple(L[j]) for j in pick) if label == "tuned"
                                else ()))
    return tuple(out)


def tune_curves(model: DriveModel, *, spec_before: SpeedSpec, spec_after: SpeedSpec,
                before: PIGains, after: PIGains, measured: Sequence[MeasuredLines] = (),
                scenarios: Sequence[DriveModel] = (), modulus_margin_max: float,
                options: PlantOptions = DEFAULT_OPTIONS) -> TuneCurves:
    """The curves of the project's loop (``before`` with ``spec_before``'s filters) and of the
    tuned one (``after`` with ``spec_after``'s filters, the placed notches included) on
    ``model``, their |S| bands over ``scenarios`` and the ``measured`` FRFs as loops with
    their discs."""
    T = spec_after.sample_time_s
    w = np.logspace(0, math.log10(math.pi / T) - 1e-6, N_OMEGA)
    project = _loop(model, "project", before, spec_before, options, w)
    tuned = _loop(model, "tuned", after, spec_after, options, w)
    ctrl = {"project": (before, spec_before.filters), "tuned": (after, spec_after.filters)}
    bands = _bands(scenarios, {k: freqresp(firmware_controller(g, f, dt=T), w)
                               for k, (g, f) in ctrl.items()}, spec_after, options, w)
    lines = []
    for m in measured:
        om = np.asarray(m.omega, float)
        G = np.asarray(m.G, complex)
        r = np.asarray(m.radius, float)
        Cb, Ca = (freqresp(firmware_controller(g, f, dt=T), om) for g, f in ctrl.values())
        lines.append(MeasuredCurves(name=m.name, omega=tuple(om), before=tuple(Cb * G),
                                    after=tuple(Ca * G), radius_before=tuple(np.abs(Cb) * r),
                                    radius_after=tuple(np.abs(Ca) * r)))
    return TuneCurves(project=project, tuned=tuned, scenarios=bands, measured=tuple(lines),
                      modulus_margin_max=float(modulus_margin_max), sample_time_s=float(T))
