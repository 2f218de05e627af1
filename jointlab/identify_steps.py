"""One identification step per experiment kind: logs in, an ``identified.json`` entry out.

Each step gets the experiment with its logs already loaded and validated
(:class:`jointlab.pipeline.LoadedExperiment`), calls the fitters of :mod:`sysid`, and returns
``{kind, models: {name: FitResult.to_dict()}, selected: {model, reason}, validation: [...]}``
(INTERFACE.md, "Parameter names").
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from jointlab.project import Project
from sysid.errors import ProjectError

Progress = Callable[[str], None]


def _entry(kind: str, results: dict, selected: str, reason: str, **more) -> dict:
    entry = {"kind": kind, "models": {name: r.to_dict() for name, r in results.items()},
             "selected": {"model": selected, "reason": reason}}
    entry.update(more)
    return entry


def _option(exp, key: str, default, choices=None):
    value = exp.options.get(key, default)
    if choices is not None and value not in choices:
        raise ProjectError(f"[experiments.{exp.name}].{key} = {value!r} is not one of "
                           f"{', '.join(map(str, choices))}")
    return value


def idim(project: Project, item, progress: Progress) -> dict:
    """IDIM least squares of a rigid axis (sysid.idim), cross-tests and the closed-loop run."""
    from sysid.emps import simulate_emps
    from sysid.idim import MODELS, IDIMFit

    exp = item.experiment
    if len(item.logs) != 1:
        raise ProjectError(f"[experiments.{exp.name}]: an idim experiment takes one estimation "
                           f"log, found {len(item.logs)}")
    log = item.logs[0]
    selected = _option(exp, "model", "coulomb_viscous", MODELS)
    settings = {"cutoff_hz": float(_option(exp, "cutoff_hz", 100.0)),
                "decimation": int(_option(exp, "decimation", 10))}
    fits = {name: IDIMFit(model=name, **settings).fit(log) for name in MODELS}
    results = {name: fit.result_ for name, fit in fits.items()}
    validation = []
    for vlog in item.validation:
        cross = fits[selected].cross_test(vlog)
        cross["file"] = Path(vlog.source).name
        validation.append(cross)
    more = {"validation": validation}
    if log.has("theta_ref") and "controller" in exp.options:
        progress(f"  {exp.name}: closed-loop simulation with the identified parameters")
        ctrl = exp.options["controller"]
        sim = simulate_emps(results[selected], log, q_ref=log["theta_ref"],
                            **{k: ctrl[k] for k in ("kp", "kv", "gtau") if k in ctrl})
        more["simulation"] = sim.to_dict()
    rel = {n: r.extra["relative_error_percent"] for n, r in results.items()}
    reason = (f"{selected} is the model asked for in the project; relative errors: "
              + ", ".join(f"{n} {v:.4g} %" for n, v in rel.items()))
    return _entry(exp.kind, results, selected, reason, **more)


STEPS: dict[str, Callable] = {"idim": idim}
