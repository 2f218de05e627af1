"""The twin's runs stepped as one stack (sysid.simulate.simulate_cascade_runs) equal the same
runs one after the other (simulate_cascade) bit for bit: the stack's matrix products are one
BLAS matrix-vector product per run, the call a run alone makes."""

import dataclasses
import json

import numpy as np
import pytest

from design.bio.drive import DriveExperimentConfig, bio_experiment, pd_experiment
from sysid.errors import ProjectError
from sysid.firmware import Cascade
from sysid.models import CubicGearbox, DriveModel
from sysid.simulate import (
    Environment,
    Sensors,
    SimResult,
    simulate_cascade,
    simulate_cascade_runs,
)


def _identical(a: SimResult, b: SimResult) -> None:
    for f in dataclasses.fields(SimResult):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert x.shape == y.shape, f.name
            # the same bits: NaN where NaN, and the sign of every zero
            assert np.array_equal(x, y, equal_nan=True), f.name
            assert np.array_equal(np.signbit(x), np.signbit(y)), f.name
        else:
            assert x == y, f.name


class _Law:
    """A position PD with its own reference and gain (the laws of a stack differ)."""

    def __init__(self, ref: float, kp: float) -> None:
        self.ref, self.kp = ref, kp

    def __call__(self, t, m):
        return self.kp * (self.ref - m.theta_l) - 0.1 * m.omega_l


LAWS = [(0.3, 10.0), (-0.2, 40.0), (0.05, 100.0)]
LOADS = [None, lambda t: 0.5 * np.sin(7.0 * t), 0.2]


@pytest.mark.parametrize("case", ["torque", "duty", "noise", "cubic_gearbox", "spring_x0"])
def test_stack_equals_the_runs_one_after_the_other(case):
    model = DriveModel.thesis()
    kw = dict(duration=0.4, environment=Environment(inertia=5e-3))
    if case == "duty":
        kw["cascade"] = Cascade(speed_output="duty")
    elif case == "noise":
        kw["sensors"] = Sensors(current_noise_std=0.02)
    elif case == "cubic_gearbox":   # per-run tangent matrices of the cubic gearbox
        model = dataclasses.replace(DriveModel.thesis(model="three_mass"),
                                    gearbox=CubicGearbox())
    elif case == "spring_x0":
        kw.update(environment=Environment.spring(stiffness=5.0, damping=0.1, theta0=0.1),
                  x0={"omega_m": 2.0})
    rng = (lambda: np.random.default_rng(7)) if case == "noise" else (lambda: None)
    stacked = simulate_cascade_runs(model, laws=[_Law(*p) for p in LAWS], tau_l=LOADS,
                                    rng=rng(), **kw)
    gen = rng()   # one generator through the runs one after the other: the same draws
    alone = [simulate_cascade(model, law=_Law(*p), tau_l=load, rng=gen, **kw)
             for p, load in zip(LAWS, LOADS, strict=True)]
    assert len(stacked) == len(alone)
    for a, b in zip(stacked, alone, strict=True):
        _identical(a, b)
    # the runs really differ (a stack that returned one run three times would pass above)
    assert not np.array_equal(stacked[0].theta_l_true, stacked[1].theta_l_true)


def test_a_stack_of_one_is_the_single_run():
    model = DriveModel.thesis()
    a = simulate_cascade_runs(model, duration=0.3, laws=[_Law(0.2, 10.0)])[0]
    b = simulate_cascade(model, duration=0.3, law=_Law(0.2, 10.0))
    _identical(a, b)
    assert a.mode == "law"


def test_stack_needs_one_load_per_law():
    with pytest.raises(ProjectError, match="as many tau_l"):
        simulate_cascade_runs(DriveModel.thesis(), duration=0.1, laws=[_Law(0.1, 1.0)] * 2,
                              tau_l=[None])
    with pytest.raises(ProjectError, match="one or more laws"):
        simulate_cascade_runs(DriveModel.thesis(), duration=0.1, laws=[])


@pytest.mark.slow  # seven 5-s twin runs twice, ~2 s CPU
def test_drive_experiments_run_as_their_own_runs():
    """The bio drive runs (Figs. 5.16-5.22) stepped as one stack give the experiments of
    pd_experiment/bio_experiment, each on its own twin run (a short config)."""
    from design.bio.drive import drive_experiments
    cfg = DriveExperimentConfig(duration=5.0, t_switch=2.5, pulses_at=(2.0, 4.0))
    together = drive_experiments(config=cfg)
    alone = ([pd_experiment(DriveModel.thesis(), d, config=cfg)
              for d in ("none", "slow", "fast")]
             + [bio_experiment(DriveModel.thesis(), d, config=cfg)
                for d in ("none", "slow", "fast", "pulses")])
    assert (json.dumps([r.to_dict() for r in together.runs])
            == json.dumps([r.to_dict() for r in alone]))


def test_unknown_disturbance_is_refused_before_the_run():
    with pytest.raises(ValueError, match="no PD experiment"):
        pd_experiment(DriveModel.thesis(), "pulses")
