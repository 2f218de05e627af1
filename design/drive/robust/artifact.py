"""robust.json as a typed artifact: what ``jointlab check --confidence C`` / ``--worst-case``
writes beside checks.json (docs/robust.md).

:class:`RobustArtifact` (artifact ``"robust"``, version 1) holds the gate's mode and confidence,
the uncertain drive model (:class:`Uncertainty`: the :class:`UncertainParameter` records and the
fits' correlation matrices), the Monte Carlo run (:class:`MonteCarloRun`), one
:class:`RobustMetric` per verdict number (delta-method and Monte Carlo intervals, quantiles,
sensitivities), the histogram samples, the Bode bands over the draws (:class:`BodeBand`), the
worst-case box and values (:class:`BoxRange`, :class:`WorstCaseValue`), the Kharitonov / edge
verdict of the continuous torque loop (:class:`RobustStability`), the gains and specs checked,
where each method is valid, the gated :class:`CheckRow` rows and the (k, i) Routh band
(:class:`RouthBand`).

May import: :mod:`design.drive.artifacts`, :mod:`design.drive.plant`, :mod:`design.drive.specs`,
:mod:`design.drive.robust.uncertainty`, :mod:`sysid.serial` and the standard library.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar, Literal

from design.drive.artifacts import CheckRow
from design.drive.plant import PIGains
from design.drive.robust.uncertainty import UncertainParameter
from design.drive.specs import SpeedSpec, TorqueSpec
from sysid.serial import Artifact, Record

__all__ = ["BodeBand", "BoxRange", "Correlation", "GatedGains", "GatedSpecs", "MonteCarloRun",
           "RobustArtifact", "RobustMetric", "RobustStability", "RouthBand", "Uncertainty",
           "WorstCaseValue"]


@dataclass(frozen=True)
class Correlation(Record):
    """The correlation matrix of one fit's parameters (in the order of ``parameters``)."""

    parameters: tuple[str, ...]
    matrix: tuple[tuple[float, ...], ...]


@dataclass(frozen=True)
class Uncertainty(Record):
    """The uncertain drive model as written: its parameters, the fits' correlations and the two
    modelling assumptions in words."""

    parameters: tuple[UncertainParameter, ...]
    correlations: Mapping[str, Correlation]
    independence: str
    positivity: str


@dataclass(frozen=True)
class MonteCarloRun(Record):
    """How the Monte Carlo draws were run."""

    samples: int
    seed: int
    scheduler: str
    workers: int
    wall_time_s: float


@dataclass(frozen=True)
class RobustMetric(Record):
    """One verdict number: nominal value, delta-method stderr and two-sided interval, gradient
    per parameter, quantiles of the defined draws (keys ``"0.05"`` ...), the Monte Carlo
    two-sided interval and how many draws defined it (None: not known)."""

    nominal: float | None
    linearised_stderr: float | None
    linearised_interval: tuple[float | None, float | None]
    sensitivity: Mapping[str, float | None]
    quantiles: Mapping[str, float | None]
    mc_interval: tuple[float | None, float | None]
    n_defined: int


@dataclass(frozen=True)
class BodeBand(Record):
    """The open loop's Bode envelope over the draws (dB, deg) and the nominal curve."""

    omega: tuple[float, ...]
    mag_min: tuple[float, ...]
    mag_max: tuple[float, ...]
    phase_min: tuple[float, ...]
    phase_max: tuple[float, ...]
    nominal_mag: tuple[float, ...] = ()
    nominal_phase: tuple[float, ...] = ()


@dataclass(frozen=True)
class BoxRange(Record):
    """The worst-case box: ``k_sigma`` and ``[lower, upper]`` of each active parameter."""

    k_sigma: float
    parameters: Mapping[str, tuple[float, float]]


@dataclass(frozen=True)
class WorstCaseValue(Record):
    """The worst value of one verdict number over the box (None: not finite) and where."""

    key: str
    kind: str
    value: float | None
    at: Mapping[str, float]
    where: str


@dataclass(frozen=True)
class RobustStability(Record):
    """Kharitonov / edge theorem verdict of the continuous torque loop over the box."""

    coefficients_lower: tuple[float, ...]
    coefficients_upper: tuple[float, ...]
    kharitonov_stable: tuple[bool, ...]
    vertex_max_real_part: float | None
    edge_max_real_part: float | None
    verdict: str
    method: str
    note: str


@dataclass(frozen=True)
class GatedGains(Record):
    """The speed and torque PI gains the robust gate checked."""

    speed: PIGains
    torque: PIGains


@dataclass(frozen=True)
class GatedSpecs(Record):
    """The speed and torque spec tables the robust gate checked."""

    speed: SpeedSpec
    torque: TorqueSpec


@dataclass(frozen=True)
class RouthBand(Record):
    """The (k, i) stability boundary ``i_upper(k)`` of the continuous torque PI for the nominal
    drive and its band over ``n_drives`` draws (None: no stable i at that k)."""

    k: tuple[float, ...]
    nominal: tuple[float | None, ...]
    band_min: tuple[float | None, ...]
    band_max: tuple[float | None, ...]
    n_drives: int
    gains: PIGains


@dataclass(frozen=True)
class RobustArtifact(Artifact):
    """robust.json: the robust gate's verdicts and the data of the report's robust section."""

    ARTIFACT: ClassVar[str] = "robust"
    VERSION: ClassVar[int] = 1

    confidence: float
    mode: Literal["confidence", "worst_case"]
    uncertainty: Uncertainty
    monte_carlo: MonteCarloRun
    metrics: Mapping[str, RobustMetric]
    histograms: Mapping[str, Mapping[str, tuple[float, ...]]]
    bode: Mapping[str, BodeBand]
    box: BoxRange | None
    worst_case: Mapping[str, WorstCaseValue] | None
    robust_stability_torque: RobustStability | None
    gains: GatedGains
    specs: GatedSpecs
    validity: Mapping[str, str]
    checks: tuple[CheckRow, ...]
    routh_region: RouthBand | None
