"""One identification step per experiment kind: logs in, an ``identified.json`` entry out.

Each step gets the experiment with its logs already loaded and validated
(:class:`jointlab.pipeline.LoadedExperiment`), calls the fitters of :mod:`sysid`, and returns
``{kind, models: {name: FitResult.to_dict()}, selected: {model, reason}, validation: [...]}``
(docs/interface.md, "Parameter names"). ``earlier`` maps the experiments fitted before this one to
their entries; the pipeline runs the kinds in :data:`USES_EARLIER` last.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from jointlab.project import Project, experiment_table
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
        raise ProjectError(f"[{experiment_table(exp.name)}].{key} = {value!r} is not one of "
                           f"{', '.join(map(str, choices))}")
    return value


def idim(project: Project, item, progress: Progress, earlier: dict) -> dict:
    """IDIM least squares of a rigid axis (sysid.idim), cross-tests and the closed-loop run."""
    from sysid.emps import simulate_emps
    from sysid.idim import MODELS, IDIMFit

    exp = item.experiment
    if len(item.logs) != 1:
        raise ProjectError(f"[{experiment_table(exp.name)}]: an idim experiment takes one "
                           f"estimation log, found {len(item.logs)}")
    log = item.logs[0]
    selected = _option(exp, "model", "coulomb_viscous", MODELS)
    settings = {"cutoff_hz": float(_option(exp, "cutoff_hz", 100.0)),
                "decimation": int(_option(exp, "decimation", 10))}
    fits = {name: IDIMFit(model=name, **settings).fit(log) for name in MODELS}
    results = {name: fit.result_ for name, fit in fits.items()}
    validation = []
    for vlog in item.validation:
        cross = fits[selected].cross_test(vlog).to_dict()
        cross["file"] = Path(vlog.source).name
        validation.append(cross)
    more = {"validation": validation, "sample_time_s": log.sample_time}
    if log.has("theta_ref") and "controller" in exp.options:
        progress(f"  {exp.name}: closed-loop simulation with the identified parameters")
        ctrl = exp.options["controller"]
        sim = simulate_emps(results[selected], log, q_ref=log["theta_ref"],
                            **{k: ctrl[k] for k in ("kp", "kv", "gtau") if k in ctrl})
        more["simulation"] = sim.summary().to_dict()
    rel = {n: r.extra["relative_error_percent"] for n, r in results.items()}
    reason = (f"{selected} is the model asked for in the project; relative errors: "
              + ", ".join(f"{n} {v:.4g} %" for n, v in rel.items()))
    return _entry(exp.kind, results, selected, reason, **more)


def _one_source(item) -> object:
    exp = item.experiment
    n = len(exp.files)
    if n != 1:
        raise ProjectError(f"[{experiment_table(exp.name)}]: a {exp.kind} experiment takes one log "
                           f"(or one plateau table), found {n}; split it into experiments")
    return item.logs[0] if item.logs else exp.files[0]


def friction_steps(project: Project, item, progress: Progress, earlier: dict) -> dict:
    """Friction models from constant-speed plateaus (sysid.friction, Section 5.2.2)."""
    from sysid.friction import MODELS, FrictionFit
    from sysid.plateaus import plateaus_from_table

    exp = item.experiment
    source = _one_source(item)
    if exp.options.get("format", "log") == "plateaus":
        # canonical names of the project map onto the table's omega/tau columns
        rename = {"omega_m": "omega", "tau_m": "tau"}
        source = plateaus_from_table(
            source, motion=project.drive.motion,
            columns={rename[k]: v for k, v in exp.columns.items() if k in rename} or None,
            units={rename[k]: v for k, v in exp.units.items() if k in rename} or None,
            table=f"[{experiment_table(exp.name)}]")
    models = tuple(_option(exp, "models", list(MODELS)))
    unknown = [m for m in models if m not in MODELS]
    if unknown:
        raise ProjectError(f"[{experiment_table(exp.name)}].models: unknown model(s) "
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
            raise ProjectError(f"[{experiment_table(exp.name)}].select = {forced!r} is not one of "
                               f"the fitted models {', '.join(entry['models'])}")
        auto = entry["selected"]
        entry["selected"] = {"model": forced, "reason": f"chosen in the project file "
                             f"(automatic choice: {auto['model']}: {auto['reason']})"}
    return entry


def stiffness(project: Project, item, progress: Progress, earlier: dict) -> dict:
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


def _short(path) -> str:
    return Path(str(path)).name


def _ecm_start(project: Project, exp) -> dict:
    """ECM starting values: the experiment's ``start``, else ``[drive.params]``, else Table 5.2."""
    from sysid.elastomer import PARAMS

    params = project.drive.params
    start = {k: params[k] for k in PARAMS if k in params}
    start.update(exp.options.get("start", {}))
    return start


def _elastomer_fit(project: Project, item):
    from sysid.elastomer import ElastomerFit

    exp = item.experiment
    band = exp.options.get("validation_band_rad_s")
    dt = project.design.get("torque", {}).get("sample_time_s", 4e-3)
    return ElastomerFit(start=_ecm_start(project, exp), band_rad_s=band,
                        torque_sample_time=float(dt)).fit(item.logs)


def elastomer(project: Project, item, progress: Progress, earlier: dict) -> dict:
    """ECM fit jointly over the records (sysid.elastomer, Section 5.1.2, eq. 5.1, Table 5.2).

    Options: ``start`` (k1..d2; default ``[drive.params]`` then Table 5.2) and
    ``validation_band_rad_s`` ([low, high]: the band for the frequency-response checks; default
    derived from the records' torsion spectra). The firmware ECM uses
    ``[design.torque].sample_time_s`` (default 4 ms, Table 5.8).
    """
    exp = item.experiment
    progress(f"  {exp.name}: ECM fit on {len(item.logs)} record(s)")
    fit = _elastomer_fit(project, item)
    validation = [v.to_dict() for v in fit.validate(item.validation)]
    res = fit.result_
    reason = (f"the ECM of eq. (5.1) is the only elastomer model; fit "
              f"{res.fit_percent['tau_l']:.2f} % over {len(item.logs)} record(s), band "
              f"{fit.band_rad_s_[0]:.3g}–{fit.band_rad_s_[1]:.3g} rad/s")
    return _entry(exp.kind, {"ecm": res}, "ecm", reason, validation=validation,
                  discrete=fit.discrete_.to_dict())


def _friction_start(project: Project, earlier: dict) -> tuple[dict, str]:
    """F_vd, F_vs of the coulomb_viscous model of the project's friction_steps experiment (fitted
    from a log), else Table 5.6."""
    from sysid.friction_models import CoulombViscousFriction

    for exp in project.experiments.values():
        entry = earlier.get(exp.name)
        if exp.kind == "friction_steps" and exp.options.get("format") != "plateaus" \
                and entry is not None and "coulomb_viscous" in entry["models"]:
            params = entry["models"]["coulomb_viscous"]["params"]
            vals = {name: params[name]["value"] for name in ("F_vd", "F_vs")}
            if vals["F_vd"] > 0 and vals["F_vs"] > 0:
                return vals, f"friction experiment {exp.name!r} (coulomb_viscous)"
    f = CoulombViscousFriction.table_5_6()
    return {"F_vd": f.F_vd, "F_vs": f.F_vs}, "Table 5.6"


def graybox(project: Project, item, progress: Progress, earlier: dict) -> dict:
    """Gray-box two-mass output-error fit (sysid.graybox, Section 5.2.3, eq. 5.5, Table 5.7).

    Starting values: the experiment's ``start``, then ``[drive.params]``, then the CAD values
    of Table 5.4 for the inertias; F_vd, F_vs from the project's friction_steps experiment
    (its coulomb_viscous model) or Table 5.6; the held ECM from the project's elastomer
    experiment or Table 5.2. Options ``relative_bounds`` (0.2) and
    ``outputs`` (list; default theta_m, omega_m and theta_l when logged).
    """
    from sysid.elastomer import PARAMS as ECM_PARAMS
    from sysid.graybox import GrayboxFit
    from sysid.models import ECM, DriveModel

    exp = item.experiment
    cad = DriveModel.cad()
    start = {"J_m": cad.J_m, "J_g": cad.J_g, "J_l": cad.J_l}
    start.update({k: v for k, v in project.drive.params.items() if k in start})
    fric, fric_src = _friction_start(project, earlier)
    start.update(fric)
    start.update({k: v for k, v in exp.options.get("start", {}).items()})
    ecm_src = "Table 5.2"
    base = DriveModel(N=project.drive.gear_ratio)
    for other in project.experiments.values():
        if other.kind == "elastomer" and other.name in earlier:
            progress(f"  {exp.name}: ECM from experiment {other.name!r}")
            params = earlier[other.name]["models"]["ecm"]["params"]
            base = DriveModel(N=project.drive.gear_ratio,
                              ecm=ECM(**{k: params[k]["value"] for k in ECM_PARAMS}))
            ecm_src = f"elastomer experiment {other.name!r}"
            break
    outputs = exp.options.get("outputs")
    progress(f"  {exp.name}: gray-box fit on {len(item.logs)} record(s)")
    fit = GrayboxFit(start=start, drive=base,
                     relative_bounds=float(exp.options.get("relative_bounds", 0.2)),
                     outputs=None if outputs is None else list(outputs)).fit(list(item.logs))
    validation = [v.to_dict() for v in fit.validate(item.validation)]
    res = fit.result_
    vtxt = ", ".join(f"{v['file']}: {v['fit_percent_mean']:.2f} %" for v in validation)
    reason = ("the two-mass model of eq. (5.5) is the model of Section 5.2.3; "
              f"not identifiable and held: {', '.join(fit.held_) or 'none'}; "
              f"validation fit (mean over outputs) {vtxt or 'no validation data'}")
    return _entry(exp.kind, {"two_mass": res}, "two_mass", reason, validation=validation,
                  sample_time_s=item.logs[0].sample_time,
                  start={"values": start, "friction_from": fric_src, "ecm_from": ecm_src})


#: kinds whose step starts from the results of other experiments of the project
USES_EARLIER = frozenset({"graybox"})

STEPS: dict[str, Callable] = {"idim": idim, "friction_steps": friction_steps,
                              "gearbox_clamp": stiffness, "stiffness": stiffness,
                              "elastomer": elastomer, "graybox": graybox}
