"""The result of one loop's design or verdict, as design.json stores it.

Holds :class:`LoopResult` (gains, plant, open loops, the continuous and discrete verdicts,
every spec and the report data), its parts (:class:`VerdictPair`, :class:`TransferData`,
:class:`RouthData`, :class:`Fig513Case`, the report records :class:`SpeedReport`,
:class:`TorqueReport`, :class:`CurvesReport`) and the helpers that build the spec rows of a
pair of verdicts. Every record reads back with ``from_dict`` to an equal object.
May import :mod:`design.drive.stability`, :mod:`design.drive.speccheck`,
:mod:`design.drive.responses`, :mod:`design.drive.realisation`, :mod:`design.drive.routh`,
:mod:`design.drive.rootlocus`, :mod:`design.drive.specs`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

from design.drive.realisation import StateSpaceData, state_space_dict
from design.drive.responses import BodePair, StepPair
from design.drive.rootlocus import RootLocus
from design.drive.routh import RouthTable
from design.drive.routh_region import StabilityRegion
from design.drive.speccheck import SpecCheck, check_spec
from design.drive.specs import SpeedSpec, TorqueSpec
from design.drive.stability import LoopVerdict
from sysid.serial import Record

__all__ = ["LoopResult", "VerdictPair", "BandwidthPair", "TransferData", "RouthData",
           "Fig513Verdict", "Fig513Case", "SpeedReport", "TorqueReport", "CurvesReport",
           "PlantValue"]

#: a value of a loop's ``plant`` description: a label, a number, coefficients, gains, the
#: plant's state space
PlantValue = bool | int | float | str | tuple[float, ...] | StateSpaceData | \
    Mapping[str, float] | None


@dataclass(frozen=True)
class VerdictPair(Record):
    """The verdicts of the continuous and the discrete loop."""

    continuous: LoopVerdict
    discrete: LoopVerdict


@dataclass(frozen=True)
class BandwidthPair(Record):
    """The -3 dB bandwidths of the continuous and the discrete closed loop (None: undefined)."""

    continuous: float | None
    discrete: float | None


@dataclass(frozen=True)
class TransferData(Record):
    """An open loop as its transfer function (``num``/``den``, highest power first; ``dt`` 0
    for continuous): the form of a low-order loop whose coefficients are well conditioned."""

    num: tuple[float, ...]
    den: tuple[float, ...]
    dt: float


@dataclass(frozen=True)
class RouthData(Record):
    """The Routh–Hurwitz verdict of the torque loop (Section 5.3.2): the continuous
    characteristic polynomial at the gains, its table, the (k, i) stability region, the largest
    stable ``i`` at the gains' ``k``, the eigenvalue cross-check and the plant it came from."""

    characteristic_polynomial: tuple[float, ...]
    degree: int
    table: RouthTable
    region: StabilityRegion
    i_upper_at_k: float | None
    eigenvalues_max_real: float
    eigenvalues_agree: bool
    plant: StateSpaceData


@dataclass(frozen=True)
class Fig513Verdict(Record):
    """The numbers of one Fig. 5.13 case in one domain."""

    status: str
    stable: bool
    phase_margin_deg: float
    crossover_frequency_rad_s: float | None
    bandwidth_rad_s: float | None
    critical_pole: complex | None

    @classmethod
    def of(cls, v: LoopVerdict) -> Fig513Verdict:
        return cls(status=v.status, stable=v.stable, phase_margin_deg=v.phase_margin_deg,
                   crossover_frequency_rad_s=v.crossover_frequency_rad_s,
                   bandwidth_rad_s=v.bandwidth_rad_s, critical_pole=v.critical_pole)


@dataclass(frozen=True)
class Fig513Case(Record):
    """One gain set of the Fig. 5.13 experiment and its continuous and discrete verdicts."""

    label: str
    gains: Mapping[str, float]
    continuous: Fig513Verdict
    discrete: Fig513Verdict


@dataclass(frozen=True)
class SpeedReport(Record):
    """What the report draws of the speed loop besides the verdicts (Figs. 5.11, 5.12(b)):
    Bode and step curves and the root locus (None when evaluated without report data), the
    DC gain of the plant, the bandwidths, the PI zero and the specs."""

    G_omega_dc: float
    one_over_G_omega_dc_db: float
    bandwidth_3db_rad_s: BandwidthPair
    zero_rad_s: float
    spec: SpeedSpec
    bode: BodePair | None = None
    step: StepPair | None = None
    root_locus: RootLocus | None = None


@dataclass(frozen=True)
class TorqueReport(Record):
    """What the report draws of the torque loop besides the verdicts (Fig. 5.13): the Routh
    data, the bandwidths and specs, and (with report data) Bode and step curves, the root
    locus, the settling-time bound of the forbidden region and the Fig. 5.13 cases."""

    routh: RouthData
    spec: TorqueSpec
    bandwidth_3db_rad_s: BandwidthPair
    bode: BodePair | None = None
    step: StepPair | None = None
    root_locus: RootLocus | None = None
    forbidden_real_part: float | None = None
    fig_5_13: tuple[Fig513Case, ...] = ()


@dataclass(frozen=True)
class CurvesReport(Record):
    """The report data of a loop without anything particular to draw: Bode and step curves and
    the root locus (the rigid axis's loops)."""

    bode: BodePair
    step: StepPair | None = None
    root_locus: RootLocus | None = None


@dataclass(frozen=True)
class LoopResult(Record):
    """One loop's design or verdict: gains, the plant, the open loops (state space, or transfer
    function where well conditioned), the verdicts (continuous and discrete), every spec and
    the report data.

    ``source`` is ``"designed"`` or ``"firmware"`` (gains from the project file). The JSON form
    adds the read-only keys ``closed_loop_poles`` (of both verdicts) and ``passed``.
    """

    loop: str
    source: str
    gains: Mapping[str, float]
    plant: Mapping[str, PlantValue]
    open_loop: Mapping[str, StateSpaceData | TransferData]
    verdict: VerdictPair
    specs: tuple[SpecCheck, ...]
    report: SpeedReport | TorqueReport | CurvesReport | None = None

    _derived_keys: ClassVar[frozenset[str]] = frozenset({"closed_loop_poles", "passed"})

    @property
    def verdict_continuous(self) -> LoopVerdict:
        return self.verdict.continuous

    @property
    def verdict_discrete(self) -> LoopVerdict:
        return self.verdict.discrete

    @property
    def passed(self) -> bool:
        return all(s.passed for s in self.specs)

    def to_dict(self) -> dict[str, Any]:
        d = super().to_dict()
        d["closed_loop_poles"] = {k: v["closed_loop_poles"] for k, v in d["verdict"].items()}
        d["passed"] = self.passed
        return d


def open_loops(Lc: Any, Ld: Any, *, inp: str, out: str) -> dict[str, StateSpaceData]:
    """The open loops in their artifact form: the state space as the primary form
    (:class:`design.drive.realisation.StateSpaceData`; num/den only where well conditioned)."""
    return {tag: state_space_dict(L, inputs=[inp], outputs=[out])
            for tag, L in (("continuous", Lc), ("discrete", Ld))}


def spec_both(checks: list[SpecCheck], name: str, *, vc: LoopVerdict, vd: LoopVerdict,
              get, required: Any, kind: str, unit: str) -> None:
    """Add the spec for the continuous and the discrete loop; a loop that is not stable fails
    every spec whatever its numbers say."""
    for tag, v in (("continuous", vc), ("discrete", vd)):
        ach = get(v) if v.stable else None
        c = check_spec(f"{name} ({tag})", required=required, achieved=ach, kind=kind,
                       unit=unit, note="" if v.stable else f"closed loop {v.status}")
        checks.append(c)


def stable_checks(vc: LoopVerdict, vd: LoopVerdict) -> list[SpecCheck]:
    """``stable (continuous)`` and ``stable (discrete)``: the closed-loop poles' verdicts."""
    return [check_spec(f"stable ({tag})", required=True, achieved=v.stable, kind="equal",
                       note="" if v.stable else f"closed loop {v.status}: poles "
                       f"{v.critical_pole}")
            for tag, v in (("continuous", vc), ("discrete", vd))]
