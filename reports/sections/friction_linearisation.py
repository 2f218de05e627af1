"""The friction the design used, linearised at its stated operating point: one small table
drawn from a :class:`design.drive.friction_linearisation.FrictionLinearisation` (design.json's
``friction_linearisation``), shown in the design section.

May import: :mod:`reports.sections` (the block helpers), :mod:`design.drive.friction_linearisation`.
"""

from __future__ import annotations

from design.drive.friction_linearisation import FrictionLinearisation
from reports.sections import cell, fmt, table


def friction_linearisation_block(lin: FrictionLinearisation) -> dict:
    """A table: the model and its parameters, then per direction the tangent at ±omega_op
    (torque, slope = F_vd of the feed-forward S_v,ff, offset = its F_vs)."""
    params = ", ".join(f"{k} = {fmt(v)}" for k, v in lin.params.items())
    rows = [[f"{line.omega:+g}", cell(fmt(line.torque), "num"), cell(fmt(line.slope), "num"),
             cell(fmt(line.offset), "num")] for line in lin.lines()]
    sym = "" if lin.negative is not None else " (odd model: the negative line mirrors)"
    return table(["ω_op [rad/s]", "τ(ω_op) [N·m]", "slope dτ/dω [N·m·s/rad]",
                  "offset [N·m]"], rows,
                 f"Friction used by the design: {lin.model} ({params}), linearised at "
                 f"ω_op = ±{fmt(lin.omega_op)} rad/s{sym}: {lin.reason}. The feed-forward "
                 "S_v,ff of Section 5.3.1 uses slope (F_vd) and offset (F_vs).")
