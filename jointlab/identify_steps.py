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


def _one_source(item) -> object:
    exp = item.experiment
    n = len(exp.files)
    if n != 1:
        raise ProjectError(f"[experiments.{exp.name}]: a {exp.kind} experiment takes one log "
                           f"(or one plateau table), found {n}; split it into experiments")
    return item.logs[0] if item.logs else exp.files[0]


def friction_steps(project: Project, item, progress: Progress) -> dict:
    """Friction models from constant-speed plateaus (sysid.friction, Section 5.2.2)."""
    from sysid.friction import MODELS, FrictionFit, plateaus_from_table

    exp = item.experiment
    source = _one_source(item)
    if exp.options.get("format", "log") == "plateaus":
        # canonical names of the project map onto the table's omega/tau columns
        rename = {"omega_m": "omega", "tau_m": "tau"}
        source = plateaus_from_table(
            source, motion=project.drive.motion,
            columns={rename[k]: v for k, v in exp.columns.items() if k in rename} or None,
            units={rename[k]: v for k, v in exp.units.items() if k in rename} or None)
    models = tuple(_option(exp, "models", list(MODELS)))
    unknown = [m for m in models if m not in MODELS]
    if unknown:
        raise ProjectError(f"[experiments.{exp.name}].models: unknown model(s) "
                           f"{', '.join(unknown)}; known: {', '.join(MODELS)}")
    fit = FrictionFit(models=models, robust=bool(_option(exp, "robust", True)),
                      criterion=_option(exp, "criterion", "bic", ("bic", "aic", "aicc")))
    fit.fit(source)
    entry = fit.to_dict()
    return _select(exp, entry)


def _select(exp, entry: dict) -> dict:
    """Apply a forced ``select = "model"`` from the project, keeping the automatic reason."""
    forced = exp.options.get("select")
    if forced is not None:
        if forced not in entry["models"]:
            raise ProjectError(f"[experiments.{exp.name}].select = {forced!r} is not one of "
                               f"the fitted models {', '.join(entry['models'])}")
        auto = entry["selected"]
        entry["selected"] = {"model": forced, "reason": f"chosen in the project file "
                             f"(automatic choice: {auto['model']}: {auto['reason']})"}
    return entry


def stiffness(project: Project, item, progress: Progress) -> dict:
    """Gearbox (clamp test, Section 5.2.1) or spring stiffness (sysid.gearbox)."""
    from sysid.gearbox import StiffnessFit

    exp = item.experiment
    log = _one_source(item)
    models = tuple(_option(exp, "models", ["linear", "cubic"]))
    gear_ratio = exp.options.get("gear_ratio", project.drive.gear_ratio)
    fit = StiffnessFit(models=models, gear_ratio=gear_ratio if exp.kind == "gearbox_clamp"
                       else None, offset=bool(exp.options.get("offset", False)))
    fit.fit(log)
    entry = fit.to_dict()
    entry["kind"] = exp.kind
    return _select(exp, entry)


STEPS: dict[str, Callable] = {"idim": idim, "friction_steps": friction_steps,
                              "gearbox_clamp": stiffness, "stiffness": stiffness}
