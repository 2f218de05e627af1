"""Control design of the elastic joint drive: loops, verdicts, passivity, Routh regions.

The public analysis API (``docs/api.md``)::

    from design import analyse_loop, passivity_test, stability_region, routh_table
"""

from design.passivity import PassivityResult, passivity_test
from design.routh import RouthTable, routh_table
from design.routh_region import StabilityRegion, stability_region
from design.stability import LoopVerdict, analyse_loop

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
