"""The matrix-level paths of the drive branch's hot loops give the same numbers, bit for bit, as
the StateSpace paths they stand for (issue 23: the FRF cross-check of ``jointlab identify``
evaluates its model ~800 times; speed work may not change a digit of identified.json)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from design.drive.plant import PlantOptions, drive_block_matrices, speed_plant
from design.drive.responses import freqresp, ss_freqresp
from design.drive.sampled import zoh_with_speed_estimate, zoh_with_speed_estimate_matrices
from sysid.models import ECM, DriveModel


def _models():
    rng = np.random.default_rng(23)
    base = DriveModel.cad()
    for _ in range(4):
        f = rng.uniform(0.3, 3.0, size=3)
        ecm = ECM(**{k: getattr(base.ecm, k) * f[2] for k in ("k1", "k2", "k3", "d1", "d2")})
        yield dataclasses.replace(base, J_m=base.J_m * f[0], J_l=base.J_l * f[1], ecm=ecm)


@pytest.mark.parametrize("actuation", ["duty", "torque"])
def test_speed_frf_matrices_equal_statespace_path(actuation):
    """speed_plant → zoh_with_speed_estimate → freqresp (Section 5.3.1's sampled speed plant)
    against drive_block_matrices → zoh_with_speed_estimate_matrices → ss_freqresp."""
    options = PlantOptions(actuation=actuation)
    w = np.geomspace(1.0, np.pi / 1e-3, 225)
    for m in _models():
        ref = freqresp(zoh_with_speed_estimate(speed_plant(m, options=options), 1e-3), w)
        A, B, C, D = drive_block_matrices(m, options=options, outputs=("omega_m",))
        got = ss_freqresp(*zoh_with_speed_estimate_matrices(A, B, C, D, 1e-3), w, dt=1e-3)
        assert np.array_equal(ref, got)


def test_zoh_matrices_with_sampled_rows_equal_statespace():
    """The two-output form (ω̂ and a sampled output) of the multirate torque plant."""
    from design.drive.plant import drive_block

    for m in _models():
        blk = drive_block(m, load="clamped", outputs=("omega_m", "theta_s"))
        H = zoh_with_speed_estimate(blk, 1e-3, sampled_rows=(1,))
        mats = zoh_with_speed_estimate_matrices(blk.A, blk.B, blk.C, blk.D, 1e-3,
                                                sampled_rows=(1,))
        for X, Y in zip((H.A, H.B, H.C, H.D), mats, strict=True):
            assert np.array_equal(X, Y)
