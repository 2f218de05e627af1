"""Test helper: the design-stage specs of one loop verdict at once (``stable`` first; a loop
that is not stable fails every spec). Only tests use it; the loop design builds its own spec rows
(design.drive.loopresult.spec_both)."""

from __future__ import annotations

import dataclasses

from design.drive.speccheck import SpecCheck, check_spec
from design.drive.stability import LoopVerdict


def check_loop_specs(verdict: LoopVerdict, *, phase_margin_min_deg: float | None = None,
                     gain_margin_min_db: float | None = None,
                     overshoot_max: float | None = None,
                     settling_time_max_s: float | None = None,
                     bandwidth_range_rad_s: tuple[float, float] | None = None,
                     delay_margin_min_s: float | None = None) -> tuple[SpecCheck, ...]:
    """The design-stage specs of one loop; ``stable`` is always checked first.

    For a loop that is not stable every spec fails (note "closed loop not stable"), whatever its
    margin numbers say.
    """
    checks = [check_spec("stable", required=True, achieved=verdict.stable, kind="equal",
                         note="" if verdict.stable else f"closed loop {verdict.status}")]
    bad = "" if verdict.stable else "closed loop not stable"

    def add(spec_name, required, achieved, kind, unit):
        c = check_spec(spec_name, required=required, achieved=achieved, kind=kind, unit=unit)
        if bad:
            c = dataclasses.replace(c, passed=False, note=bad)
        checks.append(c)

    step = verdict.step
    if phase_margin_min_deg is not None:
        add("phase_margin", phase_margin_min_deg, verdict.phase_margin_deg, "min", "deg")
    if gain_margin_min_db is not None:
        gm = min(verdict.gain_margin_upper_db, verdict.gain_margin_lower_db)
        add("gain_margin", gain_margin_min_db, gm, "min", "dB")
    if delay_margin_min_s is not None:
        add("delay_margin", delay_margin_min_s, verdict.delay_margin_s, "min", "s")
    if overshoot_max is not None:
        add("overshoot", overshoot_max, step.overshoot if step else None, "max", "1")
    if settling_time_max_s is not None:
        add("settling_time", settling_time_max_s, step.settling_time_s if step else None,
            "max", "s")
    if bandwidth_range_rad_s is not None:
        add("bandwidth", tuple(bandwidth_range_rad_s), verdict.bandwidth_rad_s, "range", "rad/s")
    return tuple(checks)
