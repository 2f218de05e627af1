"""The measured checks of ``check``: the margins of every ``frequency_response`` experiment's
loop ``L = C·Ĝ`` with the project's firmware gains, as check rows (docs/frequency_response.md,
"Margins of the measured loop"; docs/ci.md). The verdicts are
:func:`design.drive.measured.measured_loop`'s; this module maps the project and
identified.json onto it and says where model and measurement disagree.

May import :mod:`design.drive.artifacts`, :mod:`design.drive.measured`,
:mod:`design.drive.specs`, :mod:`sysid` and the standard library.
"""

from __future__ import annotations

import functools
import math

from design.drive.artifacts import CheckRow
from design.drive.measured import MeasuredLoopVerdict, loop_parts, measured_checks, measured_loop
from design.drive.specs import SpeedSpec, TorqueSpec
from sysid.models import DriveModel

__all__ = ["MEASURED_KIND", "disagreements", "measured_rows", "measured_verdicts"]

#: the experiment kind whose FRF the measured checks read
MEASURED_KIND = "frequency_response"


def measured_verdicts(project, model: DriveModel, identified, *, speed_spec: SpeedSpec,
                      torque_spec: TorqueSpec) -> dict[str, MeasuredLoopVerdict]:
    """One verdict per ``frequency_response`` experiment that names a ``loop`` (an open-loop
    log without one identifies the plant only), by experiment name."""
    if identified is None:
        return {}
    gains = tuple((loop, None if g is None else tuple(sorted(g.items())))
                  for loop, g in ((loop, project.gains(loop))
                                  for loop in ("speed", "torque", "position")))
    experiments = tuple((name, entry.loop, entry.frf)
                        for name, entry in identified.of_kind(MEASURED_KIND).items()
                        if getattr(entry, "loop", None) is not None)
    key = (model, gains, speed_spec, torque_spec, experiments)
    try:
        # design and check of one run ask for the same verdicts (jointlab run's drive worker)
        return dict(_verdicts(*key))
    except TypeError:  # pragma: no cover - an unhashable part: compute without the cache
        return dict(_verdicts.__wrapped__(*key))


@functools.lru_cache(maxsize=4)
def _verdicts(model: DriveModel, gains: tuple, speed_spec: SpeedSpec, torque_spec: TorqueSpec,
              experiments: tuple) -> dict[str, MeasuredLoopVerdict]:
    """:func:`measured_verdicts` of hashable inputs (a pure function of them: cached)."""
    by_loop = {loop: None if g is None else dict(g) for loop, g in gains}
    out = {}
    for name, loop, frf in experiments:
        C, P = loop_parts(model, loop, gains=by_loop, speed_spec=speed_spec,
                          torque_spec=torque_spec, experiment=name)
        out[name] = measured_loop(frf, controller=C, plant_model=P, loop=loop,
                                  experiment=name)
    return out


def measured_rows(verdicts: dict[str, MeasuredLoopVerdict], *, speed_spec: SpeedSpec,
                  torque_spec: TorqueSpec) -> list[CheckRow]:
    """The check rows ``stable (measured)``, ``phase_margin (measured)``,
    ``gain_margin (measured)`` and ``modulus_margin (measured)`` of every verdict, each naming
    its experiment."""
    rows = []
    for name, v in verdicts.items():
        spec = speed_spec if v.loop == "speed" else torque_spec
        for c in measured_checks(v, phase_margin_deg=spec.phase_margin_deg,
                                 gain_margin_min_db=spec.gain_margin_min_db,
                                 modulus_margin_max=spec.modulus_margin_max):
            rows.append(CheckRow.of(v.loop, c, "firmware").with_experiment(name))
    return rows


def _base(name: str) -> str:
    return name.rsplit(" (", 1)[0]


def disagreements(rows: list[CheckRow]) -> list[str]:
    """One sentence per failing measured check whose model check (the discrete loop, the same
    controller) passes: which of the two disagrees and by how much."""
    model = {(r.loop, _base(r.name)): r for r in rows
             if r.experiment is None and r.name.endswith("(discrete)")}
    out = []
    for r in rows:
        if r.experiment is None or r.passed:
            continue
        m = model.get((r.loop, _base(r.name)))
        if m is None or not m.passed:
            continue
        what = f"{r.loop}.{_base(r.name)}"
        unit = "" if r.unit in ("", "1") else f" {r.unit}"
        if isinstance(r.achieved, float) and isinstance(m.achieved, float) and all(
                math.isfinite(x) for x in (r.achieved, m.achieved)):
            by = f", {abs(m.achieved - r.achieved):.3g}{unit} apart"
            meas = f"{r.achieved:.4g}{unit}"
            mod = f"{m.achieved:.4g}{unit}"
        else:
            by, meas, mod = "", str(r.achieved), str(m.achieved)
        req = f", required {r.required:g}" if isinstance(r.required, float) else ""
        out.append(f"{what}: the model passes ({mod}) but the measurement {r.experiment!r} "
                   f"misses it ({meas}{req}{by})")
    return out
