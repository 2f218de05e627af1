"""measured_verdicts is cached on its inputs (issue 23: design and check of one run ask for the
same verdicts): an equal FRF read again is a hit with the same verdicts as a fresh
computation; another FRF, gain or model is a miss (docs/frequency_response.md, "Margins of the
measured loop")."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np

from design.drive.loops import speed_plant_discrete
from design.drive.responses import freqresp
from design.drive.specs import SpeedSpec, TorqueSpec
from jointlab import measured_steps
from jointlab.design_model import drive_model_for_design
from jointlab.pipeline import DEFAULT_PROJECT
from jointlab.project import load_project
from sysid.frequency.response import MeasuredFRF


class _Identified:
    def __init__(self, frf):
        self.entry = SimpleNamespace(kind="frequency_response", loop="speed", frf=frf)

    def of_kind(self, *kinds):
        return {"sweep": self.entry}


def _frf(P, T: float, scale: float = 1.0) -> MeasuredFRF:
    w = 2 * math.pi * np.arange(1.0, 451.0, 2.0)
    G = scale * freqresp(P, w)
    return MeasuredFRF(omega_rad_s=tuple(w), re=tuple(G.real), im=tuple(G.imag),
                       std=tuple(0.005 * np.abs(G)), coherence=None, method="periodic",
                       estimate="indirect", sample_time_s=T)


def test_equal_inputs_hit_the_cache_and_give_the_fresh_verdicts():
    project = load_project(DEFAULT_PROJECT)
    model, _ = drive_model_for_design(project, None)
    sspec = SpeedSpec.from_table(project.design["speed"])
    tspec = TorqueSpec.from_table(project.design["torque"])
    P = speed_plant_discrete(model, spec=sspec)
    measured_steps._verdicts.cache_clear()

    def verdicts(frf, m=model):
        return measured_steps.measured_verdicts(project, m, _Identified(frf), speed_spec=sspec,
                                                torque_spec=tspec)

    first = verdicts(_frf(P, sspec.sample_time_s))
    again = verdicts(_frf(P, sspec.sample_time_s))          # an equal FRF, another object
    assert measured_steps._verdicts.cache_info().hits == 1
    assert again == first
    fresh = measured_steps._verdicts.__wrapped__(
        model, tuple((loop, None if project.gains(loop) is None else
                      tuple(sorted(project.gains(loop).items())))
                     for loop in ("speed", "torque", "position")),
        sspec, tspec, (("sweep", "speed", _frf(P, sspec.sample_time_s)),))
    assert fresh == first
    # another FRF (the plant's gain doubled) and another model are new verdicts
    other = verdicts(_frf(P, sspec.sample_time_s, scale=2.0))
    assert other["sweep"].gain_margin_upper_db != first["sweep"].gain_margin_upper_db
    verdicts(_frf(P, sspec.sample_time_s), m=dataclasses.replace(model, J_l=2 * model.J_l))
    assert measured_steps._verdicts.cache_info().misses == 3
