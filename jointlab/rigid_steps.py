"""Design and check of a rigid axis (``[drive] model = "rigid"``): the project and
identified.json mapped onto :mod:`design.drive.rigid` (docs/design_rigid.md).

Parameters, later sources winning: ``[drive.params]`` (``inertia``, or ``J_m`` + ``J_g`` +
``J_l``/N²; ``F_vd`` viscous, ``F_vs`` Coulomb), then the selected model of each identified
experiment: idim (``inertia``, ``F_vd``, ``F_vs``; the asymmetric model's two directions
averaged), graybox (``J_m``, ``J_g``, ``J_l``, ``F_vd``, ``F_vs``), friction_steps (``F_vd``/
``F_vs``, ``F_vl`` of the viscous model, averaged directions). The sample time is
``[design.speed].sample_time_s``, else that of the log the inertia was identified from.

May import: :mod:`design.drive.artifacts`, :mod:`design.drive.rigid`, :mod:`jointlab.stages`,
:mod:`sysid.errors` and the standard library.
"""

from __future__ import annotations

import math
import time
from typing import Any

from design.drive.artifacts import CheckRow, DesignArtifact, RigidCheckInputs
from design.drive.rigid import RigidAxis, RigidSpec, design_rigid
from jointlab.stages import INERTIA_KINDS, rigid_design_reason
from sysid.errors import ProjectError

DEFAULT_SAMPLE_TIME_S = 1e-3


def _quiet(_: str) -> None:
    pass


def _value(params: dict[str, float], name: str) -> float | None:
    """The selected fit's value ``name`` (None when the model has no such parameter or it was
    not estimated)."""
    v = params.get(name)
    return None if v is None or math.isnan(v) else float(v)


def _directional(params: dict, name: str) -> float | None:
    """``name`` or the mean of ``name_pos`` and ``name_neg`` (asymmetric friction models)."""
    v = _value(params, name)
    if v is not None:
        return v
    pos, neg = _value(params, f"{name}_pos"), _value(params, f"{name}_neg")
    return None if pos is None or neg is None else 0.5 * (pos + neg)


def _selected_params(identified, name: str) -> dict[str, float]:
    """The selected fit's values of experiment ``name`` ({} when it was not identified)."""
    if identified is None or name not in identified.experiments:
        return {}
    return identified[name].selected_fit.values


def rigid_axis(project, identified) -> tuple[RigidAxis, dict[str, str], float, str]:
    """The rigid axis, each parameter's source, the sample time and where it came from."""
    why_not = rigid_design_reason(project)
    if why_not:
        raise ProjectError(f"design: {why_not}")
    N = float(project.drive.gear_ratio)
    prm = project.drive.params
    values: dict[str, float] = {"viscous": 0.0, "coulomb": 0.0}
    sources = {"viscous": "none (no friction given: 0)", "coulomb": "none (no friction given: 0)"}
    if "inertia" in prm:
        values["inertia"], sources["inertia"] = float(prm["inertia"]), "project"
    elif "J_m" in prm:
        values["inertia"] = float(prm["J_m"]) + float(prm.get("J_g", 0.0)) + float(
            prm.get("J_l", 0.0)) / N**2
        sources["inertia"] = "project (J_m + J_g + J_l/N²)"
    for key, name in (("viscous", "F_vd"), ("coulomb", "F_vs")):
        if name in prm:
            values[key], sources[key] = float(prm[name]), "project"
    inertia_exp = None
    for exp in project.experiments.values():
        params = _selected_params(identified, exp.name)
        if not params:
            continue
        src = f"identified:{exp.name}"
        if exp.kind == "idim" and _value(params, "inertia") is not None:
            values["inertia"], sources["inertia"], inertia_exp = _value(
                params, "inertia"), src, exp.name
        elif exp.kind == "graybox" and _value(params, "J_m") is not None:
            values["inertia"] = sum(_value(params, k) or 0.0 for k in ("J_m", "J_g")) + (
                _value(params, "J_l") or 0.0) / N**2
            sources["inertia"], inertia_exp = f"{src} (J_m + J_g + J_l/N²)", exp.name
        viscous = _directional(params, "F_vd")
        if viscous is None and exp.kind == "friction_steps":
            viscous = _value(params, "F_vl")
        coulomb = _directional(params, "F_vs")
        if viscous is not None:
            values["viscous"], sources["viscous"] = max(viscous, 0.0), src
        if coulomb is not None:
            values["coulomb"], sources["coulomb"] = max(coulomb, 0.0), src
    if "inertia" not in values:
        kinds = ", ".join(INERTIA_KINDS)
        raise ProjectError("design: the rigid axis's inertia was not identified; run "
                           f"jointlab identify first (experiments of kind {kinds}) or give "
                           "inertia = … in [drive.params]")
    dt, dt_src = _sample_time(project, identified, inertia_exp)
    axis = RigidAxis(inertia=values["inertia"], viscous=values["viscous"],
                     coulomb=values["coulomb"], motion=project.drive.motion)
    return axis, sources, dt, dt_src


def _sample_time(project, identified, inertia_exp: str | None) -> tuple[float, str]:
    speed = project.design.get("speed", {})
    if "sample_time_s" in speed:
        return float(speed["sample_time_s"]), "[design.speed].sample_time_s"
    if inertia_exp is not None:
        dt = identified[inertia_exp].sample_time_s if identified else None
        if dt:
            return float(dt), f"the log of experiment {inertia_exp!r}"
        exp = project.experiments[inertia_exp]
        log = project.load(exp, exp.files[0])
        return float(log.sample_time), f"the log of experiment {inertia_exp!r}"
    return DEFAULT_SAMPLE_TIME_S, ("not given: 1 ms assumed; set [design.speed] "
                                   "sample_time_s")


def rigid_spec(project, dt: float) -> RigidSpec:
    speed = project.design.get("speed", {})
    kw: dict[str, Any] = {"sample_time_s": dt}
    if "phase_margin_deg" in speed:
        kw["speed_phase_margin_deg"] = float(speed["phase_margin_deg"])
    if "bandwidth_max_rad_s" in speed:
        kw["speed_crossover_max_rad_s"] = float(speed["bandwidth_max_rad_s"])
    return RigidSpec(**kw)


def _firmware(project) -> tuple[dict | None, float | None]:
    speed = project.gains("speed")
    pos = project.gains("position")
    if speed is not None and "k" not in speed:
        raise ProjectError("[design.speed].gains of a rigid axis needs k (and i, default 0)")
    if pos is not None:
        if "d_p" in pos or "k_p" not in pos:
            raise ProjectError("[design.position].gains of a rigid axis is a P on the speed "
                               "loop: give k_p (1/s) only")
        return speed, float(pos["k_p"])
    return speed, None


def inputs(project, axis: RigidAxis, spec: RigidSpec) -> RigidCheckInputs:
    speed, k_p = _firmware(project)
    return RigidCheckInputs(axis=axis, spec=spec, k_p=k_p, speed_gains=None if speed is None
                            else {k: float(v) for k, v in speed.items()})


def design(project, *, identified, progress=_quiet) -> DesignArtifact:
    """design.json of a rigid axis."""
    t0 = time.perf_counter()
    axis, sources, dt, dt_src = rigid_axis(project, identified)
    spec = rigid_spec(project, dt)
    speed, k_p = _firmware(project)
    progress(f"design: rigid axis J = {axis.inertia:.6g}, F_v = {axis.viscous:.6g}, "
             f"T = {dt:g} s ({dt_src})")
    result = design_rigid(axis, spec, speed_gains=speed, k_p=k_p)
    out = DesignArtifact(project=project.name, kind="rigid", drive=axis.to_dict(),
                         parameter_sources={**sources, "sample_time_s": dt_src},
                         identified=identified is not None, spec=spec,
                         rigid_speed=result.speed, rigid_position=result.position,
                         check_inputs=inputs(project, axis, spec))
    progress(f"design: done in {time.perf_counter() - t0:.1f} s")
    return out


def check_rows(project, *, identified, design_data: DesignArtifact | None = None,
               progress=_quiet) -> tuple[list[CheckRow], dict[str, str]]:
    """The check rows of the rigid loops (reusing design.json made on the same inputs)."""
    axis, sources, dt, dt_src = rigid_axis(project, identified)
    spec = rigid_spec(project, dt)
    data = design_data
    if not (isinstance(data, DesignArtifact) and data.kind == "rigid"
            and data.check_inputs == inputs(project, axis, spec)):
        progress("check: rigid speed and position loops")
        data = design(project, identified=identified)
    else:
        progress("check: reusing the evaluations of design.json")
    rows = [CheckRow.of(name, s, res.source) for name, res in data.loops.items()
            for s in res.specs]
    return rows, sources
