"""Control design, in three domains that read as equals:

* :mod:`design.drive`  the drive's loop design and verdicts (Section 5.3),
* :mod:`design.muscle` the virtual muscles (Chapter 2, Section 3.3),
* :mod:`design.bio`    the bio-inspired control (Chapters 3-5).

The public analysis API (``docs/api.md``), re-exported from :mod:`design.drive`::

    from design import analyse_loop, passivity_test, stability_region, routh_table

May import: :mod:`design.drive` (the re-exported API) only.
"""

from design.drive.passivity import PassivityResult, passivity_test
from design.drive.routh import RouthTable, routh_table
from design.drive.routh_region import StabilityRegion, stability_region
from design.drive.stability import LoopVerdict, analyse_loop

__all__ = [
    "LoopVerdict",
    "PassivityResult",
    "RouthTable",
    "StabilityRegion",
    "analyse_loop",
    "passivity_test",
    "routh_table",
    "stability_region",
]
