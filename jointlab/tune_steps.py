"""``jointlab tune``: a loop's gains (and, with ``--filters``, notches at the measured
resonances) optimised on the project's model, the measured FRFs of that loop with their
uncertainty discs and, with ``--robust``, the robust gate's Monte Carlo draws; verified with
``check``'s own verdicts before anything is written (docs/tuning.md, docs/interface.md).

The NLP is :func:`design.drive.tune.tune_speed` (``tune_torque``; the position PD's
derivative-free search :func:`design.drive.tune_position.tune_position`); this module maps the
project and identified.json onto it, verifies the result with
:func:`jointlab.design_steps.check` on the project with the tuned gains (model and measured
rows), and writes ``tuned.toml`` and ``tune.json`` into ``--out`` together
(:class:`jointlab.transaction.OutputTransaction`).

May import :mod:`design.drive`, :mod:`jointlab.artifacts`, :mod:`jointlab.design_model`,
:mod:`jointlab.design_steps`, :mod:`jointlab.measured_steps`, :mod:`jointlab.robust_steps`,
:mod:`jointlab.transaction`, :mod:`sysid` and the standard library.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from design.drive.filters import FirmwareFilter, notch
from design.drive.loops import design_speed
from design.drive.measured import CONFIDENCE, _kappa
from design.drive.plant import PDGains, PIGains
from design.drive.specs import PositionSpec, SpeedSpec, TorqueSpec
from design.drive.tune import (
    OBJECTIVES,
    MeasuredLines,
    TuneResult,
    objective_of,
    tune_speed,
    tune_torque,
)
from design.drive.tune_artifact import TuneArtifact, TuneCurves, tune_curves
from design.drive.tune_position import POSITION_OBJECTIVES, tune_position
from jointlab import measured_steps
from jointlab.artifacts import write_json, write_text
from jointlab.design_model import drive_model_for_design
from jointlab.design_steps import check, loop_specs
from sysid.errors import DataError, ProjectError
from sysid.firmware import Cascade

__all__ = ["ARTIFACTS", "OBJECTIVES", "OBJECTIVE_UNITS", "TuneOutcome", "tune", "tuned_toml",
           "notches_for", "worst_case_gate", "robust_draws"]

#: what ``jointlab tune`` writes into ``--out``
ARTIFACTS = ("tuned.toml", "tune.json")
#: the loops ``tune`` tunes
LOOPS = ("speed", "torque", "position")
#: the unit of each objective's value in tune.json
OBJECTIVE_UNITS = {"integral_gain": "1/s (the PI's i)", "stiffness": "N·m/rad (the PD's k_p)",
                   "bandwidth": "rad/s", "iae": "s"}
#: each loop's default objective (the PI loops': MIGO's integral gain; the PD's: its k_p)
DEFAULT_OBJECTIVE = {"speed": "integral_gain", "torque": "integral_gain",
                     "position": "stiffness"}
#: a notch's depth at a measured resonance: its prominence, within these bounds (dB)
NOTCH_DEPTH_DB = (6.0, 30.0)


@dataclass(frozen=True)
class TuneOutcome:
    """What ``tune`` found: the tuner's ``result``, the ``filters`` of the tuned loop (the
    project's and any placed), the check rows of the loop before and after (as dicts), the
    rows of other loops that the tuned gains make fail (empty when tune succeeds) and the
    ``table`` printed."""

    loop: str
    project_gains: PIGains | PDGains | None
    result: TuneResult
    filters: tuple[FirmwareFilter, ...]
    before: tuple[dict[str, Any], ...]
    after: tuple[dict[str, Any], ...]
    table: str
    active: tuple[str, ...] = ()
    #: what the report's "Tuning" section draws (design.drive.tune_artifact; speed loop only)
    curves: TuneCurves | None = None
    #: the objective at the project's gains (its firmware gains, else the start)
    objective_before: float | None = None


def _objective(project, loop: str) -> str:
    obj = project.design.get(loop, {}).get("tune", {}).get("objective", DEFAULT_OBJECTIVE[loop])
    allowed = POSITION_OBJECTIVES if loop == "position" else OBJECTIVES
    if obj not in allowed:
        raise ProjectError(f"{project.path.name}: [design.{loop}.tune] objective = {obj!r} is "
                           f"not one of the {loop} loop's {', '.join(repr(o) for o in allowed)}")
    return obj


def check_options(loop: str, *, robust: bool) -> None:
    """The options ``tune`` takes for ``loop``, before any work: ``--robust`` gates the speed
    and torque rows only (check --worst-case has no position row to gate)."""
    if loop == "position" and robust:
        raise ProjectError("jointlab tune --loop position --robust: check --worst-case gates "
                           "no position row (its robust search covers the speed and torque "
                           "loops); drop --robust")


def _gains_table(loop: str, gains: PIGains | PDGains) -> dict[str, float]:
    """``[design.<loop>].gains`` of ``gains`` (k, i of a PI; k_p, d_p of the PD)."""
    return ({"k_p": gains.k_p, "d_p": gains.d_p} if isinstance(gains, PDGains)
            else {"k": gains.k, "i": gains.i})


def _project_gains(project, loop: str) -> PIGains | PDGains | None:
    g = project.gains(loop)
    if not g:
        return None
    if loop == "position":
        return PDGains(float(g["k_p"]), float(g["d_p"])) if {"k_p", "d_p"} <= set(g) else None
    return PIGains(g["k"], g["i"])


def _with_loop(project, loop: str, gains: PIGains | PDGains,
               filters: tuple[FirmwareFilter, ...]):
    """The project with ``loop``'s gains (and filters) replaced: what ``check`` then sees."""
    table = dict(project.design.get(loop, {}))
    table["gains"] = _gains_table(loop, gains)
    if filters:
        table["filters"] = [_filter_entry(f) for f in filters]
    return dataclasses.replace(project, design={**project.design, loop: table})


def _filter_entry(f: FirmwareFilter) -> dict[str, Any]:
    d: dict[str, Any] = {"type": f.type, "f_hz": f.f_hz}
    if f.type == "notch":
        d.update(depth_db=f.depth_db, width_hz=f.width_hz)
    else:
        d["order"] = f.order
    return d


def _measured_lines(identified, loop: str) -> list[MeasuredLines]:
    """The measured FRFs of ``loop`` in identified.json as tuner scenarios (discs at the
    measured check's confidence)."""
    if identified is None:
        return []
    kappa = _kappa(CONFIDENCE)
    out = []
    for name, e in identified.of_kind(measured_steps.MEASURED_KIND).items():
        if getattr(e, "loop", None) == loop:
            frf = e.frf
            out.append(MeasuredLines(name=name, omega=frf.omega, G=frf.G,
                                     radius=kappa * np.asarray(frf.std, float)))
    return out


def notches_for(identified, loop: str, spec: SpeedSpec) -> tuple[FirmwareFilter, ...]:
    """One notch per resonance (a peak of |Ĝ|) of the measured FRFs of ``loop``: at its
    frequency, its prominence deep (within :data:`NOTCH_DEPTH_DB`), as wide as twice its
    half-power band ``2ζf`` (at least 10 % of f) so that it still covers the peak when the
    resonance moves a little."""
    out: list[FirmwareFilter] = []
    nyq = 0.5 / spec.sample_time_s
    for name, e in (identified.of_kind(measured_steps.MEASURED_KIND).items()
                    if identified is not None else ()):
        if getattr(e, "loop", None) != loop:
            continue
        for r in e.resonances:
            f = r.omega_rad_s / (2 * math.pi)
            if r.kind != "resonance" or not 0 < f < 0.9 * nyq:
                continue
            depth = min(max(r.prominence_db or NOTCH_DEPTH_DB[0], NOTCH_DEPTH_DB[0]),
                        NOTCH_DEPTH_DB[1])
            width = min(max(4 * r.damping * f, 0.1 * f), 0.5 * f)
            try:
                out.append(notch(round(f, 2), depth_db=round(depth, 1),
                                 width_hz=round(width, 1), sample_time_s=spec.sample_time_s))
            except DataError as exc:
                raise DataError(f"tune --filters: the resonance of experiment {name!r} at "
                                f"{f:.4g} Hz: {exc}") from None
    return tuple(out)


def _rows(status_rows, loop: str) -> tuple[dict[str, Any], ...]:
    return tuple({"name": r.name, "experiment": r.experiment, "required": r.required,
                  "achieved": r.achieved, "passed": r.passed, "unit": r.unit}
                 for r in status_rows if r.loop == loop)


def _check_rows(project, identified, robust=None) -> list:
    """The rows ``check`` evaluates for ``project`` (model and measured; with ``robust``
    (:class:`jointlab.robust_steps.RobustOptions`) gated as ``check --worst-case`` does)."""
    import json
    import tempfile

    from design.drive.artifacts import ChecksArtifact

    with tempfile.TemporaryDirectory(prefix="jointlab-tune-") as tmp:
        path = Path(tmp) / "checks.json"
        check(project, identified=identified, json_path=path, robust=robust)
        return list(ChecksArtifact.from_dict(json.loads(path.read_text())).checks)


def _fmt_gains(g: dict | PIGains | PDGains | None) -> str:
    if g is None:
        return "(designed)"
    if not isinstance(g, dict):
        g = _gains_table("position" if isinstance(g, PDGains) else "speed", g)
    return ", ".join(f"{k} = {v:.6g}" for k, v in g.items())


def _loop_setup(project, model, loop: str, spec_t):
    """(speed spec, torque spec, speed gains, torque gains) of the project with ``loop``'s
    spec replaced by ``spec_t`` (its filters placed): the gains check evaluates (firmware,
    else designed)."""
    from jointlab.design_steps import _check_gains

    sspec, tspec, _ = loop_specs(project)
    if loop == "speed":
        sspec = spec_t
    elif loop == "torque":
        tspec = spec_t
    sp, tq = _check_gains(model, sspec, tspec, project.gains("speed"), project.gains("torque"))
    return sspec, tspec, sp, tq


def worst_case_gate(project, identified, loop: str, *, speed_spec: SpeedSpec,
                    torque_spec: TorqueSpec, speed: PIGains, torque: PIGains):
    """The robust gate of ``check --worst-case`` (docs/robust.md) on ``loop``'s rows, as the
    tuner's ``gate``: a function of the loop's gains returning the names of the rows whose
    worst value over the ±3σ box fails and the drives (the box points) where each is worst.
    The box, its worst-value search and the row bounds are ``jointlab.robust_steps``'s."""
    from design.drive.artifacts import CheckRow
    from design.drive.loops import evaluate_speed, evaluate_torque
    from design.drive.robust import linearised, worstcase
    from design.drive.robust.loops import LoopSetup
    from design.drive.robust.uncertainty import uncertain_model
    from jointlab.robust_steps import BOX_SIGMA, _bound_passes, _row_key, _wc_bound

    model, sources = drive_model_for_design(project, identified)
    um = uncertain_model(model, sources, identified)
    setup0 = LoopSetup(speed=speed, torque=torque, speed_spec=speed_spec,
                       torque_spec=torque_spec)
    box = worstcase.make_box(um, BOX_SIGMA, linearised.delta_method(um, setup0).sensitivity)

    def gate(gains: PIGains):
        setup = dataclasses.replace(setup0, **{loop: gains})
        result = (evaluate_speed(model, gains, spec=speed_spec, with_report=False)
                  if loop == "speed" else
                  evaluate_torque(model, speed, gains, spec=torque_spec,
                                  speed_spec=speed_spec, with_report=False))
        rows = [CheckRow.of(loop, c, "tuned") for c in result.specs]
        keys: list[tuple[str, str]] = [("speed.plant_dc_gain", "min")]
        for r in rows:
            k = _row_key(r)
            kinds = (("min", "max") if r.kind == "range" else
                     ("min",) if r.kind in ("min", "equal") else ("max",))
            keys += [(k, kind) for kind in kinds if k is not None and (k, kind) not in keys]
        wc = worstcase.worst_values(um, setup, box, keys)
        ks = (worstcase.robust_stability_torque(um, setup, box) if loop == "torque"
              else None)
        failed, worst = [], []
        for r in rows:
            k = _row_key(r)
            if k is None:
                continue
            bound, _ = _wc_bound(r, wc, ks, setup)
            if _bound_passes(r, bound, 0.95):
                continue
            failed.append(f"{r.name} (worst case)")
            for kind in ("min", "max"):
                v = wc.get(f"{k}|{kind}")
                if v is not None and (kind == "min") == (r.kind != "max"):
                    row = box.theta0.copy()
                    row[list(box.index)] = [v.at[n] for n in box.names]
                    worst.append(row)
        models = tuple(um.models(np.array(worst))) if worst else ()
        return tuple(failed), models

    return gate


def tune(project, *, loop: str, identified, filters: bool = False, robust=None,
         progress=lambda _: None) -> TuneOutcome:
    """Tune ``loop`` of ``project`` on its model, the measured FRFs in ``identified`` (an
    :class:`sysid.identified.IdentifiedArtifact` or None) and, with ``robust`` (a list of
    drive models: the faces of the gate's box), on those and on the worst-case drives the
    gate of ``check --worst-case`` finds; the result passes every row of ``check`` for the
    loop, else a one-line :class:`sysid.errors.DataError` names the binding one."""
    if loop not in LOOPS:
        raise ProjectError(f"jointlab tune --loop {loop}: not yet supported; tune tunes the "
                           f"{', '.join(LOOPS)} loops")
    if project.drive.model == "rigid":
        raise ProjectError(f"{project.path.name}: jointlab tune tunes the cascade of an elastic "
                           "drive; a rigid axis (model = \"rigid\") has none")
    check_options(loop, robust=bool(robust))
    objective = _objective(project, loop)
    model, _ = drive_model_for_design(project, identified)
    sspec, tspec, pspec = loop_specs(project)
    spec = {"speed": sspec, "torque": tspec, "position": pspec}[loop]
    placed: tuple[FirmwareFilter, ...] = ()
    if filters:
        if identified is None:
            raise DataError("tune --filters: no identified.json, so no measured FRF to place "
                            "notches at; run jointlab identify PROJECT (or pass --identified "
                            "FILE) first")
        placed = notches_for(identified, loop, spec)
        if not placed:
            raise DataError(f"tune --filters: no measured FRF of the {loop} loop in "
                            "identified.json shows a resonance; drop --filters or measure "
                            "the loop (a frequency_response experiment with loop = "
                            f"\"{loop}\")")
        progress("tune: notches at " + ", ".join(f.label for f in placed))
    spec_t = dataclasses.replace(spec, filters=spec.filters + placed)
    measured = _measured_lines(identified, loop)
    all_filters = spec_t.filters
    sspec_t, tspec_t, speed_gains, torque_gains = _loop_setup(project, model, loop, spec_t)
    if loop == "position":
        return _tune_position(project, identified, model, objective, spec, spec_t,
                              sspec_t, tspec_t, speed_gains, torque_gains, progress)

    def verify(gains: PIGains) -> tuple[str, ...]:
        p = _with_loop(project, loop, gains, all_filters)
        verdicts = measured_steps.measured_verdicts(p, model, identified, speed_spec=sspec_t,
                                                    torque_spec=tspec_t)
        rows = measured_steps.measured_rows(verdicts, speed_spec=sspec_t, torque_spec=tspec_t)
        return tuple(f"{r.name} of {r.experiment!r}" for r in rows
                     if not r.passed and r.loop == loop)

    gate = None
    if robust:
        progress("tune: the robust gate (check --worst-case's box) on every candidate result")
        gate = worst_case_gate(project, identified, loop, speed_spec=sspec_t,
                               torque_spec=tspec_t, speed=speed_gains, torque=torque_gains)
    ms = spec.modulus_margin_max if spec.modulus_margin_max is not None else 2.0
    progress(f"tune: {loop} loop, objective {objective}, max|S| <= {ms:g} on the model"
             + (f" and {len(measured)} measured FRF(s)" if measured else "")
             + (f" and {len(robust)} drives of the box" if robust else ""))
    t0 = time.process_time()
    common = dict(ms_max=ms, measured=measured, scenarios=tuple(robust or ()),
                  verify=verify if measured else None, objective=objective, gate=gate)
    if loop == "speed":
        result = tune_speed(model, spec=spec_t, start=design_speed(model, spec=spec_t),
                            bisections=6, **common)
    else:
        result = tune_torque(model, speed_gains, spec=spec_t, speed_spec=sspec_t,
                             bisections=6, **common)
    progress(f"tune: solved in {time.process_time() - t0:.1f} s CPU "
             f"({result.iterations} IPOPT iterations"
             + (f", {result.gate_rounds} rounds of the robust gate, "
                f"{result.verdict_scenarios} worst-case drives" if gate else "") + ")")
    # the verdict of check itself, on the project with the tuned gains
    check_gate = None
    if robust:
        from jointlab.robust_steps import RobustOptions

        check_gate = RobustOptions(confidence=None, worst_case=True, samples=200, seed=0,
                                   scheduler=None)
        progress("tune: verifying with check --worst-case")
    before, after = _verified(project, identified, loop, result.gains, all_filters,
                              robust=check_gate)
    pg = _project_gains(project, loop)
    before_value = (result.objective_start if pg is None else objective_of(
        objective, model, pg, spec=spec, speed=None if loop == "speed" else speed_gains,
        speed_spec=sspec))
    table = _table(project, loop, result, before, after, before_value)
    # the report's curves are the speed loop's (tune_curves builds check's speed loops)
    curves = None if loop != "speed" else tune_curves(
        model, spec_before=spec, spec_after=spec_t, before=pg or result.start,
        after=result.gains, measured=measured, scenarios=tuple(robust or ()),
        modulus_margin_max=ms)
    return TuneOutcome(loop=loop, project_gains=pg, result=result, filters=all_filters,
                       before=_rows(before, loop), after=_rows(after, loop), table=table,
                       active=_active(after, loop), objective_before=before_value,
                       curves=curves)


def _verified(project, identified, loop: str, gains, filters, robust=None):
    """check's rows of ``project`` before and with ``loop``'s ``gains``/``filters``; a one-line
    DataError when a row of the loop, or one that passed before, fails after."""
    before = _check_rows(project, identified, robust=robust)
    after = _check_rows(_with_loop(project, loop, gains, filters), identified, robust=robust)
    failing = [r for r in after if not r.passed and (
        r.loop == loop or any(b.loop == r.loop and b.name == r.name and b.experiment ==
                              r.experiment and b.passed for b in before))]
    if failing:
        names = ", ".join(f"{r.loop}.{r.name}" + (f" of {r.experiment!r}" if r.experiment
                                                   else "") for r in failing)
        raise DataError(f"tune: the tuned {loop} gains ({_fmt_gains(gains)}) fail "
                        f"check on {names}; no gains reported (relax that spec)")
    return before, after


def _tune_position(project, identified, model, objective, spec: PositionSpec,
                   spec_t: PositionSpec, sspec, tspec, speed_gains, torque_gains,
                   progress) -> TuneOutcome:
    """``tune --loop position``: the PD by :func:`design.drive.tune_position.tune_position`
    on check's position verdicts (the inner loops as check evaluates them), verified by check
    itself on the project with the tuned gains."""
    pg = _project_gains(project, "position")
    # without gains: the firmware's defaults (Section 5.4.1), what jointlab export writes
    start = pg or PDGains(Cascade().k_p, Cascade().d_p)
    progress(f"tune: position loop, objective {objective}, on check's position verdicts "
             "(continuous poles, the sampled cascade's monodromy, the ranges)")
    result = tune_position(model, speed_gains, torque_gains, spec=spec_t, speed_spec=sspec,
                           torque_spec=tspec, objective=objective, start=start)
    progress(f"tune: solved in {result.solve_time_s:.1f} s CPU ({result.iterations} "
             f"verdicts; {result.status})")
    before, after = _verified(project, identified, "position", result.gains, spec_t.filters)
    before_value = result.objective_start
    table = _table(project, "position", result, before, after, before_value)
    return TuneOutcome(loop="position", project_gains=pg, result=result,
                       filters=spec_t.filters, before=_rows(before, "position"),
                       after=_rows(after, "position"), table=table,
                       active=_active(after, "position"), objective_before=before_value)


def _active(rows, loop: str) -> tuple[str, ...]:
    """The loop's check rows at their bound after tuning (within 1 %, or 0.5° / 0.1 dB)."""
    out = []
    for r in rows:
        if r.loop != loop or not isinstance(r.achieved, float) or not isinstance(
                r.required, float) or not math.isfinite(r.achieved) or r.required == 0:
            continue
        tol = {"deg": 0.5, "dB": 0.1}.get(r.unit, 0.01 * abs(r.required))
        if abs(r.achieved - r.required) <= tol:
            where = f" of {r.experiment!r}" if r.experiment else ""
            out.append(f"{r.name}{where} = {r.achieved:.4g} (bound {r.required:g})")
    return tuple(out)


def _table(project, loop, result: TuneResult, before, after, objective_before: float) -> str:
    def val(rows, name, exp=None):
        r = next((r for r in rows if r.loop == loop and r.name == name
                  and r.experiment == exp), None)
        if r is None or not isinstance(r.achieved, float):
            return "-"
        return f"{r.achieved:.4g}" + ("" if r.passed else " FAIL")

    head = f"{'':<34} {'project':>22} {'tuned':>22}"
    lines = [head, "-" * len(head)]
    pg = _project_gains(project, loop) or result.start
    obj = result.objective
    # the gain that is the objective itself (i of a PI under MIGO, k_p under stiffness)
    own = {"integral_gain": "i", "stiffness": "k_p"}.get(obj)
    ga, gb = _gains_table(loop, pg), _gains_table(loop, result.gains)
    rows = [(k + (" (objective)" if k == own else ""), f"{ga[k]:.6g}", f"{gb[k]:.6g}")
            for k in ga]
    if own is None:
        rows.append((f"{obj} (objective, {OBJECTIVE_UNITS[obj]})", f"{objective_before:.6g}",
                     f"{result.objective_value:.6g}"))
    for name, a, b in rows:
        lines.append(f"{name:<34} {a:>22} {b:>22}")
    names = [(r.name, r.experiment) for r in after if r.loop == loop
             and isinstance(r.achieved, float)]
    for name, exp in names:
        label = name + (f" [{exp}]" if exp else "")
        lines.append(f"{label[:34]:<34} {val(before, name, exp):>22} {val(after, name, exp):>22}")
    return "\n".join(lines)


def tuned_toml(outcome: TuneOutcome) -> str:
    """The ``[design.<loop>]`` table to paste: the gains and the filters with their discrete
    coefficients ``b``, ``a`` (scipy.signal's order: z⁰, z⁻¹, …; a[0] = 1)."""
    g = outcome.result.gains
    lines = [f"# jointlab tune --loop {outcome.loop}: paste into [design.{outcome.loop}] of the "
             "project (docs/tuning.md)",
             f"[design.{outcome.loop}]",
             "gains = { " + ", ".join(f"{k} = {v!r}" for k, v in
                                      _gains_table(outcome.loop, g).items()) + " }"]
    if outcome.filters:
        lines.append("filters = [")
        for f in outcome.filters:
            kv = ", ".join(f"{k} = {_toml(v)}" for k, v in _filter_entry(f).items())
            lines.append(f"  {{ {kv}, b = {_toml(list(f.b))}, a = {_toml(list(f.a))} }},")
        lines.append("]")
    return "\n".join(lines) + "\n"


def _toml(v: Any) -> str:
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    return repr(v)


def tune_json(outcome: TuneOutcome) -> dict[str, Any]:
    """tune.json: objective and constraints before and after, active constraints, solver
    status, iterations and time (docs/interface.md)."""
    r = outcome.result
    # no firmware gains: the designed ones are checked (the position loop: the search's start)
    pg = outcome.project_gains or r.start
    before = outcome.objective_before
    return {"artifact": TuneArtifact.ARTIFACT, "version": TuneArtifact.VERSION,
            "kind": "tune", "loop": outcome.loop, "objective": r.objective,
            "objective_before": r.objective_start if before is None else before,
            "objective_after": r.objective_value,
            "objective_unit": OBJECTIVE_UNITS[r.objective],
            "project_gains": _gains_table(outcome.loop, pg),
            "start": _gains_table(outcome.loop, r.start),
            "gains": _gains_table(outcome.loop, r.gains),
            "filters": [f.to_dict() for f in outcome.filters],
            # (the position loop has no max|S| spec: null)
            "modulus_margin_max": None if math.isnan(r.ms_max) else r.ms_max,
            "constraints_before": list(outcome.before), "constraints_after": list(outcome.after),
            "active": list(r.active) + list(outcome.active),
            "solver": {"name": "derivative-free" if outcome.loop == "position" else "ipopt",
                       "status": r.status, "iterations": r.iterations,
                       "rounds": r.rounds, "cpu_s": r.solve_time_s},
            "robust": None if not r.gate_rounds else {
                "gate": "worst_case", "gate_rounds": r.gate_rounds,
                "worst_case_drives": r.verdict_scenarios},
            "curves": None if outcome.curves is None else outcome.curves.to_dict()}


def robust_draws(project, identified, *, samples: int = 0, seed: int = 0,
                 progress=lambda _: None) -> list:
    """The drive models of the robust gate's uncertainty (docs/robust.md) the tuner takes as
    scenarios from the start: per uncertain parameter, the two faces of the worst-case box
    (±3σ of the fits, the bounds of the unidentifiable parameters; what ``check
    --worst-case`` searches) with the others nominal, and ``samples`` Monte Carlo draws (none
    by default: the worst-case drives the gate finds are added as the tuning goes,
    docs/tuning.md)."""
    from design.drive.robust.uncertainty import uncertain_model
    from jointlab.robust_steps import BOX_SIGMA

    if identified is None:
        raise ProjectError("tune --robust needs the identification's uncertainty: pass "
                           "--identified identified.json (jointlab identify writes it)")
    model, sources = drive_model_for_design(project, identified)
    um = uncertain_model(model, sources, identified)
    lo, hi = um.box(BOX_SIGMA)
    faces = []
    for j in range(len(lo)):
        for v in (lo[j], hi[j]):
            row = um.nominal_values.copy()
            row[j] = v
            faces.append(row)
    progress(f"tune: robust scenarios: {len(faces)} faces of the ±{BOX_SIGMA:g}σ box of "
             f"{len(lo)} parameters" + (f" and {samples} Monte Carlo draws (seed {seed})"
                                        if samples else ""))
    rows = [*faces, *(um.sample(samples, seed) if samples else ())]
    return um.models(np.array(rows)) if rows else []


def write(outcome: TuneOutcome, folder: Path) -> None:
    write_text(folder / "tuned.toml", tuned_toml(outcome))
    write_json(folder / "tune.json", tune_json(outcome))
