"""The speed and torque loops of :mod:`design.drive.loops` built for a batch of drives.

Only the drive mechanics come from :func:`design.drive.plant.drive_block_matrices` per draw (any
model kind, any plant option; its matrices, no python-control object); everything above it —
the PI controllers, the closed speed loop, the ZOH with the backward-difference speed estimate,
the delay, the multirate lifting and the firmware's Tustin ECM — is the batched algebra of
:mod:`design.drive.robust.lti`, so that the cost of a draw is a few microseconds of numpy
instead of a stack of python-control objects.

May import: numpy, :mod:`design.drive.plant`, :mod:`design.drive.robust`,
:mod:`design.drive.robust.verdicts`, :mod:`design.drive.specs`, :mod:`sysid.models` and the
standard library.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from design.drive.plant import DEFAULT_OPTIONS, PIGains, PlantOptions, drive_block_matrices
from design.drive.robust import lti
from design.drive.robust.verdicts import frequency_response, loop_metrics
from design.drive.specs import SpeedSpec, TorqueSpec
from sysid.models import DriveModel


@dataclass(frozen=True)
class LoopSetup:
    """What the loops of a check depend on besides the drive: gains, specs, plant options."""

    speed: PIGains
    torque: PIGains
    speed_spec: SpeedSpec = SpeedSpec()
    torque_spec: TorqueSpec = TorqueSpec()
    options: PlantOptions = DEFAULT_OPTIONS


def _blocks(models: Sequence[DriveModel], load: str, outputs: tuple[str, ...],
            options: PlantOptions) -> lti.Batch:
    mats = [drive_block_matrices(m, load=load, options=options, outputs=outputs)
            for m in models]
    return tuple(np.stack([np.asarray(s[j], float) for s in mats]) for j in range(4))


def speed_loops(models: Sequence[DriveModel], setup: LoopSetup
                ) -> tuple[list[lti.Batch], list[lti.Batch]]:
    """Open loops ``F_omega`` (continuous, discrete) as :func:`design.drive.loops.speed_loops`, each
    as its factors in signal order (controller with the loop's filters, delay, plant)."""
    A, B, C, D = _blocks(models, "free", ("omega_m",), setup.options)
    b, g, T = len(models), setup.speed, setup.speed_spec.sample_time_s
    G = (A, B[:, :, :1], C, D[:, :, :1])
    filters = setup.speed_spec.filters
    Lc = [lti.controller(g, filters, None, b), G]
    Hd = lti.zoh_with_speed_estimate(*G, T)
    Ld = [lti.controller(g, filters, T, b), lti.delay(setup.speed_spec.delay_samples, T, b), Hd]
    return Lc, Ld


def torque_loops(models: Sequence[DriveModel], setup: LoopSetup
                 ) -> tuple[list[lti.Batch], list[lti.Batch]]:
    """Open loops ``F_tau`` (continuous, discrete) as :func:`design.drive.loops.torque_loops`, as
    factors in signal order."""
    b, sp, g = len(models), setup.speed, setup.torque
    ts, ss = setup.torque_spec, setup.speed_spec
    # continuous: the speed loop (the PI and its filters, e -> u: Ak, Bk, Ck, Dk) closed on
    # the clamped drive, omega_ref -> tau_s
    A, B, C, D = _blocks(models, ts.load, ("omega_m", "tau_s"), setup.options)
    bu, c0, c1 = B[:, :, :1], C[:, :1], C[:, 1:2]
    Ak, Bk, Ck, Dk = lti.controller(sp, ss.filters, None, b)
    n, m = A.shape[1], Ak.shape[1]
    Aw = np.zeros((b, n + m, n + m))
    Aw[:, :n, :n] = A - bu @ Dk @ c0
    Aw[:, :n, n:] = bu @ Ck
    Aw[:, n:, :n] = -Bk @ c0
    Aw[:, n:, n:] = Ak
    Bw = np.concatenate([bu @ Dk, Bk], axis=1)
    Cw = np.concatenate([c1, np.zeros((b, 1, m))], axis=2)
    Gt = (Aw, Bw, Cw, np.zeros((b, 1, 1)))
    Lc = [lti.controller(g, ts.filters, None, b), Gt]
    # discrete: inner loop at the speed rate, lifted to the torque rate, Tustin ECM
    T4, dt = ts.sample_time_s, ss.sample_time_s
    m = int(round(T4 / dt))
    A, B, C, D = _blocks(models, ts.load, ("omega_m", "theta_s"), setup.options)
    Hd = lti.zoh_with_speed_estimate(A, B, C, D, dt, sampled_rows=(1,))
    Wd = lti.close_discrete_speed_loop(Hd, sp, dt, ss.delay_samples, ss.filters)
    P4, G4, C4, D4 = lti.lift(Wd, m)
    theta = (P4, G4, C4[:, 1:2], D4[:, 1:2])
    ecm = tuple(np.stack([np.asarray(M, float) for M in mats])
                for mats in zip(*(mm.ecm.matrices() for mm in models), strict=True))
    P = lti.series(theta, lti.tustin(ecm, T4))
    Ld = [lti.controller(g, ts.filters, T4, b), lti.delay(ts.delay_samples, T4, b), P]
    return Lc, Ld


def _loops_of(loop: str, models: Sequence[DriveModel], setup: LoopSetup):
    """(continuous factors, discrete factors, the discrete loop's period) of ``loop``."""
    if loop == "speed":
        Lc, Ld = speed_loops(models, setup)
        return Lc, Ld, setup.speed_spec.sample_time_s
    Lc, Ld = torque_loops(models, setup)
    return Lc, Ld, setup.torque_spec.sample_time_s


def _bode(L: list[lti.Batch], dt: float | None, w) -> np.ndarray:
    w = np.asarray(w, float)
    if dt is not None:
        w = w[w < np.pi / dt]
    return frequency_response(L, dt, w)


def evaluate(models: Sequence[DriveModel], setup: LoopSetup, *,
             loops: tuple[str, ...] = ("speed", "torque"),
             tags: tuple[str, ...] = ("continuous", "discrete"),
             bode: Mapping[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """Every verdict number of the ``loops`` (``tags``: continuous, discrete) for each drive of
    ``models``, keyed
    ``"<loop>.<continuous|discrete>.<metric>"`` (see
    :func:`design.drive.robust.verdicts.loop_metrics`) plus ``speed.plant_dc_gain``
    (``G_omega(0)``, the final-value check). With ``bode`` (``{loop: omega grid}``) also
    ``"<loop>.<tag>.bode"``: the complex responses (n, m)."""
    out: dict[str, np.ndarray] = {}
    for loop in loops:
        Lc, Ld, dts = _loops_of(loop, models, setup)
        if loop == "speed":
            A, B, C, D = Lc[1]
            out["speed.plant_dc_gain"] = (D[:, 0, 0] - (C @ np.linalg.solve(A, B))[:, 0, 0])
        for tag, L, dt in (("continuous", Lc, None), ("discrete", Ld, dts)):
            if tag not in tags:
                continue
            for k, v in loop_metrics(L, dt).items():
                out[f"{loop}.{tag}.{k}"] = v
            if bode is not None and loop in bode:
                out[f"{loop}.{tag}.bode"] = _bode(L, dt, bode[loop])
    return out


def bode_responses(models: Sequence[DriveModel], setup: LoopSetup,
                   bode: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The ``"<loop>.<tag>.bode"`` responses of :func:`evaluate` alone, keyed ``"<loop>.<tag>"``
    (the nominal curves of robust.json: no verdict numbers computed for them)."""
    out: dict[str, np.ndarray] = {}
    for loop, w in bode.items():
        Lc, Ld, dts = _loops_of(loop, models, setup)
        for tag, L, dt in (("continuous", Lc, None), ("discrete", Ld, dts)):
            out[f"{loop}.{tag}"] = _bode(L, dt, w)
    return out
