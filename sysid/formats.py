"""Log readers for the binary formats that rigs write: Parquet, MATLAB ``.mat``, HDF5, ROS 2 MCAP.

Each reader turns a file's bytes into the *raw table* that the CSV path also produces: a mapping
from the file's own signal names to 1-D float64 arrays. :func:`sysid.data.load_log` then applies
the same ``columns``/``units`` mapping, NaN policy, unit conversion and validation to every
format, so a signal means the same thing whichever format carried it (docs/formats.md).

Signal names per format (what ``columns = {omega_m = "..."}`` refers to):

* Parquet: the column name.
* MATLAB ``.mat`` (v5 through :func:`scipy.io.loadmat`, v7.3 through h5py): the variable name; a
  struct field as ``data.omega``; a column of an n×k matrix as ``data(:,2)`` (1-based, as MATLAB).
* HDF5: the dataset path without the leading slash, e.g. ``rig/motor/omega``.
* ROS 2 MCAP (CDR messages, decoded by ``mcap-ros2-support``): ``<topic>/<field path>``, e.g.
  ``/drive/state/omega_m`` or ``/joint_states/velocity[0]``, and ``<topic>/log_time`` (the
  message log time in s). Every topic a log's signals come from must carry one message per
  sample.

Row numbers in messages about binary formats are 1-based sample numbers (messages say "line").

May import: h5py, mcap, mcap_ros2, numpy, pyarrow, scipy, :mod:`sysid.config`,
:mod:`sysid.errors` and the standard library.
"""

from __future__ import annotations

import io
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from sysid.errors import DataError

#: format name -> file extensions that select it
FORMATS: dict[str, tuple[str, ...]] = {
    "csv": (".csv", ".csv.gz", ".txt", ".tsv"),
    "parquet": (".parquet", ".pq"),
    "mat": (".mat",),
    "hdf5": (".h5", ".hdf5", ".hdf"),
    "mcap": (".mcap",),
}
HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
#: a MATLAB v7.3 file is HDF5 behind a 512-byte user block holding the MATLAB text header
MAT73_OFFSET = 512
#: widest matrix whose columns are offered as signals (wider ones are not logs)
MAX_MATRIX_COLUMNS = 64


def detect_format(path: str | Path, format: str | None = None) -> str:
    """The format named by ``format`` (``"log"`` or None: by extension; unknown: CSV)."""
    if format not in (None, "log"):
        if format not in FORMATS:
            from sysid.config import suggest

            raise DataError(f"{path}: format {format!r} is not one of {', '.join(FORMATS)}"
                            f"{suggest(str(format), FORMATS)}")
        return format
    name = Path(path).name.lower()
    for fmt, exts in FORMATS.items():
        if fmt != "csv" and name.endswith(exts):
            return fmt
    return "csv"


def read_table(path: str | Path, raw: bytes, fmt: str) -> dict[str, np.ndarray]:
    """The raw table of a binary log: signal name -> 1-D float64 array (file order)."""
    readers = {"parquet": _parquet, "mat": _mat, "hdf5": _hdf5, "mcap": _mcap}
    if fmt not in readers:
        raise DataError(f"{path}: {fmt} logs are read as text by the CSV loader")
    table = readers[fmt](Path(path), raw)
    if not table:
        raise DataError(f"log file {path} ({fmt}) has no numeric 1-D signal; "
                        "see docs/formats.md for what each format must hold")
    return table


def frame_arrays(path: str | Path, table: Mapping[str, np.ndarray],
                 wanted: Mapping[str, str]) -> dict[str, np.ndarray]:
    """canonical name -> array for the ``wanted`` signals; all must have one length."""
    arrays = {name: table[col] for name, col in wanted.items()}
    lengths = {f"{wanted[n]} ({n})": a.size for n, a in arrays.items()}
    if len(set(lengths.values())) > 1:
        shown = ", ".join(f"{k}: {v}" for k, v in lengths.items())
        raise DataError(f"log file {path}: the signals have different lengths ({shown}); "
                        "a log's signals must share one time base")
    return arrays


def _add_array(table: dict, path: Path, name: str, values, *, matlab: bool) -> None:
    arr = np.asarray(values)
    if arr.dtype.kind not in "biuf" or arr.size == 0:
        return
    if arr.ndim == 2 and min(arr.shape) == 1:
        arr = arr.reshape(-1)
    if arr.ndim == 1:
        table[name] = np.ascontiguousarray(arr, dtype=np.float64)
    elif arr.ndim == 2 and matlab and arr.shape[1] <= MAX_MATRIX_COLUMNS:
        for j in range(arr.shape[1]):
            table[f"{name}(:,{j + 1})"] = np.ascontiguousarray(arr[:, j], dtype=np.float64)


# --------------------------------------------------------------------------------------------
# Parquet


def _parquet(path: Path, raw: bytes) -> dict[str, np.ndarray]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        arrow = pq.read_table(pa.BufferReader(raw))
    except (pa.ArrowException, OSError) as exc:
        raise DataError(f"log file {path} is not a readable Parquet file ({exc}); "
                        "write it with pyarrow/pandas to_parquet") from None
    table: dict[str, np.ndarray] = {}
    for name in arrow.column_names:
        col = arrow.column(name)
        if not (pa.types.is_integer(col.type) or pa.types.is_floating(col.type)):
            continue
        # nulls become NaN, which the NaN policy then handles like an empty CSV cell
        table[name] = col.to_numpy(zero_copy_only=False).astype(np.float64)
    return table


# --------------------------------------------------------------------------------------------
# MATLAB


def _mat(path: Path, raw: bytes) -> dict[str, np.ndarray]:
    if raw[MAT73_OFFSET:MAT73_OFFSET + 8] == HDF5_SIGNATURE:
        return _hdf5(path, raw, matlab=True)
    import scipy.io

    try:
        data = scipy.io.loadmat(io.BytesIO(raw), simplify_cells=True)
    except (ValueError, TypeError, OSError, NotImplementedError) as exc:
        raise DataError(f"log file {path} is not a readable MATLAB .mat file ({exc}); save it "
                        "with save(..., '-v7') or '-v7.3'") from None
    table: dict[str, np.ndarray] = {}

    def walk(prefix: str, value) -> None:
        if isinstance(value, dict):
            for key, sub in value.items():
                walk(f"{prefix}.{key}" if prefix else key, sub)
        else:
            _add_array(table, path, prefix, value, matlab=True)

    walk("", {k: v for k, v in data.items() if not k.startswith("__")})
    return table


# --------------------------------------------------------------------------------------------
# HDF5


def _hdf5(path: Path, raw: bytes, *, matlab: bool = False) -> dict[str, np.ndarray]:
    import h5py

    try:
        fh = h5py.File(io.BytesIO(raw), "r")
    except OSError as exc:
        what = "MATLAB v7.3 .mat" if matlab else "HDF5"
        raise DataError(f"log file {path} is not a readable {what} file ({exc})") from None
    table: dict[str, np.ndarray] = {}
    with fh:
        def visit(name: str, obj) -> None:
            if not isinstance(obj, h5py.Dataset) or name.startswith("#refs#"):
                return
            if matlab:
                # MATLAB writes arrays column-major: an n×k matrix is stored k×n
                key = name.replace("/", ".")
                _add_array(table, path, key, np.asarray(obj[()]).T, matlab=True)
            else:
                _add_array(table, path, name, obj[()], matlab=False)

        fh.visititems(visit)
    return table


# --------------------------------------------------------------------------------------------
# ROS 2 MCAP


def _mcap(path: Path, raw: bytes) -> dict[str, np.ndarray]:
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    columns: dict[str, list[float]] = {}
    counts: dict[str, int] = {}
    try:
        reader = make_reader(io.BytesIO(raw), decoder_factories=[DecoderFactory()])
        for _schema, channel, message, decoded in reader.iter_decoded_messages(
                log_time_order=True):
            topic = channel.topic
            counts[topic] = counts.get(topic, 0) + 1
            columns.setdefault(f"{topic}/log_time", []).append(message.log_time / 1e9)
            for field, value in _flatten(decoded):
                columns.setdefault(f"{topic}/{field}", []).append(value)
    except (McapError, ValueError, KeyError, EOFError, AssertionError) as exc:
        raise DataError(f"log file {path} is not a readable ROS 2 MCAP file ({exc}); record it "
                        "with ros2 bag record -s mcap (CDR encoding)") from None
    table = {}
    for name, values in columns.items():
        topic = name.rsplit("/", 1)[0]
        while topic and topic not in counts:
            topic = topic.rsplit("/", 1)[0]
        if len(values) == counts.get(topic, -1):  # a field missing from some messages: skip
            table[name] = np.asarray(values, dtype=np.float64)
    return table


def _flatten(msg, prefix: str = ""):
    """(field path, float) for every numeric scalar leaf of a decoded ROS 2 message."""
    slots = getattr(msg, "__slots__", None)
    if slots is None:
        return
    for name in slots:
        value = getattr(msg, name)
        key = f"{prefix}{name}"
        if isinstance(value, bool | int | float) and not isinstance(value, str):
            yield key, float(value)
        elif isinstance(value, list | tuple | np.ndarray):
            for i, item in enumerate(value):
                if isinstance(item, bool | int | float):
                    yield f"{key}[{i}]", float(item)
                else:
                    yield from _flatten(item, f"{key}[{i}]/")
        else:
            yield from _flatten(value, f"{key}/")
