"""Software in the loop: the exported C compiled with gcc and run through ctypes.

:func:`compile_shared` builds ``jointlab_ctrl.c`` with ``gcc -std=c99 -Wall -Wextra -Werror
-O2`` (plus ``-shared -fPIC``) into a shared library; :class:`CController` holds one state of
each loop and calls their ``init``/``step`` (values in SI units; a fixed-point export converts
at this boundary with the header's scaling, as the firmware's I/O would);
:func:`run_speed`, :func:`run_torque`, :func:`run_position` drive C and the Python reference
(:mod:`design.firmware_c.reference`) with the same input sequence.

May import numpy, ctypes, subprocess, :mod:`design.firmware_c.spec`,
:mod:`design.firmware_c.scaling`, :mod:`design.firmware_c.reference`, :mod:`sysid.errors`.
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
from pathlib import Path

import numpy as np

from design.firmware_c.reference import PositionReference, SpeedReference, TorqueReference
from design.firmware_c.scaling import Scaling
from design.firmware_c.spec import FirmwareSpec
from sysid.errors import WorkbenchError

__all__ = ["GCC_FLAGS", "RUNNERS", "CompileError", "compile_shared", "CController",
           "run_speed", "run_torque", "run_position", "gcc_available"]

#: the flags the export must compile under (issue 24, "Done when")
GCC_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-O2")


class CompileError(WorkbenchError):
    """gcc refused the export (the message carries gcc's first lines)."""


def gcc_available() -> bool:
    return shutil.which("gcc") is not None


def compile_shared(source_dir: Path, out: Path) -> Path:
    """``source_dir/jointlab_ctrl.c`` -> the shared library ``out`` (gcc, :data:`GCC_FLAGS`)."""
    gcc = shutil.which("gcc")
    if gcc is None:
        raise CompileError("gcc was not found; install it (Debian: apt-get install gcc) to "
                           "compile the export")
    cmd = [gcc, *GCC_FLAGS, "-shared", "-fPIC", "-o", str(out),
           str(Path(source_dir) / "jointlab_ctrl.c")]
    res = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if res.returncode != 0:
        first = " | ".join(res.stderr.strip().splitlines()[:3])
        raise CompileError(f"gcc {' '.join(GCC_FLAGS)} failed on {source_dir}: {first}")
    return out


class CController:
    """One instance of each exported loop, run from Python (SI units in and out)."""

    def __init__(self, library: Path, spec: FirmwareSpec, scaling: Scaling | None = None
                 ) -> None:
        self.lib = ctypes.CDLL(str(library))
        self.spec, self.scaling = spec, scaling
        fixed = spec.numeric != "float32"
        self.real = ctypes.c_float if not fixed else (
            ctypes.c_int32 if spec.numeric == "q31" else ctypes.c_int16)
        self.lib.jl_state_bytes.restype = ctypes.c_uint32
        nbytes = int(self.lib.jl_state_bytes())
        self.states = {}
        for loop in ("speed", "torque", "position"):
            buf = ctypes.create_string_buffer(nbytes)
            getattr(self.lib, f"jl_{loop}_init")(buf)
            step = getattr(self.lib, f"jl_{loop}_step")
            step.restype = self.real
            step.argtypes = [ctypes.c_void_p, self.real, self.real]
            self.states[loop] = buf
        for name in ("jl_speed_omega_hat", "jl_torque_tau_hat"):
            getattr(self.lib, name).restype = self.real
        for loop in ("speed", "torque", "position"):
            getattr(self.lib, f"jl_{loop}_saturations").restype = ctypes.c_uint32

    def _to(self, signal: str, value: float):
        if self.scaling is None:
            return float(value)
        return self.scaling.to_fixed(signal, value)

    def _from(self, signal: str, raw) -> float:
        if self.scaling is None:
            return float(raw)
        return self.scaling.from_fixed(signal, raw)

    def speed(self, omega_ref: float, dtheta_m: float) -> float:
        raw = self.lib.jl_speed_step(self.states["speed"], self._to("omega_ref", omega_ref),
                                     self._to("dtheta_m", dtheta_m))
        return self._from("u", raw)

    def torque(self, tau_des: float, theta_s: float) -> float:
        raw = self.lib.jl_torque_step(self.states["torque"], self._to("tau_des", tau_des),
                                      self._to("theta_s", theta_s))
        return self._from("omega_ref", raw)

    def position(self, theta_ref: float, theta_l: float) -> float:
        raw = self.lib.jl_position_step(self.states["position"],
                                        self._to("theta", theta_ref),
                                        self._to("theta", theta_l))
        return self._from("tau_des", raw)

    def tau_hat(self) -> float:
        return self._from("tau_hat", self.lib.jl_torque_tau_hat(self.states["torque"]))

    def overflows(self) -> int:
        """Saturated stores of a fixed-point export (0 by construction; float32: 0)."""
        f = self.lib.jl_overflows
        f.restype = ctypes.c_uint32
        return int(f(self.states["speed"], self.states["torque"], self.states["position"]))

    def saturations(self, loop: str) -> int:
        return int(getattr(self.lib, f"jl_{loop}_saturations")(self.states[loop]))


#: the fixed-point names of each loop's two inputs (:class:`design.firmware_c.scaling.Scaling`)
INPUTS = {"speed": ("omega_ref", "dtheta_m"), "torque": ("tau_des", "theta_s"),
          "position": ("theta", "theta")}


def _run(ctrl: CController, loop: str, step_py, a: np.ndarray, b: np.ndarray
         ) -> tuple[np.ndarray, np.ndarray]:
    """Both steps on the same inputs; a fixed-point export's inputs are the words the firmware
    reads, so the reference gets their values (a branch at 0, the feed-forward's sign, then
    sees the same input in both)."""
    step_c = getattr(ctrl, loop)
    sa, sb = INPUTS[loop]
    c = np.empty(a.size)
    p = np.empty(a.size)
    for k in range(a.size):
        x, y = float(a[k]), float(b[k])
        if ctrl.scaling is not None:
            x = ctrl.scaling.from_fixed(sa, ctrl.scaling.to_fixed(sa, x))
            y = ctrl.scaling.from_fixed(sb, ctrl.scaling.to_fixed(sb, y))
        c[k] = step_c(x, y)
        p[k] = step_py(x, y)
    return c, p


def run_speed(ctrl: CController, omega_ref: np.ndarray, dtheta_m: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
    """(C, reference) duty sequences of the speed loop on the same inputs."""
    return _run(ctrl, "speed", SpeedReference(ctrl.spec).step, omega_ref, dtheta_m)


def run_torque(ctrl: CController, tau_des: np.ndarray, theta_s: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """(C, reference) speed-reference sequences of the torque loop on the same inputs."""
    return _run(ctrl, "torque", TorqueReference(ctrl.spec).step, tau_des, theta_s)


def run_position(ctrl: CController, theta_ref: np.ndarray, theta_l: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(C, reference) torque-demand sequences of the position loop on the same inputs."""
    return _run(ctrl, "position", PositionReference(ctrl.spec).step, theta_ref, theta_l)


#: the run function of each loop (``RUNNERS[loop](ctrl, a, b)``: (C, reference) sequences)
RUNNERS = {"speed": run_speed, "torque": run_torque, "position": run_position}
