"""Shared set-up of the export tests: a small project that passes its checks, its spec, and a
compiled export of it (gcc, ctypes)."""

from __future__ import annotations

from pathlib import Path

from design.firmware_c import ccode
from design.firmware_c.sil import CController, compile_shared
from design.firmware_c.spec import FirmwareSpec, digest

ROOT = Path(__file__).resolve().parents[1]
#: the encoder_resonance example's variant with the tuned speed PI and its notch
REPO_NOTCHED = ROOT / "datasets" / "examples" / "encoder_resonance" / "project_notched.toml"


def project_text(name: str = "thesis-fw") -> str:
    """The thesis drive of the default project without its logs (thesis parameters), with a
    speed crossover limit its Table 5.8 gains meet (the default project's 220 rad/s they miss
    on the thesis parameters)."""
    s = (ROOT / "datasets/thesis_drive/project.toml").read_text(encoding="utf-8")
    head = s[:s.index("[experiments.friction]")]
    design = s[s.index("[design.speed]"):s.index("[muscle]")]
    design = design.replace("bandwidth_max_rad_s = 220    # thesis: < 200",
                            "bandwidth_max_rad_s = 260")
    return head.replace('name = "thesis-drive"', f'name = "{name}"') + design


def write_project(folder: Path, text: str | None = None) -> Path:
    path = Path(folder) / "project.toml"
    path.write_text(project_text() if text is None else text, encoding="utf-8")
    return path


def build(spec: FirmwareSpec, folder: Path, scaling=None) -> tuple[Path, ccode.GeneratedC]:
    """Generate ``spec`` into ``folder`` and compile it; (shared library, the text)."""
    folder.mkdir(parents=True, exist_ok=True)
    gen = ccode.generate(spec, digest=digest(spec), verdict="PASS: test", passed=True,
                         project="test", scaling=scaling)
    (folder / ccode.HEADER).write_text(gen.header, encoding="utf-8")
    (folder / ccode.SOURCE).write_text(gen.source, encoding="utf-8")
    return compile_shared(folder, folder / "libjl.so"), gen


def controller(lib: Path, spec: FirmwareSpec, scaling=None) -> CController:
    return CController(lib, spec, scaling)


def resonance_text() -> str:
    """Another drive: a stiffer elastomer (ECM k1..d2), a heavier output, more friction, a
    lower winding resistance; no gains written (the check verifies, and the export writes, the
    designed ones); a 300 Hz notch on the speed loop and a 100 Hz 2nd-order low-pass on the
    torque loop. Its check passes."""
    t = project_text("stiff-joint-fw")
    t = t.replace("J_l = 4.3e-6", "J_l = 6.0e-6\nk1 = 260.0\nk2 = 45.0\nk3 = 140.0\n"
                  "d1 = 110.0\nd2 = 650.0\nF_vd = 0.0002\nF_vs = 0.005")
    t = t.replace("R = 0.69 ", "R = 0.6 ")
    t = t.replace("gains = { k = 0.00312, i = 0.312 }   # Table 5.8",
                  'filters = [{ type = "notch", f_hz = 300, depth_db = 20, width_hz = 60 }]')
    return t.replace("gains = { k = 10, i = 300 }          # Table 5.8",
                     'filters = [{ type = "lowpass", f_hz = 100, order = 2 }]')


def closed_loops(project, spec: FirmwareSpec, lib: Path, folder: Path, scaling=None) -> dict:
    """name -> :class:`StepComparison` of every comparison the export makes
    (:func:`design.firmware_c.closedloop.comparisons`) for ``project`` and its compiled
    ``lib``; the check's-model variant is compiled into ``folder``."""
    from design.firmware_c.closedloop import comparisons
    from jointlab.design_model import drive_model_for_design
    from jointlab.design_steps import loop_specs

    model, _ = drive_model_for_design(project, None)
    s, t, p = loop_specs(project)
    return {c.name: c for c in comparisons(lib, spec, scaling, model, speed_spec=s,
                                           torque_spec=t, workdir=folder, position_spec=p)}


#: the names of the closed-loop comparisons (design.firmware_c.closedloop.comparisons)
TWIN = {loop: f"{loop} step, closed around the twin" for loop in ("speed", "torque", "position")}
VERIFIED = {"speed": "speed step, C in the check's model against the verified loop",
            "torque": "torque step, C cascade in the check's model against the verified loop",
            "position": "position step, C cascade in the check's model against the verified "
                        "loop"}


def assert_edited_format_is_caught(project, spec: FirmwareSpec, scaling, folder: Path,
                                   signal: str, delta: int) -> None:
    """check --firmware passes on the untouched fixed-point export in ``folder`` and fails,
    naming it, when the binary point ``JL_QF_<SIGNAL>`` (not a spec constant) is edited."""
    from jointlab.export_steps import check_firmware

    gen = ccode.generate(spec, digest=digest(spec), verdict="PASS: test", passed=True,
                         project=project.name, scaling=scaling)
    (folder / ccode.HEADER).write_text(gen.header)
    (folder / ccode.SOURCE).write_text(gen.source)
    assert check_firmware(project, identified_path=None, folder=folder).passed
    macro, f = f"JL_QF_{signal.upper()}", scaling.get(signal).frac_bits
    (folder / ccode.HEADER).write_text(gen.header.replace(f"#define {macro} {f}\n",
                                                          f"#define {macro} {f + delta}\n"))
    status = check_firmware(project, identified_path=None, folder=folder)
    assert not status.passed and macro in status.summary
