"""The bundled log-format examples (``datasets/formats/``): one twin record in every format.

``python -m jointlab.format_examples [OUT]`` writes the friction-steps record of a thesis drive
(Section 5.2.2: speed plateaus under the speed loop) as CSV, Parquet, MATLAB v5 and v7.3,
HDF5 and ROS 2 MCAP, each the way a rig of that kind lays it out (names, nesting, topics), with
the speeds in rpm and the motor current in A. The CSV text (``%.9g``) is the master: every
other file holds the float64 values parsed from it, and the MCAP log times are the exact
nanoseconds of its time stamps, so all six give the same log and the same fit
(``datasets/formats/project.toml``, tests/test_formats.py).

May import: :mod:`jointlab.synthetic`, :mod:`jointlab.synthetic_fleet`, :mod:`sysid`.
"""

from __future__ import annotations

import io
import sys
from decimal import Decimal
from pathlib import Path

import numpy as np
import pandas as pd

from jointlab.paths import REPO_ROOT
from jointlab.synthetic import _csv_bytes
from jointlab.synthetic_fleet import _friction
from sysid.models import CubicGearbox, DriveModel

DEFAULT_OUT = REPO_ROOT / "datasets" / "formats"
SEED = 2013_5_2
RPM = 60.0 / (2.0 * np.pi)
K_T = 0.033  # N·m/A, the thesis drive's motor (docs/drive_model.md)

#: the ROS 2 messages of the MCAP example (a minimal rig schema: one float64 per field)
MOTOR_STATE = "float64 speed_rpm\nfloat64 current_a\n"
MOTOR_COMMAND = "float64 speed_rpm\n"


def record() -> tuple[pd.DataFrame, bytes]:
    """The master table: the CSV text parsed back (time_s, speed_ref_rpm, speed_rpm,
    current_A)."""
    sim = _friction(DriveModel(gearbox=CubicGearbox()), np.random.default_rng(SEED))
    frame = pd.DataFrame({"time_s": sim["t"], "speed_ref_rpm": sim["omega_m_ref"] * RPM,
                          "speed_rpm": sim["omega_m"] * RPM, "current_A": sim["tau_m"] / K_T})
    text = _csv_bytes(frame, gz=False)
    return pd.read_csv(io.BytesIO(text)), text


def write_examples(out: Path = DEFAULT_OUT) -> list[Path]:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    frame, text = record()
    written = []

    def put(name: str, data: bytes) -> None:
        path = out / name
        tmp = path.with_name(f".{name}.tmp")
        tmp.write_bytes(data)
        tmp.replace(path)
        written.append(path)

    put("friction.csv", text)
    put("friction.parquet", _parquet(frame))
    put("friction_v5.mat", _mat_v5(frame))
    put("friction_v73.mat", _hdf5(frame, matlab=True))
    put("friction.h5", _hdf5(frame, matlab=False))
    put("friction.mcap", _mcap(frame, text))
    return written


def _parquet(frame: pd.DataFrame) -> bytes:
    buf = io.BytesIO()
    frame.to_parquet(buf, index=False, engine="pyarrow")
    return buf.getvalue()


def _mat_v5(frame: pd.DataFrame) -> bytes:
    import scipy.io

    buf = io.BytesIO()
    # a struct "log" of column vectors, as save('friction.mat', 'log') writes it
    scipy.io.savemat(buf, {"log": {c: frame[c].to_numpy()[:, None] for c in frame.columns}},
                     format="5", oned_as="column")
    return buf.getvalue()


def _hdf5(frame: pd.DataFrame, *, matlab: bool) -> bytes:
    import h5py

    buf = io.BytesIO()
    if matlab:
        # MATLAB v7.3: HDF5 behind a 512-byte user block with the MAT text header; a struct is
        # a group, a column vector n×1 is stored with HDF5 dims (1, n) (column-major)
        with h5py.File(buf, "w", userblock_size=512, libver="earliest") as fh:
            grp = fh.create_group("log")
            grp.attrs["MATLAB_class"] = np.bytes_("struct")
            for c in frame.columns:
                ds = grp.create_dataset(c, data=frame[c].to_numpy()[None, :])
                ds.attrs["MATLAB_class"] = np.bytes_("double")
        data = bytearray(buf.getvalue())
        header = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created by: jointlab. HDF5 schema 1.00 ."
        data[:128] = header.ljust(116, b" ") + b"\x00" * 8 + b"\x00\x02IM"
        return bytes(data)
    layout = {"time_s": "rig/time_s", "speed_ref_rpm": "rig/command/speed_rpm",
              "speed_rpm": "rig/motor/speed_rpm", "current_A": "rig/motor/current_A"}
    with h5py.File(buf, "w") as fh:
        for c, path in layout.items():
            fh.create_dataset(path, data=frame[c].to_numpy())
    return buf.getvalue()


def _mcap(frame: pd.DataFrame, text: bytes) -> bytes:
    from mcap_ros2.writer import Writer

    # exact nanoseconds of the CSV's decimal time stamps (ns / 1e9 is then the same double)
    stamps = [int(Decimal(line.split(b",", 1)[0].decode()) * 1_000_000_000)
              for line in text.splitlines()[1:]]
    buf = io.BytesIO()
    writer = Writer(buf)
    state = writer.register_msgdef("jointlab_msgs/msg/MotorState", MOTOR_STATE)
    command = writer.register_msgdef("jointlab_msgs/msg/MotorCommand", MOTOR_COMMAND)
    speed, current, ref = (frame[c].to_numpy() for c in ("speed_rpm", "current_A",
                                                         "speed_ref_rpm"))
    for i, ns in enumerate(stamps):
        writer.write_message("/motor/state", state, {"speed_rpm": float(speed[i]),
                                                     "current_a": float(current[i])},
                             log_time=ns, publish_time=ns, sequence=i)
        writer.write_message("/motor/command", command, {"speed_rpm": float(ref[i])},
                             log_time=ns, publish_time=ns, sequence=i)
    writer.finish()
    return buf.getvalue()


if __name__ == "__main__":  # pragma: no cover
    paths = write_examples(Path(sys.argv[1]) if len(sys.argv) > 1 else DEFAULT_OUT)
    print(f"wrote {len(paths)} files to {paths[0].parent}")
