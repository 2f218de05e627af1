"""Control design, in three domains that read as equals:

* :mod:`design.drive`  the drive's loop design and verdicts (Section 5.3),
* :mod:`design.muscle` the virtual muscles (Chapter 2, Section 3.3),
* :mod:`design.bio`    the bio-inspired control (Chapters 3-5).

The public analysis API (``docs/api.md``), re-exported from :mod:`design.drive`::

    from design import analyse_loop, passivity_test, stability_region, routh_table

The re-exports are resolved on first use (PEP 562): ``import design.muscle`` must not import
python-control (≈ 1.6 s of CPU), so that ``jointlab run`` can start the muscle analyses before
the drive's modules are imported (:mod:`jointlab.head_start`).

May import: :mod:`design.drive` (the re-exported API) only.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

#: public name -> the module of design.drive that defines it
_EXPORTS = {
    "PassivityResult": "design.drive.passivity", "passivity_test": "design.drive.passivity",
    "RouthTable": "design.drive.routh", "routh_table": "design.drive.routh",
    "StabilityRegion": "design.drive.routh_region", "stability_region": "design.drive.routh_region",
    "LoopVerdict": "design.drive.stability", "analyse_loop": "design.drive.stability",
}

__all__ = ["LoopVerdict", "PassivityResult", "RouthTable", "StabilityRegion", "analyse_loop",
           "passivity_test", "routh_table", "stability_region"]

if TYPE_CHECKING:
    from design.drive.passivity import PassivityResult, passivity_test
    from design.drive.routh import RouthTable, routh_table
    from design.drive.routh_region import StabilityRegion, stability_region
    from design.drive.stability import LoopVerdict, analyse_loop


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value  # resolved once
        return value
    raise AttributeError(f"module 'design' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
