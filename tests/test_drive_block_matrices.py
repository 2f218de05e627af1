"""design.drive.plant.drive_block_matrices: the matrices the robust gate stacks per draw
(design.drive.robust.loops) are exactly those of the drive_block StateSpace."""

import numpy as np


def test_drive_block_matrices_are_the_statespace_ones():
    """The robust gate's per-draw matrices (no python-control object) are drive_block's."""
    from design.drive.plant import PlantOptions, drive_block, drive_block_matrices
    from sysid.models import DriveModel

    for model in (DriveModel.thesis(), DriveModel.thesis(model="three_mass")):
        for load, outputs in (("free", ("omega_m",)), ("clamped", ("omega_m", "tau_s"))):
            for opts in (PlantOptions(), PlantOptions(actuation="duty")):
                ss = drive_block(model, load=load, options=opts, outputs=outputs)
                mats = drive_block_matrices(model, load=load, options=opts, outputs=outputs)
                for M, name in zip(mats, "ABCD", strict=True):
                    np.testing.assert_array_equal(np.asarray(getattr(ss, name)), M)
