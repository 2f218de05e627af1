"""The tuner's parameter-space exchange (design.drive.tune, ``gate=``; docs/tuning.md,
"--robust"): a drive a gate returns becomes a scenario whose verdict every spec of check must
pass, the tuning is repeated until the gate passes, and a gate that never passes is one line
naming its rows. The gate here is a known one: the thesis drive (Table 5.7) with 20 % more
motor inertia must pass the speed specs too (the plain result's discrete overshoot is 0.227
there)."""

import dataclasses

import pytest

from design.drive.loops import evaluate_speed
from design.drive.specs import SpeedSpec
from design.drive.tune import tune_speed
from sysid.errors import DataError
from sysid.models import DriveModel

SPEC = SpeedSpec(bandwidth_max_rad_s=220)


@pytest.fixture(scope="module")
def model():
    return DriveModel.thesis()


def _fails(m, gains):
    return [c.name for c in evaluate_speed(m, gains, spec=SPEC, with_report=False).specs
            if not c.passed]


@pytest.mark.slow
def test_a_gated_drive_becomes_a_scenario_until_the_gate_passes(model):
    heavy = dataclasses.replace(model, J_m=1.2 * model.J_m)
    calls = []

    def gate(gains):
        calls.append(gains)
        bad = _fails(heavy, gains)
        return tuple(f"{n} (heavy motor)" for n in bad), ((heavy,) if bad else ())

    plain = tune_speed(model, spec=SPEC, ms_max=1.7, bisections=4)
    assert _fails(heavy, plain.gains), "the heavy drive must break the plain result"
    r = tune_speed(model, spec=SPEC, ms_max=1.7, bisections=4, gate=gate)
    assert r.gate_rounds == len(calls) == 2 and r.verdict_scenarios == 1
    assert not _fails(model, r.gains) and not _fails(heavy, r.gains)
    assert r.gains.i <= plain.gains.i      # a scenario only adds constraints


def test_a_gate_that_never_passes_is_one_line(model):
    def gate(gains):
        return ("overshoot (discrete) (worst case)",), ()

    with pytest.raises(DataError, match=r"no speed PI passes the robust gate.*binding: "
                                        r"overshoot \(discrete\) \(worst case\)") as exc:
        tune_speed(model, spec=SPEC, ms_max=1.7, bisections=1, gate=gate)
    assert "\n" not in str(exc.value)
