"""The pipeline: identify → design → check → report, each step writing its JSON artifact.

Every step reads what it needs through validated loaders and writes atomically
(:mod:`jointlab.artifacts`); a failing step leaves no half-written artifact.

The stage layer: the ``*_steps`` modules do the work, :mod:`jointlab.runner` wraps these
functions in transactions. May import: the stages (``*_steps``), :mod:`jointlab.project`,
:mod:`jointlab.identified`, :mod:`jointlab.artifacts`, :mod:`jointlab.status`, :mod:`sysid`;
never :mod:`jointlab.runner` or :mod:`jointlab.cli` (they sit above it).
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from jointlab.artifacts import read_json, write_json
from jointlab.paths import DEFAULT_PROJECT, REPO_ROOT  # noqa: F401 - REPO_ROOT re-exported
from jointlab.project import Experiment, Project, load_project
from jointlab.status import CheckStatus, Progress
from sysid.data import Log
from sysid.errors import ProjectError, WorkbenchError
from sysid.run_artifacts import LogProvenance, ProvenanceArtifact
from sysid.versions import versions


class NotAvailable(WorkbenchError):
    """A capability that lands with a later issue: said plainly, exit status 2."""


def _quiet(_: str) -> None:
    pass


def load(path: str | Path | None) -> Project:
    """The project at ``path``, or the bundled default project."""
    if path is None:
        if not DEFAULT_PROJECT.is_file():
            raise ProjectError(f"the default project {DEFAULT_PROJECT} is missing; give a "
                               "PROJECT file or run from a jointlab checkout")
        path = DEFAULT_PROJECT
    return load_project(path)


@dataclass(frozen=True)
class LoadedExperiment:
    """An experiment with its validated logs (plateau tables are read by their step)."""

    experiment: Experiment
    logs: tuple[Log, ...]
    validation: tuple[Log, ...]


def load_logs(project: Project) -> dict[str, LoadedExperiment]:
    """Load and validate every log of the project before anything is fitted."""
    loaded = {}
    for exp in project.experiments.values():
        if exp.options.get("format") == "plateaus":
            loaded[exp.name] = LoadedExperiment(exp, (), ())
            continue
        loaded[exp.name] = LoadedExperiment(
            exp, tuple(project.load(exp, p) for p in exp.files),
            tuple(project.load(exp, p) for p in exp.validation))
    return loaded


def provenance(project: Project, loaded: dict[str, LoadedExperiment]) -> ProvenanceArtifact:
    """Files, hashes, samples, units and loader warnings, for the report (provenance.json)."""
    logs = []
    for item in loaded.values():
        exp = item.experiment
        if not item.logs:  # a plateau table: name and hash it
            for path in exp.files:
                logs.append(LogProvenance(
                    experiment=exp.name, role="estimation", file=_rel(path, project.root),
                    kind=exp.kind, sha256=hashlib.sha256(path.read_bytes()).hexdigest(),
                    format="plateau table"))
        for role, group in (("estimation", item.logs), ("validation", item.validation)):
            for log in group:
                entry = log.provenance()
                entry.update(experiment=exp.name, role=role,
                             file=_rel(Path(log.source), project.root))
                logs.append(LogProvenance.from_dict(entry))
    return ProvenanceArtifact(project=str(project.path),
                              project_text=project.path.read_text(encoding="utf-8"),
                              logs=tuple(logs), versions=versions(),
                              date=datetime.now(UTC).isoformat(timespec="seconds"))


def _rel(path: Path, root: Path) -> str:
    try:
        return str(path.relative_to(root))
    except ValueError:
        return str(path)


# ---------------------------------------------------------------------------------------------
# identify


def identify(project: Project, *, out: Path, progress: Progress = _quiet,
             loaded: dict[str, LoadedExperiment] | None = None) -> Path:
    """Fit every experiment; writes ``out/identified.json`` (and ``out/provenance.json``).
    ``loaded``: the logs already loaded by :func:`load_logs` (``run`` validates them first)."""
    from jointlab import identify_steps
    from jointlab.identified import mark_plausibility, numerical_failures

    progress(f"identify: {project.name} ({len(project.experiments)} experiments)")
    loaded = load_logs(project) if loaded is None else loaded
    missing = [f"{item.experiment.name} ({item.experiment.kind})" for item in loaded.values()
               if item.experiment.kind not in identify_steps.STEPS]
    if missing:
        raise NotAvailable(f"fitting {', '.join(missing)} is not available in this version of "
                           "jointlab (it lands with the identification issue)")
    # Kinds that start from other experiments' results (the gray-box fit starts from the
    # friction and elastomer fits) run after them and are handed what was fitted so far.
    order = sorted(loaded, key=lambda n: loaded[n].experiment.kind in identify_steps.USES_EARLIER)
    results: dict = {}  # experiment name -> its typed result (sysid.identified)
    for name in order:
        item = loaded[name]
        t0 = time.perf_counter()
        with numerical_failures(f"the fit of experiment {name!r} ({item.experiment.kind})"):
            results[name] = mark_plausibility(name, identify_steps.STEPS[item.experiment.kind](
                project, item, progress, results), project.datasheet)
        progress(f"  {name} ({item.experiment.kind}): {time.perf_counter() - t0:.1f} s")
    from sysid.identified import IdentifiedArtifact

    write_json(out / "provenance.json", provenance(project, loaded).to_dict())
    artifact = IdentifiedArtifact(experiments={name: results[name] for name in loaded})
    return write_json(out / "identified.json", artifact.to_dict())


# ---------------------------------------------------------------------------------------------
# design, check, report, muscle


def design(project: Project, *, out: Path, identified: str | Path | None = None,
           progress: Progress = _quiet, named: str | Path | None = None) -> Path:
    """design.json from the project and ``identified`` (default: ``out/identified.json`` if
    there); ``named``: the path design.json records for it, when ``identified`` is a staging
    copy (``jointlab run`` writes into a temporary folder that becomes ``--out``)."""
    from jointlab import design_steps

    if identified is None and (out / "identified.json").is_file():
        identified = out / "identified.json"
    ident = _read_identified(identified, project)
    with numerical_failures("the design of the loops"):
        result = design_steps.design(project, identified=ident, progress=progress,
                                     identified_from=_identified_from(identified, named))
    return write_json(out / "design.json", result)


def check(project: Project, *, identified: str | Path | None = None,
          json_path: str | Path | None = None, junit: str | Path | None = None,
          design: str | Path | None = None, progress: Progress = _quiet,
          robust=None, named: str | Path | None = None) -> CheckStatus:
    """Check the specs; with ``design`` (a design.json made on the same model, specs and gains,
    as in :func:`run`) its evaluations are reused instead of recomputed: same result.
    ``robust`` (:class:`jointlab.robust_steps.RobustOptions`) gates on the uncertainty;
    ``named`` as for :func:`design`."""
    from jointlab import design_steps

    ident = _read_identified(identified, project)
    des = read_json(design, what="design file") if design else None
    with numerical_failures("the check of the loops"):
        return design_steps.check(project, identified=ident, design=des, json_path=json_path,
                                  junit=junit, progress=progress, robust=robust,
                                  identified_from=_identified_from(identified, named))


def _identified_from(identified: str | Path | None, named: str | Path | None) -> str | None:
    """How design.json/checks.json name the identified.json read: ``named`` when given (the
    place a staged copy ends up), else its own path; None when none was read."""
    if not identified:
        return None
    return str(named if named is not None else identified)


def numerical_failures(what: str):
    from jointlab.identified import numerical_failures as guard

    return guard(what)


def _read_identified(path: str | Path | None, project: Project):
    """A validated identified.json (never silently dropped for the thesis values), or None."""
    from jointlab.identified import validate_identified

    if path is None:
        return None
    return validate_identified(read_json(path, what="identified file"), project,
                               source=str(path))


def report(project: Project, *, out: Path, progress: Progress = _quiet, drawn=()) -> Path:
    from jointlab import report_steps

    return report_steps.render(project, out=out, progress=progress, drawn=drawn)
