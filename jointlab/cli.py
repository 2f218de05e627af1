"""The ``jointlab`` command line (docs/interface.md, "Command line").

Exit status: 0 all good, 1 a spec check failed, 2 bad input or a failed solver — reported as one
``error: ...`` line on stderr with no traceback.

May import: every jointlab module (it is the top layer), :mod:`sysid.errors`; the work is
imported inside each command so that ``--help`` stays fast.
"""

from __future__ import annotations

import os
import sys
import time

# The pipeline parallelises by process (the muscle branch runs on the second core); BLAS threads
# on top of that only contend, and on the small matrices here they are slower than one thread.
# A user's own setting wins. This must run before numpy is first imported.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
from pathlib import Path

import click

from sysid.errors import WorkbenchError

#: when the command started (after the interpreter's start-up and click's import, ≈ 0.1 s):
#: the run's ``startup`` step is the imports and the project's loading before the run
STARTED = time.time()

EXIT_OK, EXIT_CHECK_FAILED, EXIT_BAD_INPUT = 0, 1, 2


class CheckFailed(Exception):
    """Raised by a verb whose spec checks failed (exit status 1); the message is printed."""


def _progress(message: str) -> None:
    """Progress lines on stderr (always short; a terminal sees them as the steps run)."""
    click.echo(f"  {message}", err=True)


def _out_dir(out: str | None, project) -> Path:
    return Path(out) if out else Path("out") / project.name


def _project(path: str | None):
    from jointlab import pipeline

    return pipeline.load(path)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="jointlab")
def cli() -> None:
    """jointlab: identification and control design for elastic joint drives.

    \b
    A typical session:
      jointlab run                      the bundled thesis drive, end to end
      jointlab run my_drive/project.toml
      jointlab check my_drive/project.toml --junit checks.xml
    """


@cli.command()
@click.argument("project", required=False, type=click.Path(dir_okay=False))
@click.option("--out", type=click.Path(file_okay=False), help="Output folder "
              "[default: out/<project name>].")
def run(project: str | None, out: str | None) -> None:
    """Identify → design → check → report, on the default project when PROJECT is omitted."""
    import gc

    from jointlab import head_start

    # No collections while the modules are imported: they make ~3·10^5 objects and almost no
    # garbage, and the collector's passes over them cost ≈ 0.4 s of CPU (docs/benchmarks.md).
    # Afterwards everything imported goes to the permanent generation (gc.freeze) and the
    # collector runs as usual; forked workers turn it on for themselves (jointlab.workers).
    gc.disable()
    # the muscle analyses start now, before the drive's modules are imported (checked later)
    head = head_start.begin(project, t0=STARTED)
    with head.workers:
        from jointlab import runner

        proj = _project(project)
        runner.preload(muscle=proj.muscle is not None)
        gc.freeze()
        gc.enable()
        status = runner.run(proj, out=_out_dir(out, proj), progress=_progress, started=STARTED,
                            head=head)
    if not status.passed:
        raise CheckFailed(status.summary)
    click.echo(status.summary)


@cli.command()
@click.argument("project", type=click.Path(dir_okay=False))
@click.option("--out", type=click.Path(file_okay=False), help="Output folder.")
def identify(project: str, out: str | None) -> None:
    """Fit every experiment of PROJECT; writes OUT/identified.json."""
    from jointlab import runner

    proj = _project(project)
    path = runner.identify(proj, out=_out_dir(out, proj), progress=_progress)
    click.echo(f"wrote {path}")


@cli.command()
@click.argument("project", type=click.Path(dir_okay=False))
@click.option("--identified", type=click.Path(dir_okay=False),
              help="identified.json to design on [default: thesis parameters or OUT's].")
@click.option("--out", type=click.Path(file_okay=False), help="Output folder.")
def design(project: str, identified: str | None, out: str | None) -> None:
    """Design the speed, torque and position loops; writes OUT/design.json."""
    from jointlab import runner

    proj = _project(project)
    path = runner.design(proj, out=_out_dir(out, proj), identified=identified,
                         progress=_progress)
    click.echo(f"wrote {path}")


@cli.command()
@click.argument("project", type=click.Path(dir_okay=False))
@click.option("--identified", type=click.Path(dir_okay=False), help="identified.json to use.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Write the checks "
              "as JSON here.")
@click.option("--junit", type=click.Path(dir_okay=False), help="Write JUnit XML here.")
@click.option("--confidence", type=click.FloatRange(0.5, 1.0, min_open=True, max_open=True),
              help="Gate each spec on its one-sided bound at this confidence, from a Monte "
                   "Carlo of the identified uncertainty (docs/robust.md).")
@click.option("--worst-case", is_flag=True, help="Gate each spec on its worst value over the "
              "parameter box (±3σ of the fits, bounds of the unidentifiable parameters).")
@click.option("--samples", type=click.IntRange(min=10), help="Monte Carlo draws [2000].")
@click.option("--seed", type=click.IntRange(min=0), help="Monte Carlo seed [0].")
@click.option("--scheduler", help="Dask scheduler address tcp://HOST:PORT [a LocalCluster].")
@click.option("--firmware", type=click.Path(file_okay=False), help="Also check that the "
              "`jointlab export` in this folder is the verified project (docs/firmware.md).")
def check(project: str, identified: str | None, json_path: str | None, junit: str | None,
          confidence: float | None, worst_case: bool, samples: int | None, seed: int | None,
          scheduler: str | None, firmware: str | None) -> None:
    """Check the firmware gains written in PROJECT against every spec (exit 1 on a failure)."""
    from jointlab import runner
    from jointlab.robust_steps import RobustOptions

    if confidence is None and not worst_case and (samples, seed, scheduler) != (None,) * 3:
        raise click.UsageError("--samples, --seed and --scheduler need --confidence or "
                               "--worst-case")
    robust = RobustOptions(confidence=confidence, worst_case=worst_case,
                           samples=2000 if samples is None else samples,
                           seed=0 if seed is None else seed, scheduler=scheduler)
    proj = _project(project)
    earlier = _out_dir(None, proj) / "identified.json"  # of an earlier identify/run (docs/ci.md)
    if identified is None and earlier.is_file():
        identified = str(earlier)
    if robust.active and identified is None:
        identified = runner.identified_for(proj, _out_dir(None, proj), progress=_progress)
    fw = None
    if firmware is not None:   # first: a mismatch is reported even when a spec fails
        from jointlab.export_steps import check_firmware

        fw = check_firmware(proj, identified_path=identified, folder=Path(firmware))
    status = runner.check(proj, identified=identified, json_path=json_path, junit=junit,
                          progress=_progress, robust=robust if robust.active else None)
    click.echo(status.table)
    if fw is not None:
        click.echo(fw.summary)
    failed = [s.summary for s in (fw, status) if s is not None and not s.passed]
    if failed:
        raise CheckFailed("; ".join(failed))


@cli.command()
@click.argument("project", type=click.Path(dir_okay=False))
@click.option("--out", type=click.Path(file_okay=False), required=True,
              help="Folder for jointlab_ctrl.h, jointlab_ctrl.c and export.json.")
@click.option("--numeric", type=click.Choice(["float32", "q31", "q15"]), default="float32",
              show_default=True, help="Numeric type of the states and signals.")
@click.option("--identified", type=click.Path(dir_okay=False),
              help="identified.json of the model [default: out/<name>/identified.json if any].")
def export(project: str, out: str, numeric: str, identified: str | None) -> None:
    """Write the verified cascade of PROJECT as C99 firmware code (docs/firmware.md)."""
    from jointlab import runner

    proj = _project(project)
    earlier = _out_dir(None, proj) / "identified.json"
    if identified is None and earlier.is_file():
        identified = str(earlier)
    art = runner.export(proj, out=Path(out), numeric=numeric, identified=identified,
                        progress=_progress)
    click.echo(f"wrote {Path(out) / 'jointlab_ctrl.h'}, jointlab_ctrl.c, export.json "
               f"({art.numeric}, {art.digest}; check: {art.checks_verdict})")


@cli.command()
@click.argument("project", type=click.Path(dir_okay=False))
@click.option("--loop", type=click.Choice(["speed", "torque", "position"]), required=True,
              help="The loop to tune (the speed or torque PI, the position PD).")
@click.option("--identified", type=click.Path(dir_okay=False),
              help="identified.json (the model and the measured FRFs) [default: "
                   "OUT/identified.json, else out/<name>/identified.json, if any].")
@click.option("--robust", is_flag=True, help="Also on the identified uncertainty: the "
              "drives of the ±3σ box, and the result passes check --worst-case.")
@click.option("--filters", "place_filters", is_flag=True, help="Place a notch at every "
              "resonance of the loop's measured FRFs.")
@click.option("--out", type=click.Path(file_okay=False), required=True,
              help="Folder for tuned.toml and tune.json.")
def tune(project: str, loop: str, identified: str | None, robust: bool, place_filters: bool,
         out: str) -> None:
    """Tune a loop's gains on the model, the measured FRFs and their uncertainty
    (docs/tuning.md); the result passes check, else exit 2 naming the binding spec."""
    from jointlab import runner

    proj = _project(project)
    if identified is None:
        # the run this tune goes into (--out) first, then the project's default run folder:
        # never a stale run's identification when --out holds the one the user means
        for earlier in (Path(out) / "identified.json", _out_dir(None, proj) / "identified.json"):
            if earlier.is_file():
                identified = str(earlier)
                break
    if identified is None:
        _progress(f"tune: no identified.json in {out} or {_out_dir(None, proj)}: the model "
                  "of the project's datasheet, no measured FRF (run jointlab identify PROJECT "
                  "or pass --identified FILE to tune on the identified drive)")
    else:
        _progress(f"tune: the drive identified in {identified}")
    outcome = runner.tune(proj, out=Path(out), loop=loop, identified=identified, robust=robust,
                          filters=place_filters, progress=_progress)
    click.echo(outcome.table)
    click.echo(f"wrote {Path(out) / 'tuned.toml'} and tune.json")


@cli.command()
@click.argument("project", type=click.Path(dir_okay=False))
@click.option("--out", type=click.Path(file_okay=False), help="Folder with the JSON artifacts.")
def report(project: str, out: str | None) -> None:
    """Re-render OUT/report.html from the JSON artifacts in OUT."""
    from jointlab import runner

    proj = _project(project)
    path = runner.report(proj, out=_out_dir(out, proj), progress=_progress)
    click.echo(f"wrote {path}")


@cli.command()
@click.argument("muscle_file", required=False, type=click.Path(dir_okay=False))
@click.option("--out", type=click.Path(file_okay=False), default=None,
              help="Output folder [default: out/muscle].")
def muscle(muscle_file: str | None, out: str | None) -> None:
    """Muscle analyses and the four-muscle NLP; writes OUT/muscle.json."""
    from jointlab import runner

    path = runner.muscle(muscle_file, out=Path(out) if out else Path("out") / "muscle",
                           progress=_progress)
    click.echo(f"wrote {path}")


@cli.command()
@click.option("--signal", "signal_name", type=click.Choice(["multisine", "chirp", "prbs"]),
              default="multisine", show_default=True, help="The excitation signal.")
@click.option("--band", required=True, metavar="F_LO:F_HI", help="Frequency band in Hz.")
@click.option("--sample-time", type=float, required=True, help="Sample time of the loop (s).")
@click.option("--period-s", type=float, required=True, help="Period (s); a PRBS rounds it up "
              "to its sequence length.")
@click.option("--periods", type=int, default=10, show_default=True, help="Periods written.")
@click.option("--amplitude", type=float, required=True, help="Peak value, in the unit of the "
              "signal it is added to.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed (random phases, "
              "the PRBS start).")
@click.option("--lines", default="all", show_default=True, metavar="N|all|odd|odd:N",
              help="Multisine lines: N log-spaced, every grid line, every odd one, N odd.")
@click.option("--phases", type=click.Choice(["schroeder", "low_crest", "random"]),
              default="schroeder", show_default=True, help="Multisine phases.")
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="FILE.csv to write "
              "(t, excitation); FILE.json beside it.")
def excite(signal_name: str, band: str, sample_time: float, period_s: float, periods: int,
           amplitude: float, seed: int, lines: str, phases: str, out: str) -> None:
    """Write an excitation for the firmware to add to a controller output (or a reference)."""
    from jointlab.excite_steps import make_excitation, write_excitation

    exc = make_excitation(signal_name=signal_name, band=band, sample_time=sample_time,
                          period_s=period_s, periods=periods, amplitude=amplitude, seed=seed,
                          lines=lines, phases=phases)
    csv_path, json_path = write_excitation(exc, out)
    i = exc.info
    click.echo(f"wrote {csv_path} and {json_path}: {i.signal}, {len(i.lines)} lines, period "
               f"{i.period_s:g} s x {i.periods}, crest factor {i.crest_factor:.3f}")


@cli.group()
def datasets() -> None:
    """The bundled synthetic data sets."""


@datasets.command("generate")
@click.option("--out", type=click.Path(file_okay=False), default=None,
              help="Folder to write into [default: the bundled datasets/thesis_drive; "
              "with --fleet: fleet-N-S].")
@click.option("--fleet", "fleet_n", type=click.IntRange(min=4), default=None,
              help="Write a synthetic fleet of N drives with planted faults (docs/fleet.md).")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Seed of the synthetic fleet.")
def datasets_generate(out: str | None, fleet_n: int | None, seed: int) -> None:
    """Regenerate the bundled synthetic logs from the drive twin, deterministically."""
    from jointlab import synthetic
    from jointlab.paths import check_output_dir

    if out:
        check_output_dir(Path(out))
    if fleet_n is not None:
        from jointlab.synthetic_fleet import generate_fleet

        folder = Path(out) if out else Path(f"fleet-{fleet_n}-{seed}")
        written = generate_fleet(folder, n=fleet_n, seed=seed, progress=_progress)
        click.echo(f"wrote {len(written)} files to {folder} (fleet file {folder / 'fleet.toml'})")
        return
    written = synthetic.generate(Path(out) if out else None, progress=_progress)
    click.echo(f"wrote {len(written)} files to {written[0].parent if written else out}")


@cli.command()
@click.argument("fleet_file", type=click.Path(dir_okay=False))
@click.option("--out", type=click.Path(file_okay=False), help="Output folder "
              "[default: out/<fleet name>].")
@click.option("--scheduler", metavar="tcp://HOST:PORT", default=None,
              help="A running dask.distributed scheduler [default: a local cluster].")
def fleet(fleet_file: str, out: str | None, scheduler: str | None) -> None:
    """Identify and check every drive of FLEET_FILE on Dask; exit 1 if a drive is not accepted."""
    from jointlab.fleet.run import run_fleet

    result = run_fleet(fleet_file, out=Path(out) if out else None, scheduler=scheduler,
                       progress=_progress)
    if not result.passed:
        raise CheckFailed(f"fleet {result.fleet.name}: {result.summary} "
                          f"(see {result.out / 'fleet.html'})")
    click.echo(result.summary)


def main(argv: list[str] | None = None) -> int:
    """Console entry point: maps errors to exit codes and one ``error:`` line."""
    from jointlab.signals import Interrupted, handle_signals, interrupted_message

    try:
        with handle_signals():
            cli.main(args=argv, prog_name="jointlab", standalone_mode=False)
    except Interrupted as exc:
        click.echo(f"error: {interrupted_message(exc)}", err=True)
        return exc.exit_code
    except CheckFailed as exc:
        click.echo(f"error: check failed: {exc}", err=True)
        return EXIT_CHECK_FAILED
    except WorkbenchError as exc:
        click.echo(f"error: {exc}", err=True)
        return EXIT_BAD_INPUT
    except click.exceptions.Abort:
        click.echo("error: interrupted", err=True)
        return 128 + 2  # SIGINT, as the shell reports it
    except click.exceptions.ClickException as exc:
        click.echo(f"error: {exc.format_message()} (see jointlab --help)", err=True)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        click.echo("error: interrupted", err=True)
        return 128 + 2
    except Exception as exc:  # a bug: still one line, the traceback on request
        if os.environ.get("JOINTLAB_DEBUG"):
            raise
        click.echo(f"error: internal error ({type(exc).__name__}: {exc}); this is a bug in "
                   "jointlab — rerun with JOINTLAB_DEBUG=1 for the traceback and report it",
                   err=True)
        return EXIT_BAD_INPUT
    return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
