"""Design and check steps: the loops of the project designed and verified (design.json)."""

from __future__ import annotations

from jointlab.pipeline import NotAvailable


def design(project, *, identified, progress):
    raise NotAvailable("jointlab design is not available yet: the control-design capability "
                       "(speed/torque PI, position loop, verdicts) lands with the control "
                       "design issue")


def check(project, *, identified, json_path, junit, progress):
    raise NotAvailable("jointlab check is not available yet: it lands with the control design "
                       "issue")
