"""The pipeline: identify → design → check → report, each step writing its JSON artifact.

Every step reads what it needs through validated loaders and writes atomically
(:mod:`jointlab.artifacts`); a failing step leaves no half-written artifact.
"""

from __future__ import annotations

import platform
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from jointlab.artifacts import read_json, write_json
from jointlab.project import Experiment, Project, load_project
from sysid.errors import ProjectError, WorkbenchError

Progress = Callable[[str], None]

REPO_ROOT = Path(__file__).resolve().parents[1]
DEFAULT_PROJECT = REPO_ROOT / "datasets" / "thesis_drive" / "project.toml"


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


def versions() -> dict[str, str]:
    """jointlab and dependency versions for the reproducibility footer."""
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for dist in ("jointlab", "numpy", "scipy", "pandas", "control", "casadi", "matplotlib",
                 "jinja2", "pint", "click"):
        try:
            out[dist] = version(dist)
        except PackageNotFoundError:  # pragma: no cover
            out[dist] = "not installed"
    return out


def provenance(project: Project) -> dict:
    """Load every log of the project (validating it) and describe it for the report."""
    logs = []
    for exp in project.experiments.values():
        for role, paths in (("estimation", exp.files), ("validation", exp.validation)):
            for path in paths:
                entry = project.load(exp, path).provenance()
                entry.update(experiment=exp.name, role=role,
                             file=_rel(path, project.root))
                logs.append(entry)
    return {"project": _rel(project.path, Path.cwd()), "project_text":
            project.path.read_text(encoding="utf-8"), "logs": logs,
            "versions": versions(), "date": datetime.now(UTC).isoformat(timespec="seconds")}


def _rel(path: Path, root: Path) -> str:
    try:
        return str(path.relative_to(root))
    except ValueError:
        return str(path)


# ---------------------------------------------------------------------------------------------
# identify


def _identify_experiment(project: Project, exp: Experiment, progress: Progress) -> dict:
    from jointlab import identify_steps

    step = identify_steps.STEPS.get(exp.kind)
    if step is None:
        raise NotAvailable(f"experiment {exp.name!r}: fitting kind {exp.kind!r} is not "
                           "available in this version of jointlab")
    return step(project, exp, progress)


def identify(project: Project, *, out: Path, progress: Progress = _quiet) -> Path:
    """Fit every experiment; writes ``out/identified.json``."""
    progress(f"identify: {project.name} ({len(project.experiments)} experiments)")
    results = {}
    for exp in project.experiments.values():
        t0 = time.perf_counter()
        results[exp.name] = _identify_experiment(project, exp, progress)
        progress(f"  {exp.name} ({exp.kind}): {time.perf_counter() - t0:.1f} s")
    return write_json(out / "identified.json", results)


# ---------------------------------------------------------------------------------------------
# design, check, report, muscle


@dataclass(frozen=True)
class CheckStatus:
    passed: bool
    summary: str
    table: str = ""


def design(project: Project, *, out: Path, identified: str | Path | None = None,
           progress: Progress = _quiet) -> Path:
    from jointlab import design_steps

    ident = read_json(identified, what="identified file") if identified else None
    if ident is None and (out / "identified.json").is_file():
        ident = read_json(out / "identified.json", what="identified file")
    result = design_steps.design(project, identified=ident, progress=progress)
    return write_json(out / "design.json", result)


def check(project: Project, *, identified: str | Path | None = None,
          json_path: str | Path | None = None, junit: str | Path | None = None,
          progress: Progress = _quiet) -> CheckStatus:
    from jointlab import design_steps

    ident = read_json(identified, what="identified file") if identified else None
    return design_steps.check(project, identified=ident, json_path=json_path, junit=junit,
                              progress=progress)


def report(project: Project, *, out: Path, progress: Progress = _quiet) -> Path:
    from jointlab import report_steps

    return report_steps.render(project, out=out, progress=progress)


def muscle(muscle_file: str | Path | None, *, out: Path, progress: Progress = _quiet) -> Path:
    from design.muscle.analysis import run_muscle_analyses
    from design.muscle.config import default_muscle_config_path, load_muscle_config

    config = load_muscle_config(muscle_file or default_muscle_config_path())
    result = run_muscle_analyses(config, progress=progress)
    return write_json(out / "muscle.json", result.to_dict())


def run(project: Project, *, out: Path, progress: Progress = _quiet) -> CheckStatus:
    """The whole pipeline; the report is written even when a check fails."""
    t0 = time.perf_counter()
    identify(project, out=out, progress=progress)
    design(project, out=out, progress=progress)
    if project.muscle is not None:
        muscle(project.muscle, out=out, progress=progress)
    status = check(project, identified=out / "identified.json", json_path=out / "checks.json",
                   junit=out / "checks.xml", progress=progress)
    path = report(project, out=out, progress=progress)
    progress(f"done in {time.perf_counter() - t0:.1f} s: {path}")
    return status
