"""One identification step per experiment kind: logs in, an ``identified.json`` entry out.

Each step loads the experiment's logs through the project (validated), calls the fitter from
:mod:`sysid`, and returns ``{kind, models: {name: FitResult.to_dict()}, selected, validation}``
(INTERFACE.md, "Parameter names").
"""

from __future__ import annotations

from collections.abc import Callable

from jointlab.project import Project

# (project, LoadedExperiment, progress) -> identified.json entry
Step = Callable[[Project, object, Callable[[str], None]], dict]

STEPS: dict[str, Step] = {}
