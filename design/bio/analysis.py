"""Every bio-inspired study in one run: :class:`BioAnalysis`, the bio half of ``muscle.json``
(:class:`design.bio.artifact.MuscleArtifact`).

:func:`run_bio_analyses` runs Sections 3.2/3.4 (Figs. 3.2, 3.3, 3.8, 3.9, 3.13, 3.17),
Section 4.1 (Table 4.1, Fig. 4.2), Section 4.3 (Fig. 4.9) and Section 5.4 (Figs. 5.16-5.22 on the
drive twin). Its JSON form also carries, derived and read-only, every figure's claims
(``claims``, ``claims_holding``, ``claims_total``), the ``not_reproduced`` list and the
``figures`` list. :func:`design.bio.impedance.impedance_comparison` gives ``design.json``'s
``impedance_comparison``.

May import: the other modules of :mod:`design.bio`, :mod:`sysid.models`, :mod:`sysid.simulate`,
:mod:`sysid.serial`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from design.bio.common import Claim
from design.bio.drive import DriveExperimentConfig, DriveExperiments, drive_experiments
from design.bio.elbow import (
    Fig49Config,
    Fig49Result,
    WindowReading,
    fig_4_9_readings,
    window_readings,
)
from design.bio.stability import StabilityAnalysis, StabilityConfig, stability_analysis
from design.bio.torque_stiffness import TorqueStiffnessStudy, torque_stiffness_study
from sysid.firmware import Cascade
from sysid.models import DriveModel
from sysid.serial import Record, plain


@dataclass(frozen=True)
class BioConfig(Record):
    """Settings of :func:`run_bio_analyses` (defaults reproduce the thesis's scenarios)."""

    stability: StabilityConfig = field(default_factory=StabilityConfig)
    fig_4_9: Fig49Config = field(default_factory=Fig49Config)
    drive: DriveExperimentConfig = field(default_factory=DriveExperimentConfig)
    surface_angles: int = 13
    include_chapter_3: bool = True
    include_drive: bool = True
    include_sensitivity: bool = True


@dataclass(frozen=True)
class Missed:
    """One thesis result this implementation does not reproduce: its text, its number when
    it has one, and the reason (empty when the text says it)."""

    text: str
    claim: Claim | None
    reason: str


@dataclass(frozen=True)
class BioAnalysis(Record):
    """All bio-inspired results; ``claims`` gathers every figure's claims."""

    config: BioConfig
    stability: StabilityAnalysis
    fig_4_9: Fig49Result
    chapter_3: TorqueStiffnessStudy | None
    drive: DriveExperiments | None
    timings_s: dict[str, float]
    fig_4_9_window_unit_sensitivity: dict[str, WindowReading] | None = None

    _derived_keys = frozenset({"figures", "claims", "claims_holding", "claims_total",
                               "not_reproduced"})

    @property
    def claims(self) -> tuple[Claim, ...]:
        out = list(self.stability.claims) + list(self.fig_4_9.claims)
        if self.chapter_3 is not None:
            for r in self.chapter_3.runs:
                out += list(r.claims)
            out += list(self.chapter_3.surfaces.claims)
        if self.drive is not None:
            for r in self.drive.runs:
                out += list(r.claims)
            out += list(self.drive.claims)
        return tuple(out)

    @property
    def not_reproduced(self) -> tuple[Missed, ...]:
        """Thesis statements this model does not reproduce, with the number and the reason."""
        nrs = list(self.fig_4_9.not_reproduced)
        if self.drive is not None:
            for r in self.drive.runs:
                nrs += list(r.not_reproduced)
            nrs += list(self.drive.not_reproduced)
        return (tuple(Missed(text, None, "") for text in self.stability.not_reproduced)
                + tuple(Missed(n.claim.claim, n.claim, n.reason) for n in nrs))

    @property
    def figures(self) -> tuple[str, ...]:
        figs = ["Table 4.1", self.stability.figure, self.fig_4_9.figure]
        if self.chapter_3 is not None:
            figs += [r.figure for r in self.chapter_3.runs] + [self.chapter_3.surfaces.figure]
        if self.drive is not None:
            figs += [r.figure for r in self.drive.runs]
        return tuple(figs)

    def to_dict(self) -> dict[str, Any]:
        claims = [c.to_dict() for c in self.claims]
        missed = [{**(m.claim.to_dict() if m.claim else {"claim": m.text}), "reason": m.reason}
                  for m in self.not_reproduced]
        return {**super().to_dict(), "figures": list(self.figures), "claims": claims,
                "claims_holding": sum(1 for c in claims if c["holds"]),
                "claims_total": len(claims), "not_reproduced": plain(missed)}


def run_bio_analyses(*, config: BioConfig | None = None, drive_model: DriveModel | None = None,
                     cascade: Cascade | None = None,
                     progress: Callable[[str], None] | None = None) -> BioAnalysis:
    """Run every study; ``progress(message)`` is called before each step."""
    cfg = config or BioConfig()

    def say(msg: str) -> None:
        if progress is not None:
            progress(msg)

    timings = {}
    t0 = time.perf_counter()
    say("bio: stability of the loaded elbow (Section 4.1)")
    stab = stability_analysis(config=cfg.stability)
    timings["stability"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    say("bio: bio-inspired controller on the elbow (Fig. 4.9)")
    readings = fig_4_9_readings(config=cfg.fig_4_9)   # Fig. 4.9 is its default reading
    label, f49 = next(readings)
    timings["fig_4_9"] = time.perf_counter() - t0
    sens = None
    if cfg.include_sensitivity:
        t0 = time.perf_counter()
        say("bio: Fig. 4.9 under the readings of eq. (4.8)")
        # the other readings go on from Fig. 4.9's run where the window unit starts to matter
        sens = window_readings([(label, f49), *readings])
        timings["fig_4_9_sensitivity"] = time.perf_counter() - t0
    ch3 = None
    if cfg.include_chapter_3:
        t0 = time.perf_counter()
        say("bio: torque/stiffness controllers (Chapter 3)")
        ch3 = torque_stiffness_study(surface_angles=cfg.surface_angles)
        timings["chapter_3"] = time.perf_counter() - t0
    drv = None
    if cfg.include_drive:
        t0 = time.perf_counter()
        say("bio: controllers on the drive twin (Figs. 5.16-5.22)")
        drv = drive_experiments(drive_model or DriveModel.thesis(), config=cfg.drive,
                                cascade=cascade)
        timings["drive"] = time.perf_counter() - t0
    return BioAnalysis(config=cfg, stability=stab, fig_4_9=f49, chapter_3=ch3, drive=drv,
                       timings_s=timings, fig_4_9_window_unit_sensitivity=sens)


__all__ = ["BioConfig", "BioAnalysis", "Missed", "run_bio_analyses"]
