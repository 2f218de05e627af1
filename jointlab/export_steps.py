"""``jointlab export`` and ``jointlab check --firmware``: the verified cascade as firmware C
(docs/firmware.md).

:func:`firmware_spec` maps the project (its gains, or the designed ones the check evaluates;
its loop tables; the drive model the check uses) onto :class:`design.firmware_c.spec.
FirmwareSpec`; :func:`export` writes ``jointlab_ctrl.h``, ``jointlab_ctrl.c`` and
``export.json`` into a folder after compiling the code and comparing it with the Python
reference (when gcc is there); :func:`check_firmware` recomputes the digest from the project and
from the C constants of an export and names the first constant that differs.

May import :mod:`design`, :mod:`sysid`, :mod:`jointlab.artifacts`, :mod:`jointlab.design_model`,
:mod:`jointlab.design_steps`, :mod:`jointlab.identified`, :mod:`jointlab.status` and the
standard library.
"""

from __future__ import annotations

import hashlib
import re
import tempfile
from pathlib import Path

from design.drive.plant import DEFAULT_OPTIONS, PDGains
from design.firmware_c import ccode
from design.firmware_c.artifact import ExportArtifact
from design.firmware_c.scaling import Scaling
from design.firmware_c.spec import (
    FirmwareSpec,
    constants,
    digest,
    spec_for,
    spec_from_constants,
)
from jointlab.artifacts import read_json, write_json, write_text
from jointlab.design_model import design_linearisation, drive_model_for_design
from jointlab.design_steps import check, checked_gains, loop_specs
from jointlab.status import CheckStatus
from sysid.errors import ArtifactError, ProjectError
from sysid.files import read_bytes
from sysid.firmware import Cascade

__all__ = ["firmware_spec", "export", "check_firmware", "read_identified", "EXPORT_JSON",
           "ARTIFACTS", "header_constants"]

EXPORT_JSON = "export.json"
#: what an export writes into its folder
ARTIFACTS = (ccode.HEADER, ccode.SOURCE, EXPORT_JSON)


def _quiet(_: str) -> None:
    pass


def read_identified(path: str | Path | None, project):
    """A validated identified.json, or None (the model is then the project's and the
    thesis's values, as for ``check``)."""
    from jointlab.identified import validate_identified

    if path is None:
        return None
    return validate_identified(read_json(path, what="identified file"), project,
                               source=str(path))


def firmware_spec(project, identified, *, numeric: str) -> tuple[FirmwareSpec, str]:
    """The spec of the controllers ``check`` verifies for ``project`` and a note saying where
    each loop's gains came from."""
    if project.drive.model == "rigid":
        raise ProjectError(f"{project.path.name}: jointlab export writes the cascade of an "
                           "elastic drive; a rigid axis (model = \"rigid\") has none")
    model, _ = drive_model_for_design(project, identified)
    sspec, tspec, pspec = loop_specs(project)
    speed, torque = checked_gains(project, model)
    fw_p = project.gains("position")
    default = Cascade()
    pd = (PDGains(float(fw_p.get("k_p", default.k_p)), float(fw_p.get("d_p", default.d_p)))
          if fw_p else PDGains(default.k_p, default.d_p))
    notes = []
    for loop, given in (("speed", project.gains("speed")), ("torque", project.gains("torque"))):
        notes.append(f"{loop}: " + (f"the project's [design.{loop}].gains" if given
                                    else "designed (the project has no gains)"))
    notes.append("position: " + ("the project's [design.position].gains" if fw_p else
                                 f"k_p = {default.k_p:g}, d_p = {default.d_p:g} (Section "
                                 "5.4.1; the project has no [design.position].gains)"))
    lines = design_linearisation(model, sspec).lines()
    # the loops' firmware filters as the check verifies them: their sections, first first
    filters = {loop: tuple(sec for f in getattr(spec_, "filters", ()) for sec in f.sections)
               for loop, spec_ in (("speed", sspec), ("torque", tspec), ("position", pspec))}
    spec = spec_for(model, speed=speed, torque=torque, position=pd, speed_spec=sspec,
                    torque_spec=tspec, position_spec=pspec, friction_lines=lines,
                    numeric=numeric, tau_des_max=default.tau_des_max,
                    speed_output=DEFAULT_OPTIONS.actuation, filters=filters)
    spec.every("torque"), spec.every("position")   # whole multiples, or a clear error
    return spec, "; ".join(notes)


def _scaling(project, identified, spec: FirmwareSpec) -> Scaling | None:
    if spec.numeric == "float32":
        return None
    from design.firmware_c.scaling import scaling_for

    model, _ = drive_model_for_design(project, identified)
    return scaling_for(spec, model)


def export(project, *, identified_path: str | None, out: Path, numeric: str,
           progress=_quiet) -> ExportArtifact:
    """Write the export of ``project`` into ``out``; returns export.json's record."""
    identified = read_identified(identified_path, project)
    progress("export: the check the export is made under")
    status = check(project, identified=identified, progress=progress,
                   identified_from=identified_path)
    if not status.passed:
        progress(f"export: the check FAILED ({status.summary.split(' (drive')[0]}); the "
                 "header says so (JL_CHECKS_PASSED 0): fix the specs before flashing this")
    spec, note = firmware_spec(project, identified, numeric=numeric)
    scaling = _scaling(project, identified, spec)
    dig = digest(spec)
    verdict = ("PASS: " if status.passed else "FAIL: ") + status.summary.split(" (drive")[0]
    gen = ccode.generate(spec, digest=dig, verdict=verdict, passed=status.passed,
                         project=project.name, scaling=scaling)
    files = {ccode.HEADER: gen.header, ccode.SOURCE: gen.source}
    sil, sil_note = _software_in_the_loop(project, identified, spec, scaling, files, progress)
    art = ExportArtifact(project=project.name, digest=dig, numeric=numeric,
                         checks_passed=status.passed, checks_verdict=verdict, spec=spec,
                         scaling=scaling, gains_note=note,
                         files={name: "sha256:" + hashlib.sha256(text.encode()).hexdigest()
                                for name, text in files.items()},
                         sil=sil, sil_note=sil_note)
    out = Path(out)
    for name, text in files.items():
        write_text(out / name, text)
    write_json(out / EXPORT_JSON, art)
    return art


def _software_in_the_loop(project, identified, spec, scaling, files, progress):
    from design.firmware_c import closedloop, sil

    if not sil.gcc_available():
        return (), "gcc was not found: the export was not compiled (install gcc and re-export)"
    progress("export: compiling with gcc " + " ".join(sil.GCC_FLAGS))
    model, _ = drive_model_for_design(project, identified)
    sspec, tspec, pspec = loop_specs(project)
    with tempfile.TemporaryDirectory(prefix="jointlab-export-") as tmp:
        for name, text in files.items():
            (Path(tmp) / name).write_text(text, encoding="utf-8")
        lib = sil.compile_shared(Path(tmp), Path(tmp) / "libjointlab_ctrl.so")
        progress("export: the C steps against the Python reference and the verified loop")
        comparisons = closedloop.comparisons(lib, spec, scaling, model, speed_spec=sspec,
                                             torque_spec=tspec, position_spec=pspec,
                                             workdir=Path(tmp) / "checks_model")
    return comparisons, ""


_DEFINE = re.compile(r"^\s*#\s*define\s+(JL_[A-Z0-9_]+)\s+(\S.*?)\s*(?:/\*.*\*/)?\s*$")


def header_constants(path: Path) -> dict[str, str]:
    """``#define JL_* literal`` of a generated header (name -> literal text)."""
    raw = read_bytes(path, what="firmware header", limit=1 << 20, error=ArtifactError)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ArtifactError(f"{path} is not UTF-8 text; re-export it") from None
    out: dict[str, str] = {}
    for line in text.splitlines():
        m = _DEFINE.match(line)
        if m:
            out[m.group(1)] = m.group(2)
    return out


def _first_difference(a: str, b: str) -> str:
    for n, (x, y) in enumerate(zip(a.splitlines(), b.splitlines(), strict=False), start=1):
        if x != y:
            return f"line {n} is {x.strip()!r}, the generator writes {y.strip()!r}"
    return "its length differs from what the generator writes"


def check_firmware(project, *, identified_path: str | None, folder: Path) -> CheckStatus:
    """Compare the export in ``folder`` with the project: the spec its header's constants
    describe against the project's (the first differing constant is named), the digest the
    header states against both, and both files against what the generator writes for the
    project (an edit anywhere in the C is caught)."""
    folder = Path(folder)
    header = folder / ccode.HEADER
    if not folder.is_dir() or not header.is_file():
        raise ArtifactError(f"--firmware {folder}: no {ccode.HEADER} there; give the folder "
                            "`jointlab export PROJECT --out DIR` wrote")
    macros = header_constants(header)
    c_spec = spec_from_constants(macros, where=str(header))
    identified = read_identified(identified_path, project)
    p_spec, _ = firmware_spec(project, identified, numeric=c_spec.numeric)
    stated = macros.get("JL_DIGEST", "").strip('"')
    d_project, d_c = digest(p_spec), digest(c_spec)

    def fail(why: str) -> CheckStatus:
        return CheckStatus(passed=False, summary=f"firmware {folder} does not match the "
                           f"verified project {project.path.name}: {why}; re-export "
                           "(jointlab export)")

    if d_project != d_c:
        project_consts = {c.name: c.literal for c in constants(p_spec)}
        c_consts = {c.name: c.literal for c in constants(c_spec)}
        for name in list(project_consts) + [n for n in c_consts if n not in project_consts]:
            if project_consts.get(name) != c_consts.get(name):
                return fail(f"{name} is {macros.get(name, c_consts.get(name))} in "
                            f"{ccode.HEADER}, {project_consts.get(name, 'absent')} in the "
                            "project")
    if stated != d_project:
        return fail(f"the header states JL_DIGEST {stated or '(none)'}, the project's is "
                    f"{d_project}")
    verdict = macros.get("JL_CHECKS_VERDICT", '""')[1:-1].replace('\\"', '"')
    passed = macros.get("JL_CHECKS_PASSED") == "1"
    gen = ccode.generate(p_spec, digest=d_project, verdict=verdict, passed=passed,
                         project=project.name,
                         scaling=_scaling(project, identified, p_spec))
    for name, text in ((ccode.HEADER, gen.header), (ccode.SOURCE, gen.source)):
        path = folder / name
        if not path.is_file():
            return fail(f"{name} is missing")
        found = read_bytes(path, what="firmware file", limit=1 << 20,
                           error=ArtifactError).decode("utf-8", errors="replace")
        if found != text:
            return fail(f"{name} was edited: {_first_difference(found, text)}")
    return CheckStatus(passed=True, summary=f"firmware {folder} matches the verified project "
                       f"({d_project}, {c_spec.numeric})")
