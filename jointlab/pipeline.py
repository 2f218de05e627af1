"""The pipeline: identify → design → check → report, each step writing its JSON artifact.

Every step reads what it needs through validated loaders and writes atomically
(:mod:`jointlab.artifacts`); a failing step leaves no half-written artifact.
"""

from __future__ import annotations

import hashlib
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from jointlab.artifacts import read_json, write_json
from jointlab.project import Experiment, Project, load_project
from sysid.data import Log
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


def provenance(project: Project, loaded: dict[str, LoadedExperiment]) -> dict:
    """Files, hashes, samples, units and loader warnings, for the report."""
    logs = []
    for item in loaded.values():
        exp = item.experiment
        if not item.logs:  # a plateau table: name and hash it
            for path in exp.files:
                logs.append({"experiment": exp.name, "role": "estimation",
                             "file": _rel(path, project.root), "kind": exp.kind,
                             "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
                             "format": "plateau table", "warnings": []})
        for role, group in (("estimation", item.logs), ("validation", item.validation)):
            for log in group:
                entry = log.provenance()
                entry.update(experiment=exp.name, role=role,
                             file=_rel(Path(log.source), project.root))
                logs.append(entry)
    return {"project": str(project.path), "project_text": project.path.read_text(
        encoding="utf-8"), "logs": logs, "versions": versions(),
        "date": datetime.now(UTC).isoformat(timespec="seconds")}


def _rel(path: Path, root: Path) -> str:
    try:
        return str(path.relative_to(root))
    except ValueError:
        return str(path)


# ---------------------------------------------------------------------------------------------
# identify


def identify(project: Project, *, out: Path, progress: Progress = _quiet) -> Path:
    """Fit every experiment; writes ``out/identified.json`` (and ``out/provenance.json``)."""
    from jointlab import identify_steps

    progress(f"identify: {project.name} ({len(project.experiments)} experiments)")
    loaded = load_logs(project)
    missing = [f"{item.experiment.name} ({item.experiment.kind})" for item in loaded.values()
               if item.experiment.kind not in identify_steps.STEPS]
    if missing:
        raise NotAvailable(f"fitting {', '.join(missing)} is not available in this version of "
                           "jointlab (it lands with the identification issue)")
    # Kinds that start from other experiments' results (the gray-box fit starts from the
    # friction and elastomer fits) run after them and are handed what was fitted so far.
    order = sorted(loaded, key=lambda n: loaded[n].experiment.kind in identify_steps.USES_EARLIER)
    results: dict[str, dict] = {}
    for name in order:
        item = loaded[name]
        t0 = time.perf_counter()
        results[name] = identify_steps.STEPS[item.experiment.kind](project, item, progress,
                                                                   results)
        progress(f"  {name} ({item.experiment.kind}): {time.perf_counter() - t0:.1f} s")
    write_json(out / "provenance.json", provenance(project, loaded))
    return write_json(out / "identified.json", {name: results[name] for name in loaded})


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
          design: str | Path | None = None, progress: Progress = _quiet) -> CheckStatus:
    """Check the specs; with ``design`` (a design.json made on the same model, specs and gains,
    as in :func:`run`) its evaluations are reused instead of recomputed: same result."""
    from jointlab import design_steps

    ident = read_json(identified, what="identified file") if identified else None
    des = read_json(design, what="design file") if design else None
    return design_steps.check(project, identified=ident, design=des, json_path=json_path,
                              junit=junit, progress=progress)


def report(project: Project, *, out: Path, progress: Progress = _quiet) -> Path:
    from jointlab import report_steps

    return report_steps.render(project, out=out, progress=progress)


def muscle(muscle_file: str | Path | None, *, out: Path, progress: Progress = _quiet) -> Path:
    """Virtual muscles (Chapters 2–3) and bio-inspired control (Chapters 3–5): muscle.json."""
    from design.bio.analysis import run_bio_analyses
    from design.muscle.analysis import run_muscle_analyses
    from design.muscle.config import default_muscle_config_path, load_muscle_config
    from jointlab.cache import cached
    from sysid.results import plain

    path = Path(muscle_file or default_muscle_config_path())
    config = load_muscle_config(path)  # validated even when the result is cached
    # content-keyed (muscle file bytes, code version): jointlab/cache.py
    result = cached("muscle", path.read_bytes(),
                    lambda: plain(run_muscle_analyses(config, progress=progress).to_dict()))
    bio = cached("bio", b"", lambda: plain(run_bio_analyses(progress=progress).to_dict()))
    clash = sorted(set(result) & set(bio))
    if clash:  # pragma: no cover - a programming error, not a user's
        raise RuntimeError(f"muscle.json keys produced twice: {clash}")
    result.update(bio)
    return write_json(out / "muscle.json", result)


def _stderr_progress(message: str) -> None:
    import sys

    print(f"  {message}", file=sys.stderr, flush=True)


def run(project: Project, *, out: Path, progress: Progress = _quiet) -> CheckStatus:
    """The whole pipeline; the report is written even when a check fails."""
    t0 = time.perf_counter()
    # The muscle branch does not depend on the drive's identification: on a second core it runs
    # beside identify → design (the machine this is built for has two).
    pending = None
    if project.muscle is not None:
        from concurrent.futures import ProcessPoolExecutor

        pool = ProcessPoolExecutor(max_workers=1)
        pending = pool.submit(muscle, project.muscle, out=out, progress=_stderr_progress)
    try:
        identify(project, out=out, progress=progress)
        design(project, out=out, progress=progress)
    finally:
        if pending is not None:
            pool.shutdown(wait=True, cancel_futures=True)
    if pending is not None:
        pending.result()  # re-raises a muscle-branch error here
    status = check(project, identified=out / "identified.json", json_path=out / "checks.json",
                   junit=out / "checks.xml", design=out / "design.json", progress=progress)
    path = report(project, out=out, progress=progress)
    progress(f"done in {time.perf_counter() - t0:.1f} s: {path}")
    return status
