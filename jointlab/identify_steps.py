"""One identification step per experiment kind: logs in, a typed ``identified.json`` entry out.

Each step gets the experiment with its logs already loaded and validated
(:class:`jointlab.pipeline.LoadedExperiment`), calls the fitters of :mod:`sysid` and returns the
estimator's result object (the :class:`sysid.identified.ExperimentResult` of the kind: fitted
models, selection and the kind's typed parts; docs/interface.md, "Parameter names"), completed
with what the project adds (validation records, a forced selection, the sources of a start).
``earlier`` maps the experiments fitted before this one to their result objects; the pipeline
runs the kinds in :data:`USES_EARLIER` last.

May import: :mod:`jointlab.project`, :mod:`sysid.elastomer`, :mod:`sysid.emps`,
:mod:`sysid.errors`, :mod:`sysid.fit_records`, :mod:`sysid.friction`,
:mod:`sysid.friction_models`, :mod:`sysid.gearbox`, :mod:`sysid.graybox`,
:mod:`sysid.identified`, :mod:`sysid.idim`, :mod:`sysid.models`, :mod:`sysid.plateaus`,
:mod:`sysid.frequency`, numpy, the standard library and, for the frequency-response cross-check,
:mod:`design.drive` (the plant the speed PI sees) and :mod:`jointlab.design_model`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np

from jointlab.project import Project, experiment_table
from sysid.errors import ProjectError
from sysid.identified import ExperimentResult, Selection

Progress = Callable[[str], None]


def _option(exp, key: str, default, choices=None):
    value = exp.options.get(key, default)
    if choices is not None and value not in choices:
        raise ProjectError(f"[{experiment_table(exp.name)}].{key} = {value!r} is not one of "
                           f"{', '.join(map(str, choices))}")
    return value


def idim(project: Project, item, progress: Progress, earlier: dict) -> ExperimentResult:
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
    validation = tuple(dataclasses.replace(fits[selected].cross_test(vlog),
                                           file=Path(vlog.source).name)
                       for vlog in item.validation)
    simulation = None
    if log.has("theta_ref") and "controller" in exp.options:
        progress(f"  {exp.name}: closed-loop simulation with the identified parameters")
        ctrl = exp.options["controller"]
        simulation = simulate_emps(results[selected], log, q_ref=log["theta_ref"],
                                   **{k: ctrl[k] for k in ("kp", "kv", "gtau")
                                      if k in ctrl}).summary()
    rel = {n: r.extra["relative_error_percent"] for n, r in results.items()}
    reason = (f"{selected} is the model asked for in the project; relative errors: "
              + ", ".join(f"{n} {v:.4g} %" for n, v in rel.items()))
    return dataclasses.replace(fits[selected].to_result(), models=results,
                               selected=Selection(model=selected, reason=reason,
                                                  criterion="project"),
                               sample_time_s=log.sample_time, validation=validation,
                               simulation=simulation)


def _one_source(item) -> object:
    exp = item.experiment
    n = len(exp.files)
    if n != 1:
        raise ProjectError(f"[{experiment_table(exp.name)}]: a {exp.kind} experiment takes one log "
                           f"(or one plateau table), found {n}; split it into experiments")
    return item.logs[0] if item.logs else exp.files[0]


def friction_steps(project: Project, item, progress: Progress, earlier: dict) -> ExperimentResult:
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
    return _select(exp, fit.fit(source).to_result())


def _select(exp, result: ExperimentResult) -> ExperimentResult:
    """Apply a forced ``select = "model"`` from the project, keeping the automatic reason."""
    forced = exp.options.get("select")
    if forced is None:
        return result
    if forced not in result.models:
        raise ProjectError(f"[{experiment_table(exp.name)}].select = {forced!r} is not one of "
                           f"the fitted models {', '.join(result.models)}")
    auto = result.selected
    fit = result.models[forced]
    return dataclasses.replace(
        result, plausible=fit.plausible, plausibility=fit.plausibility,
        selected=Selection(model=forced, criterion="project",
                           reason=f"chosen in the project file (automatic choice: "
                                  f"{auto.model}: {auto.reason})"))


def stiffness(project: Project, item, progress: Progress, earlier: dict) -> ExperimentResult:
    """Gearbox (clamp test, Section 5.2.1) or spring stiffness (sysid.gearbox)."""
    from sysid.gearbox import StiffnessFit

    exp = item.experiment
    log = _one_source(item)
    models = tuple(_option(exp, "models", ["linear", "cubic"]))
    gear_ratio = exp.options.get("gear_ratio", project.drive.gear_ratio)
    fit = StiffnessFit(models=models, gear_ratio=gear_ratio if exp.kind == "gearbox_clamp"
                       else None, offset=bool(exp.options.get("offset", False)))
    result = dataclasses.replace(fit.fit(log).to_result(), kind=exp.kind)
    return _select(exp, result)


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


def elastomer(project: Project, item, progress: Progress, earlier: dict) -> ExperimentResult:
    """ECM fit jointly over the records (sysid.elastomer, Section 5.1.2, eq. 5.1, Table 5.2).

    Options: ``start`` (k1..d2; default ``[drive.params]`` then Table 5.2) and
    ``validation_band_rad_s`` ([low, high]: the band for the frequency-response checks; default
    derived from the records' torsion spectra). The firmware ECM uses
    ``[design.torque].sample_time_s`` (default 4 ms, Table 5.8).
    """
    exp = item.experiment
    progress(f"  {exp.name}: ECM fit on {len(item.logs)} record(s)")
    fit = _elastomer_fit(project, item)
    return dataclasses.replace(fit.to_result(), validation=fit.validate(item.validation))


def _friction_start(project: Project, earlier: dict) -> tuple[dict, str]:
    """F_vd, F_vs of the coulomb_viscous model of the project's friction_steps experiment (fitted
    from a log), else Table 5.6."""
    from sysid.friction_models import CoulombViscousFriction

    for exp in project.experiments.values():
        result = earlier.get(exp.name)
        if exp.kind == "friction_steps" and exp.options.get("format") != "plateaus" \
                and result is not None and "coulomb_viscous" in result.models:
            fit = result.models["coulomb_viscous"]
            vals = {name: fit[name].value for name in CoulombViscousFriction.PARAMS}
            if vals["F_vd"] > 0 and vals["F_vs"] > 0:
                return vals, f"friction experiment {exp.name!r} (coulomb_viscous)"
    f = CoulombViscousFriction.table_5_6()
    return {"F_vd": f.F_vd, "F_vs": f.F_vs}, "Table 5.6"


def _ecm_of(project: Project, earlier: dict, progress: Progress, name: str):
    """The ECM of the project's elastomer experiment fitted in this run, else Table 5.2."""
    from sysid.elastomer import PARAMS
    from sysid.models import ECM

    for other in project.experiments.values():
        if other.kind == "elastomer" and other.name in earlier:
            progress(f"  {name}: ECM from experiment {other.name!r}")
            fit = earlier[other.name].models["ecm"]
            return ECM(**{k: fit[k].value for k in PARAMS}), \
                f"elastomer experiment {other.name!r}"
    return ECM(), "Table 5.2"


def graybox(project: Project, item, progress: Progress, earlier: dict) -> ExperimentResult:
    """Gray-box two-mass output-error fit (sysid.graybox, Section 5.2.3, eq. 5.5, Table 5.7).

    Starting values: the experiment's ``start``, then ``[drive.params]``, then the CAD values
    of Table 5.4 for the inertias; F_vd, F_vs from the project's friction_steps experiment
    (its coulomb_viscous model) or Table 5.6; the held ECM from the project's elastomer
    experiment or Table 5.2. Options ``relative_bounds`` (0.2) and
    ``outputs`` (list; default theta_m, omega_m and theta_l when logged).
    """
    from sysid.fit_records import GrayboxStart
    from sysid.graybox import GrayboxFit
    from sysid.models import DriveModel

    exp = item.experiment
    cad = DriveModel.cad()
    start = {"J_m": cad.J_m, "J_g": cad.J_g, "J_l": cad.J_l}
    start.update({k: v for k, v in project.drive.params.items() if k in start})
    fric, fric_src = _friction_start(project, earlier)
    start.update(fric)
    start.update({k: v for k, v in exp.options.get("start", {}).items()})
    ecm, ecm_src = _ecm_of(project, earlier, progress, exp.name)
    base = DriveModel(N=project.drive.gear_ratio, ecm=ecm)
    outputs = exp.options.get("outputs")
    progress(f"  {exp.name}: gray-box fit on {len(item.logs)} record(s)")
    fit = GrayboxFit(start=start, drive=base,
                     relative_bounds=float(exp.options.get("relative_bounds", 0.2)),
                     outputs=None if outputs is None else list(outputs)).fit(list(item.logs))
    validation = fit.validate(item.validation)
    result = fit.to_result()
    vtxt = ", ".join(f"{v.file}: {v.fit_percent_mean:.2f} %" for v in validation)
    reason = (f"{result.selected.reason}; validation fit (mean over outputs) "
              f"{vtxt or 'no validation data'}")
    return dataclasses.replace(
        result, selected=dataclasses.replace(result.selected, reason=reason),
        validation=validation, sample_time_s=item.logs[0].sample_time,
        start=GrayboxStart(values=start, friction_from=fric_src, ecm_from=ecm_src))


def _frf_signal(exp, log, key: str, default: str) -> str:
    """The canonical signal named by ``key`` (input, output, excitation); the log must hold it."""
    name = str(exp.options.get(key, default))
    if not log.has(name):
        what = {"input": "the controller's command", "output": "the feedback it reads",
                "excitation": "the injected excitation"}[key]
        raise ProjectError(f"{log.source}: [{experiment_table(exp.name)}].{key} = {name!r} "
                           f"({what}) is not in the log (it has {', '.join(log.signals)}); log "
                           f"it and map its column with columns = {{ {name} = \"<column>\" }}")
    return name


def _drive_seen_response(project: Project, earlier: dict, *, input_name: str, T: float):
    """(response(params, ω), start, units) of the drive model as the speed PI sees it: the
    design's speed plant (:func:`design.drive.plant.speed_plant`, duty or torque actuation by
    the logged command), ZOH with the backward-difference speed and the compute delay of
    [design.speed] (:func:`design.drive.loops.speed_loops` without the PI); the inertias and a
    common scale of the ECM's springs and dampers are fitted."""
    from design.drive.plant import PlantOptions, drive_block_matrices
    from design.drive.responses import ss_freqresp
    from design.drive.sampled import zoh_with_speed_estimate_matrices
    from design.drive.specs import SpeedSpec
    from jointlab.design_model import drive_model_for_design
    from sysid.identified import IdentifiedArtifact
    from sysid.models import ECM

    spec = SpeedSpec.from_table(project.design.get("speed", {}))
    if abs(spec.sample_time_s - T) > 1e-6 * T:
        raise ProjectError(f"the frequency-response log is sampled every {T:g} s but the speed "
                           f"loop runs every {spec.sample_time_s:g} s ([design.speed]."
                           f"sample_time_s); log at the loop's rate")
    base, _ = drive_model_for_design(
        project, IdentifiedArtifact(experiments=dict(earlier)) if earlier else None)
    options = PlantOptions(actuation="duty" if input_name == "u" else "torque")
    ecm0 = base.ecm

    def response(p, w):
        ecm = ECM(**{k: getattr(ecm0, k) * p["ecm_scale_frf"]
                     for k in ("k1", "k2", "k3", "d1", "d2")})
        m = dataclasses.replace(base, J_m=p["J_m_frf"], J_l=p["J_l_frf"], ecm=ecm)
        # speed_plant -> zoh_with_speed_estimate -> freqresp on the matrices: the same numbers
        # without three StateSpace objects per call (the fit makes ~800 calls)
        A, B, C, D = drive_block_matrices(m, options=options, outputs=("omega_m",))
        H = zoh_with_speed_estimate_matrices(A, B, C, D, T)
        return ss_freqresp(*H, w, dt=T) * np.exp(-1j * w * T * spec.delay_samples)

    start = {"J_m_frf": base.J_m, "J_l_frf": base.J_l, "ecm_scale_frf": 1.0}
    units = {"J_m_frf": "kg*m^2", "J_l_frf": "kg*m^2", "ecm_scale_frf": "1"}
    return response, start, units


def frequency_response(project: Project, item, progress: Progress, earlier: dict
                       ) -> ExperimentResult:
    """The plant as the controller sees it from a log with an excitation (sysid.frequency):
    Ĝ with its std per line, the resonances, the nonlinear distortion, and the parametric
    cross-check of the project's drive model (speed loop; docs/frequency_response.md)."""
    from sysid.errors import DataError
    from sysid.frequency.estimate import estimate_frf
    from sysid.frequency.parametric import fit_frf
    from sysid.frequency.resonances import find_resonances
    from sysid.identified import FrequencyResponseExperiment

    exp = item.experiment
    table = f"[{experiment_table(exp.name)}]"
    if len(item.logs) != 1:
        raise ProjectError(f"{table}: a frequency_response experiment takes one log, found "
                           f"{len(item.logs)}")
    log = item.logs[0]
    loop = exp.options.get("loop")
    inp = _frf_signal(exp, log, "input", "u")
    out = _frf_signal(exp, log, "output", "omega_m")
    exc = _frf_signal(exp, log, "excitation", "u_exc")
    if out == inp:
        raise ProjectError(f"{table}: output = input = {inp!r}; the output is the feedback the "
                           f"controller reads, the input its command")
    tp = int(exp.options.get("transient_periods", 1))
    T = log.uniform_sample_time(fit="the frequency-response estimate")
    period = exp.options.get("period_s")
    n_period = None
    if period is not None:
        n_period = int(round(float(period) / T))
        if n_period < 2 or abs(n_period * T - float(period)) > 1e-6 * float(period):
            raise ProjectError(f"{table}.period_s = {period:g} s is not a whole number of the "
                               f"log's {T:g} s samples; give the period the excitation was "
                               f"made with")
    try:
        est = estimate_frf(log[inp], log[out], log[exc], sample_time=T, transient_periods=tp,
                           period_samples=n_period)
    except DataError as err:
        raise DataError(f"{log.source}: {err} ({table})") from None
    frf = est.frf
    progress(f"  {exp.name}: {frf.method} {frf.estimate} FRF on {len(frf.omega_rad_s)} lines")
    if loop not in (None, "speed") or out != "omega_m" or inp not in ("u", "tau_m"):
        raise ProjectError(f"{table}: the parametric cross-check models the plant the speed PI "
                           f"sees (input u or tau_m, output omega_m); loop = {loop!r}, input = "
                           f"{inp!r}, output = {out!r} is not supported yet")
    response, start, units = _drive_seen_response(project, earlier, input_name=inp, T=T)
    check = fit_frf(frf, response, model="drive_seen", start=start, units=units)
    sel = Selection(model="drive_seen", reason="the project's drive model as the speed PI sees "
                    "it, fitted to the measured FRF (cross-check of the gray-box fit)")
    return FrequencyResponseExperiment(
        models={"drive_seen": check.fit}, selected=sel, loop=loop, closed_loop=exc != inp,
        input=inp, output=out, excitation=exc, frf=frf, resonances=find_resonances(frf),
        nonlinear=est.nonlinear, period_samples=est.period_samples, averages=est.averages,
        transient_periods=tp if est.period_samples is not None else 0,
        model_re=check.model_re, model_im=check.model_im, chi2_per_line=check.chi2_per_line,
        findings=check.findings)


#: kinds whose step starts from the results of other experiments of the project
USES_EARLIER = frozenset({"graybox", "frequency_response"})

STEPS: dict[str, Callable] = {"idim": idim, "friction_steps": friction_steps,
                              "gearbox_clamp": stiffness, "stiffness": stiffness,
                              "elastomer": elastomer, "graybox": graybox,
                              "frequency_response": frequency_response}
