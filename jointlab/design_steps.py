"""Design and check steps: the loops of the project designed and verified (design.json,
checks.json, checks.xml). The analyses live in :mod:`design.drive.loops`,
:mod:`design.drive.impedance`; this module maps the project file and identified.json onto them
(docs/design.md, docs/ci.md).

May import: :mod:`design.bio.impedance`, :mod:`design.drive.artifacts`,
:mod:`design.drive.impedance`, :mod:`design.drive.loops`, :mod:`design.drive.plant`,
:mod:`design.drive.position`, :mod:`design.drive.robust.artifact`, :mod:`design.drive.specs`,
:mod:`jointlab`, :mod:`jointlab.artifacts`, :mod:`jointlab.measured_steps`,
:mod:`jointlab.design_model`, :mod:`jointlab.status`,
:mod:`sysid.errors`, :mod:`sysid.firmware`, :mod:`sysid.models`, :mod:`sysid.serial`,
:mod:`sysid.versions` and the standard library.
"""

from __future__ import annotations

import json
import time
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

from design.drive.artifacts import (
    CheckInputs,
    CheckRow,
    ChecksArtifact,
    DesignArtifact,
    LoopDesign,
    LoopSpecs,
)
from design.drive.impedance import impedance_analysis
from design.drive.loops import design_speed, design_torque, evaluate_speed, evaluate_torque
from design.drive.plant import DEFAULT_OPTIONS, PDGains, PIGains
from design.drive.position import evaluate_position
from design.drive.robust.artifact import RobustArtifact
from design.drive.specs import PositionSpec, SpeedSpec, TorqueSpec
from jointlab import measured_steps
from jointlab.artifacts import current_run_id, write_json, write_text
from jointlab.design_model import design_linearisation, drive_model_for_design
from jointlab.status import CheckStatus
from sysid.errors import ProjectError, WorkbenchError
from sysid.models import DriveModel
from sysid.run_artifacts import canonical_digest
from sysid.serial import plain
from sysid.versions import version_of


def _quiet(_: str) -> None:
    pass


def _specs(project):
    d = project.design
    return (SpeedSpec.from_table(d.get("speed", {})), TorqueSpec.from_table(d.get("torque", {})),
            PositionSpec.from_table(d.get("position", {})))


def _pi(gains: dict | None, default: PIGains) -> PIGains:
    if not gains:
        return default
    return PIGains(float(gains.get("k", default.k)), float(gains.get("i", default.i)))


def _pd(fw_p: dict | None) -> PDGains | None:
    return PDGains(float(fw_p.get("k_p", 10.0)), float(fw_p.get("d_p", 0.1))) if fw_p else None


def check_inputs(project, model: DriveModel) -> CheckInputs:
    """Everything the spec verdicts of ``check`` depend on: the drive model (after
    identification), the plant options, the three spec tables and the project's gains, plus
    the jointlab version (the algorithms). design.json stores it as ``check_inputs``; a check
    that is handed that design.json reuses its evaluations only when this matches exactly."""
    sspec, tspec, pspec = _specs(project)
    return CheckInputs(jointlab=version_of("jointlab"),
                       drive=json.loads(json.dumps(plain(model.to_dict()))),
                       plant_options=DEFAULT_OPTIONS,
                       specs=LoopSpecs(speed=sspec, torque=tspec, position=pspec),
                       gains=_firmware_gains(project))


def gain_sources(project) -> dict[str, str]:
    """Per loop, which gains ``check`` evaluates and where they come from (checks.json,
    design.json and every JUnit testcase state it)."""
    out = {}
    for loop in ("speed", "torque", "position"):
        gains = project.gains(loop)
        if gains:
            shown = ", ".join(f"{k} = {float(v)!r}" for k, v in gains.items())  # exact
            out[loop] = f"firmware: [design.{loop}].gains of {project.path.name} ({shown})"
        else:
            out[loop] = (f"designed: the project has no [design.{loop}].gains, so the gains "
                         "jointlab designs were checked")
    return out


def plausibility_rows(identified) -> list[CheckRow]:
    """One failing check row per experiment whose selected fit is marked ``plausible: false``
    (sign, conditioning: sysid.results.plausibility): the gate does not pass on it."""
    rows = []
    for name, entry in (identified.items() if identified is not None else ()):
        fit, model = entry.selected_fit, entry.selected.model
        if not fit.plausible or not entry.plausible:
            why = "; ".join(fit.plausibility or entry.plausibility) or "marked implausible"
            rows.append(CheckRow(loop="identification", name=f"{name}.plausible",
                                 required=True, achieved=False, passed=False, unit="",
                                 kind="plausible fit", source=f"identified:{name}",
                                 note=f"{name} ({model}): {why}"))
    return rows


def design(project, *, identified, progress=_quiet, identified_from: str | None = None
           ) -> DesignArtifact:
    """Design the speed and torque PI, check the PD ranges and the impedance; the firmware
    gains of the project (if any) are evaluated too. Returns design.json."""
    if project.drive.model == "rigid":  # no cascade: the rigid axis's loops
        from jointlab import rigid_steps

        return rigid_steps.design(project, identified=identified, progress=progress)
    t0 = time.perf_counter()
    model, sources = drive_model_for_design(project, identified)
    sspec, tspec, pspec = _specs(project)
    progress("design: speed loop (Section 5.3.1)")
    sp = design_speed(model, spec=sspec)
    speed = evaluate_speed(model, sp, spec=sspec)
    fw_s = project.gains("speed")
    speed_fw = (evaluate_speed(model, _pi(fw_s, sp), spec=sspec, source="firmware")
                if fw_s else None)
    # the outer loops are designed on the inner loop that the firmware runs, if it is given
    sp_used = _pi(fw_s, sp)
    progress("design: torque loop (Section 5.3.2)")
    tq = design_torque(model, sp_used, spec=tspec, speed_filters=sspec.filters)
    torque = evaluate_torque(model, sp_used, tq, spec=tspec, speed_spec=sspec)
    fw_t = project.gains("torque")
    torque_fw = (evaluate_torque(model, sp_used, _pi(fw_t, tq), spec=tspec, speed_spec=sspec,
                                 source="firmware") if fw_t else None)
    tq_used = _pi(fw_t, tq)
    progress("design: position loop and impedance (Sections 5.3.3, 5.3.4)")
    fw_p = project.gains("position")
    pd = _pd(fw_p)
    position = evaluate_position(model, sp_used, tq_used, spec=pspec, gains=pd,
                                 speed_spec=sspec, torque_spec=tspec,
                                 source="firmware" if pd else "designed")
    imp_t = project.design.get("impedance", {})
    imp = impedance_analysis(model, sp_used, tq_used, k_p_range=pspec.k_p_range,
                             d_p_range=pspec.d_p_range,
                             omega_min=float(imp_t.get("omega_min_rad_s", 0.1)),
                             omega_max=float(imp_t.get("omega_max_rad_s", 1e4)),
                             n_points=int(imp_t.get("n_points", 200)),
                             speed_filters=sspec.filters, torque_filters=tspec.filters,
                             position_filters=pspec.filters)
    measured = measured_steps.measured_verdicts(project, model, identified, speed_spec=sspec,
                                                torque_spec=tspec)
    comparison = None
    if sspec.filters or tspec.filters or pspec.filters:
        # the bio-inspired comparison closes the cascade without firmware filters: no numbers
        # rather than numbers of another loop
        progress("design: Fig. 5.14 comparison skipped: it does not model the loops' "
                 "firmware filters")
    elif model.model != "rigid":
        from design.bio.impedance import impedance_comparison
        from sysid.firmware import Cascade

        progress("design: bio-inspired against PD impedance (Fig. 5.14)")
        comparison = impedance_comparison(
            model, cascade=Cascade(k_omega=sp_used.k, i_omega=sp_used.i, k_tau=tq_used.k,
                                   i_tau=tq_used.i),
            k_p_range=tuple(pspec.k_p_range), d_p_range=tuple(pspec.d_p_range)).to_dict()
    out = DesignArtifact(
        project=project.name, drive=json.loads(json.dumps(plain(model.to_dict()))),
        parameter_sources=sources, identified=identified is not None,
        identified_from=identified_from, gain_sources=gain_sources(project),
        plant_options=DEFAULT_OPTIONS, speed=LoopDesign.of(speed, speed_fw),
        torque=LoopDesign.of(torque, torque_fw), position=position, impedance=imp,
        impedance_comparison=None if comparison is None else json.loads(json.dumps(comparison)),
        check_inputs=check_inputs(project, model),
        friction_linearisation=design_linearisation(model, sspec), measured=measured or None)
    progress(f"design: done in {time.perf_counter() - t0:.1f} s")
    return out


def _rows(loop: str, result, source: str) -> list[CheckRow]:
    return [CheckRow.of(loop, s, source) for s in result.specs]


def _reusable_rows(design_data: DesignArtifact | None, inputs: CheckInputs, fw: dict
                   ) -> list[CheckRow] | None:
    """The check rows from a design.json made on the same inputs, or None.

    design.json holds every evaluation ``check`` needs: the speed and torque loops with the
    firmware gains (``<loop>.firmware``) or, without firmware gains, with the designed ones
    (``<loop>``; the check designs the same gains from the same model and specs), and the
    position loop evaluated on the gains the check uses. Anything missing or different
    (another model, spec, gain or jointlab version) means None: recompute.
    """
    if not isinstance(design_data, DesignArtifact) or design_data.check_inputs != inputs:
        return None
    rows: list[CheckRow] = []
    for loop in ("speed", "torque"):
        entry = getattr(design_data, loop)
        result = entry.firmware if (entry is not None and fw[loop]) else entry
        if result is None or result.source != ("firmware" if fw[loop] else "designed"):
            return None
        rows += _rows(loop, result, result.source)
    pos = design_data.position
    pos_source = "firmware" if fw["position"] else "designed"
    if pos is None or pos.source != pos_source:
        return None
    return rows + _rows("position", pos, pos_source)


def _evaluate_rows(model, sspec, tspec, pspec, fw_s, fw_t, fw_p, progress) -> list[CheckRow]:
    rows: list[CheckRow] = []
    sp, tq = _check_gains(model, sspec, tspec, fw_s, fw_t)
    progress("check: speed loop")
    rows += _rows("speed", evaluate_speed(model, sp, spec=sspec, with_report=False),
                  "firmware" if fw_s else "designed")
    progress("check: torque loop")
    rows += _rows("torque", evaluate_torque(model, sp, tq, spec=tspec, speed_spec=sspec,
                                            with_report=False),
                  "firmware" if fw_t else "designed")
    progress("check: position loop")
    pd = _pd(fw_p)
    rows += _rows("position", evaluate_position(model, sp, tq, spec=pspec, gains=pd,
                                                speed_spec=sspec, torque_spec=tspec),
                  "firmware" if pd else "designed")
    return rows


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def model_line(sources: dict[str, str], identified_from: str | None) -> str:
    """One line saying which drive model was checked: identified (which file), project values
    or the thesis catalogue, and which parameters came from where."""
    groups: dict[str, list[str]] = {}
    for name, src in sources.items():
        kind = src.split(":", 1)[0].split(" ", 1)[0]
        groups.setdefault(kind, []).append(name)
    parts = []
    if "identified" in groups:
        exps = sorted({sources[n].split(":", 1)[1].split(" ", 1)[0]
                       for n in groups["identified"]})
        parts.append(f"identified from {identified_from or 'identified.json'} "
                     f"(experiments {', '.join(exps)}: {', '.join(groups['identified'])})")
    elif identified_from:
        parts.append(f"{identified_from} was read but identifies none of the model's "
                     "parameters")
    if "project" in groups:
        parts.append(f"project values for {', '.join(groups['project'])}")
    if "thesis" in groups:
        parts.append(f"thesis catalogue values for {', '.join(groups['thesis'])}")
    if "held" in groups:  # design_model.HELD_AT_START
        parts.append(f"start values, held as not identifiable, for {', '.join(groups['held'])}")
    rest = [n for k, ns in groups.items()
            if k not in ("identified", "project", "thesis", "held") for n in ns]
    if rest:
        parts.append(f"no value (0) for {', '.join(rest)}")
    if not identified_from:
        parts.insert(0, "not identified (no identified.json: pass --identified or run "
                        "jointlab identify first)")
    return "drive model checked: " + "; ".join(parts)


def check(project, *, identified, design=None, json_path=None, junit=None,
          progress=_quiet, identified_from: str | None = None,
          robust=None) -> CheckStatus:
    """Evaluate the project's gains (firmware, else the designed ones) against every spec;
    write checks.json / JUnit XML when asked. Fails when any spec fails.

    ``design`` is an optional design.json content: when it was made on the same identified
    model, plant options, specs and gains (its ``check_inputs``), its evaluations are reused
    instead of recomputed (``jointlab run``); the rows are identical either way.

    ``robust`` (:class:`jointlab.robust_steps.RobustOptions`) gates on the uncertainty of the
    identification instead (docs/robust.md); robust.json goes beside ``json_path``."""
    if project.drive.model == "rigid":
        if robust is not None and robust.active:
            raise ProjectError("--confidence and --worst-case gate the cascade loops; a rigid "
                               "axis (model = \"rigid\") is checked nominally: drop the flag")
        from jointlab import rigid_steps

        rows, sources = rigid_steps.check_rows(project, identified=identified,
                                               design_data=None if design is None else
                                               _design_artifact(design), progress=progress)
        rows = plausibility_rows(identified) + rows
        return _status(project, rows, model_line(sources, identified_from), json_path, junit,
                       sources=sources, identified_from=identified_from,
                       inputs_digest=canonical_digest({"parameter_sources": sources,
                                                       "gains": _firmware_gains(project)}))
    model, sources = drive_model_for_design(project, identified)
    sspec, tspec, pspec = _specs(project)
    fw_s, fw_t, fw_p = (project.gains(loop) for loop in ("speed", "torque", "position"))
    rows = None
    if design is not None:
        design = _design_artifact(design)
        rows = _reusable_rows(design, check_inputs(project, model),
                              {"speed": fw_s, "torque": fw_t, "position": fw_p})
        progress("check: reusing the evaluations of design.json" if rows is not None else
                 "check: design.json was made on other inputs; evaluating")
    if rows is None:
        rows = _evaluate_rows(model, sspec, tspec, pspec, fw_s, fw_t, fw_p, progress)
    rows = plausibility_rows(identified) + rows
    # the measured loops (docs/frequency_response.md): rows of their own, beside the model's
    measured = measured_steps.measured_rows(measured_steps.measured_verdicts(
        project, model, identified, speed_spec=sspec, torque_spec=tspec), speed_spec=sspec,
        torque_spec=tspec)
    robust_art = None
    if robust is not None and robust.active:
        from jointlab import robust_steps

        rows, robust_art = robust_steps.apply(
            rows, model=model, sources=sources, identified=identified,
            setup=robust_steps.setup_for(project, (sspec, tspec, pspec), _check_gains(
                model, sspec, tspec, fw_s, fw_t)), options=robust, progress=progress)
        measured = [robust_steps.unsampled(
            r, method="measured", why="the measured loop: its interval is the FRF's (not "
            "sampled over the identification's uncertainty)") for r in measured]
    return _status(project, rows + measured, model_line(sources, identified_from), json_path, junit,
                   sources=sources, identified_from=identified_from, robust_artifact=robust_art,
                   inputs_digest=canonical_digest(check_inputs(project, model)))


def _firmware_gains(project) -> dict[str, dict[str, float] | None]:
    """Per loop, the project's firmware gains as exact floats (None: designed)."""
    out = {}
    for loop in ("speed", "torque", "position"):
        g = project.gains(loop)
        out[loop] = {k: float(v) for k, v in g.items()} if g else None
    return out


def _design_artifact(design) -> DesignArtifact | None:
    """design.json content as its object; None (recompute) when it is not one this jointlab
    reads (another format version: the check then evaluates afresh)."""
    if isinstance(design, DesignArtifact):
        return design
    try:
        return DesignArtifact.from_dict(design)
    except WorkbenchError:   # another version or kind, or a value a record refuses
        return None


def _status(project, rows: list[CheckRow], model: str, json_path, junit, *,
            sources: dict[str, str], identified_from: str | None,
            robust_artifact: RobustArtifact | None = None,
            inputs_digest: str | None = None) -> CheckStatus:
    failed = [r for r in rows if not r.passed]
    gsrc = gain_sources(project)
    gains = _firmware_gains(project)
    data = ChecksArtifact(project=project.name, passed=not failed, n_failed=len(failed),
                          drive_model=model, identified_from=identified_from,
                          parameter_sources=sources, gain_sources=gsrc, checks=tuple(rows),
                          verified_gains=gains, inputs_digest=inputs_digest)
    if json_path:
        if robust_artifact is not None:
            write_json(Path(json_path).with_name("robust.json"), robust_artifact)
        write_json(Path(json_path), data)
    if junit:
        write_text(Path(junit), _junit(rows, gsrc, gains=gains, digest=inputs_digest))
    header = f"{'loop':<9} {'spec':<34} {'required':>18} {'achieved':>12} {'unit':<10} result"
    if robust_artifact is not None:
        header += f"  {'bound':>20} {'P(pass)':>7} method"
    lines = [model, header, "-" * len(header)]
    for r in rows:
        line = (f"{r.loop:<9} {r.name:<34} {_fmt(r.required):>18} "
                f"{_fmt(r.achieved):>12} {r.unit:<10} "
                f"{'PASS' if r.passed else 'FAIL':<6}")
        if robust_artifact is not None:
            pp = "-" if r.p_pass is None else f"{r.p_pass:.3f}"
            line += f" {_fmt(r.bound):>20} {pp:>7} {r.method}"
        lines.append(line.rstrip())
    if failed:
        names = ", ".join(f"{r.loop}.{r.name}" for r in failed)
        summary = f"{len(failed)} of {len(rows)} specs failed: {names} ({model})"
        summary += "".join(f"; {d}" for d in measured_steps.disagreements(rows))
    else:
        summary = f"all {len(rows)} specs passed"
    return CheckStatus(passed=not failed, summary=summary, table="\n".join(lines))


def checked_gains(project, model: DriveModel) -> tuple[PIGains, PIGains]:
    """The speed and torque PI gains ``check`` evaluates for ``project`` on ``model`` (the
    firmware's, else the designed ones): what ``jointlab export`` writes."""
    sspec, tspec, _ = _specs(project)
    return _check_gains(model, sspec, tspec, project.gains("speed"), project.gains("torque"))


def loop_specs(project) -> tuple[SpeedSpec, TorqueSpec, PositionSpec]:
    """The project's three loop spec tables (sample times, delays, limits) as checked."""
    return _specs(project)


def _check_gains(model, sspec, tspec, fw_s, fw_t) -> tuple[PIGains, PIGains]:
    """The speed and torque gains the check evaluates (firmware, else designed)."""
    sp = _pi(fw_s, PIGains(0, 0)) if fw_s else design_speed(model, spec=sspec)
    tq = _pi(fw_t, PIGains(0, 0)) if fw_t else design_torque(model, sp, spec=tspec,
                                                               speed_filters=sspec.filters)
    return sp, tq


def _junit(rows: list[CheckRow], sources: dict[str, str], *, gains: dict,
           digest: str | None) -> str:
    suite = ET.Element("testsuite", name="jointlab check", tests=str(len(rows)),
                       failures=str(sum(not r.passed for r in rows)), errors="0")
    # the exact gains checked (JSON floats round-trip) and the digest of the checked inputs
    props = ET.SubElement(suite, "properties")
    for loop, g in gains.items():
        ET.SubElement(props, "property", name=f"gains.{loop}", value=json.dumps(g))
    if digest is not None:
        ET.SubElement(props, "property", name="inputs_digest", value=digest)
    if current_run_id() is not None:  # the run's id, as in its JSON artifacts
        ET.SubElement(props, "property", name="run_id", value=current_run_id())
    for r in rows:
        case = ET.SubElement(suite, "testcase", classname=r.loop, name=r.name)
        # every testcase says which gains it tested: a reader of one case must not assume
        source = sources.get(r.loop, r.source)
        props = ET.SubElement(case, "properties")
        ET.SubElement(props, "property", name="gain_source", value=r.source)
        if r.experiment is not None:   # a measured check (docs/frequency_response.md)
            ET.SubElement(props, "property", name="experiment", value=r.experiment)
        if r.method is not None:   # the robust gate (docs/robust.md)
            for key in ("nominal", "bound", "p_pass", "method"):
                ET.SubElement(props, "property", name=key,
                              value=json.dumps(plain(getattr(r, key))))
        if not r.passed:
            f = ET.SubElement(case, "failure", message=(
                f"{r.loop}.{r.name}: required {_fmt(r.required)} ({r.kind}), "
                f"achieved {_fmt(r.achieved)} {r.unit} [{r.source}]"
                + (f" on experiment {r.experiment}" if r.experiment is not None else "")
                + (f", bound {_fmt(r.bound)} by {r.method}" if r.method is not None else "")))
            f.text = r.note or ""
        label = "gains" if r.loop in sources else "source"
        ET.SubElement(case, "system-out").text = f"{label}: {source}"
    return ET.tostring(suite, encoding="unicode", xml_declaration=True) + "\n"
