"""Project files: TOML → validated frozen dataclasses (docs/interface.md, "Project file").

Every key is checked: an unknown key is rejected by name with a suggestion, an unknown experiment
kind lists the known ones, and every error names the file and the key path. Paths inside the
project are relative to the project file.

May import: :mod:`jointlab.validation`, :mod:`sysid` (config, data, datasheet, errors, files,
formats) and :mod:`design.drive.filters` / :mod:`design.drive.specs` (a loop's firmware filters
are checked at its sample time).
"""

from __future__ import annotations

import copy
import dataclasses
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from design.drive.filters import filters_from_table
from design.drive.specs import PositionSpec, SpeedSpec, TorqueSpec
from jointlab.validation import check_design_table, check_drive, check_name, check_options
from sysid.config import check_keys, get_number, get_str, get_table, is_number, read_toml, suggest
from sysid.data import KINDS, NAN_POLICIES, SIGNALS, Log, load_log
from sysid.datasheet import Datasheet, sample_time_problem
from sysid.errors import DataError, ProjectError
from sysid.files import check_path_text
from sysid.formats import FORMATS

# ---- The schema: every table of a project file and the keys it takes -----------------------
# One line per table. A key is added to its table here (and documented in docs/interface.md,
# which tests/test_trust3_inputs_schema.py checks against these tuples); every table is strict:
# any other key is an error naming the file, the table and the closest allowed key.
# How a key's value is read: a kind's keys are checked in jointlab.validation.check_options (a
# table of numbers: one line in OPTION_TABLE_KEYS); a [design.<loop>] key is a number >= 0
# unless it is "gains", ends in "_range" or is in DESIGN_CHOICES; another type needs its branch
# in _design (and its range rule in jointlab.validation.check_design_table).
TOP_KEYS = ("name", "description", "drive", "experiments", "design", "muscle", "report")
DRIVE_KEYS = ("motion", "model", "gear_ratio", "motor", "params")
MOTOR_KEYS = ("k_t", "R", "L", "V_supply", "i_max", "omega_max")
DRIVE_MODELS = ("rigid", "two_mass", "three_mass")
MUSCLE_KEYS = ("file",)
REPORT_KEYS = ("title", "author")
# [drive.params] takes jointlab.validation.DRIVE_PARAMS

COMMON_EXPERIMENT_KEYS = ("kind", "file", "validation", "columns", "units", "counts_per_rev",
                          "nan_policy", "sampling_tolerance", "resample", "description",
                          "format")
# Kind-specific settings; their meaning is documented with each fitter.
KIND_KEYS: dict[str, tuple[str, ...]] = {
    "friction_steps": ("models", "criterion", "robust", "select"),
    "gearbox_clamp": ("models", "select", "gear_ratio"),
    "stiffness": ("models", "select", "offset"),
    "elastomer": ("start", "validation_band_rad_s"),
    "graybox": ("start", "relative_bounds", "outputs"),
    "idim": ("model", "cutoff_hz", "decimation", "controller"),
    "frequency_response": ("input", "output", "excitation", "loop", "transient_periods",
                           "period_s"),
}
assert set(KIND_KEYS) == set(KINDS)
#: (kind, key) -> the names a kind-specific table of numbers takes (sysid.elastomer.PARAMS,
#: sysid.twomass.PARAMS, the EMPS loop of sysid.emps.simulate_emps)
OPTION_TABLE_KEYS: dict[tuple[str, str], tuple[str, ...]] = {
    ("elastomer", "start"): ("k1", "k2", "k3", "d1", "d2"),
    ("graybox", "start"): ("J_m", "J_g", "J_l", "F_vd", "F_vs"),
    ("idim", "controller"): ("kp", "kv", "gtau"),
}

#: design loop -> allowed keys (specs, sample time, and the firmware's gains)
DESIGN_KEYS: dict[str, tuple[str, ...]] = {
    "speed": ("phase_margin_deg", "overshoot_max", "settling_time_max_s", "bandwidth_max_rad_s",
              "zero_rad_s", "sample_time_s", "max_speed_rad_s", "speed_step_rad_s",
              "gain_margin_min_db", "modulus_margin_max", "gains", "filters", "tune"),
    "torque": ("bandwidth_rad_s", "bandwidth_tolerance", "settling_time_max_s", "overshoot_max",
               "phase_margin_deg", "sample_time_s", "load", "gain_margin_min_db",
               "modulus_margin_max", "gains", "filters", "tune"),
    "position": ("k_p_range", "d_p_range", "sample_time_s", "gains", "filters", "tune"),
    "impedance": ("omega_min_rad_s", "omega_max_rad_s", "n_points"),
    "robust": ("samples", "seed", "confidence"),   # the robust gate of `run` (docs/robust.md)
}
GAIN_KEYS = {"speed": ("k", "i"), "torque": ("k", "i"), "position": ("k_p", "d_p")}
#: [design.<loop>.tune] (jointlab tune, docs/tuning.md): key -> its allowed strings
#: (``stiffness``, the PD's k_p, is the position loop's; ``integral_gain`` the PI loops')
TUNE_KEYS = {"objective": ("integral_gain", "stiffness", "bandwidth", "iae")}
#: [design.<loop>] keys that are not numbers: key -> its allowed strings
DESIGN_CHOICES = {"load": ("free", "clamped")}
# ---- end of the schema ---------------------------------------------------------------------

#: experiment kinds whose logs record the motor's dynamics (their sample time is checked
#: against the datasheet's mechanical time constant)
DYNAMIC_KINDS = ("graybox", "idim")


@dataclass(frozen=True)
class MotorTable:
    """The project's ``[drive.motor]`` table: motor constants the loader and the design need
    (N·m/A, Ω, H, V, A, rad/s); the model's motor is :class:`sysid.models.Motor`."""

    k_t: float | None = None
    R: float | None = None
    L: float | None = None
    V_supply: float | None = None
    i_max: float | None = None
    omega_max: float | None = None


@dataclass(frozen=True)
class Drive:
    motion: str = "rotary"
    model: str = "two_mass"
    gear_ratio: float = 100.0
    motor: MotorTable = field(default_factory=MotorTable)
    #: catalogue/CAD values used as starting values and for the design (e.g. J_m, k1, ...)
    params: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Experiment:
    name: str
    kind: str
    files: tuple[Path, ...]
    validation: tuple[Path, ...] = ()
    columns: Mapping[str, str] = field(default_factory=dict)
    units: Mapping[str, str] = field(default_factory=dict)
    #: encoder resolution for signals given in counts: one number, or one per canonical signal
    counts_per_rev: float | Mapping[str, float] | None = None
    nan_policy: str = "raise"
    sampling_tolerance: float = 0.05
    resample: bool = False
    #: kind-specific settings (KIND_KEYS), as written in the file
    options: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Project:
    name: str
    path: Path
    drive: Drive
    experiments: Mapping[str, Experiment]
    design: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    muscle: Path | None = None
    report: Mapping[str, Any] = field(default_factory=dict)
    description: str = ""

    @property
    def root(self) -> Path:
        return self.path.parent

    def load(self, experiment: Experiment, path: Path) -> Log:
        """Load one log of ``experiment`` through the validating loader; a log of the motor's
        dynamics must be sampled fast enough for the datasheet's time constant."""
        log = load_log(path, kind=experiment.kind, columns=experiment.columns,
                        units=experiment.units, k_t=self.drive.motor.k_t,
                        motion=self.drive.motion, nan_policy=experiment.nan_policy,
                        sampling_tolerance=experiment.sampling_tolerance,
                        resample=experiment.resample, counts_per_rev=experiment.counts_per_rev,
                        experiment=f"[{experiment_table(experiment.name)}]",
                        format=experiment.options.get("format"))
        if experiment.kind in DYNAMIC_KINDS:
            slow = sample_time_problem(log.sample_time, self.datasheet)
            if slow:
                raise DataError(f"log file {path} ([{experiment_table(experiment.name)}]): "
                                f"{slow} (the units of t go in units = {{ t = \"ms\" }})")
        return log

    @property
    def datasheet(self) -> Datasheet:
        """The ``[drive.motor]`` and ``[drive.params]`` values the fits are checked against
        (:mod:`sysid.datasheet`)."""
        motor = self.drive.motor
        return Datasheet(k_t=motor.k_t, i_max=motor.i_max, omega_max=motor.omega_max, R=motor.R,
                         J_m=self.drive.params.get("J_m"))

    def gains(self, loop: str) -> dict[str, float] | None:
        """The firmware gains written in ``[design.<loop>] gains = {...}``, if any."""
        table = self.design.get(loop, {})
        return dict(table["gains"]) if "gains" in table else None


def load_project(path: str | Path) -> Project:
    """Read and validate a project file."""
    try:
        path = Path(path).resolve()
    except (OSError, RuntimeError, ValueError):  # a link loop or NUL: read_toml says which
        path = Path(path).absolute()
    data = read_toml(path, what="project file")
    check_keys(data, TOP_KEYS, where="the top level", file=path)
    name = get_str(data, "name", where="", file=path)
    if not name:
        raise ProjectError(f"{path}: the project needs a name = \"...\" at the top level")
    check_name(name, where="name", file=path, portable=True)
    drive = _drive(get_table(data, "drive", where="", file=path), path)
    experiments = {
        exp_name: _experiment(exp_name, table, path)
        for exp_name, table in get_table(data, "experiments", where="", file=path).items()
    }
    design = _design(get_table(data, "design", where="", file=path), path)
    muscle_table = get_table(data, "muscle", where="", file=path)
    check_keys(muscle_table, MUSCLE_KEYS, where="[muscle]", file=path)
    muscle = None
    if "file" in muscle_table:
        muscle = _path(muscle_table["file"], path, "[muscle].file")
    report = get_table(data, "report", where="", file=path)
    check_keys(report, REPORT_KEYS, where="[report]", file=path)
    for key in REPORT_KEYS:
        get_str(report, key, where="[report]", file=path)
    return Project(name=name, path=path, drive=drive, experiments=experiments, design=design,
                   muscle=muscle, report=report,
                   description=get_str(data, "description", where="", file=path, default=""))


def _drive(table: dict, file: Path) -> Drive:
    where = "[drive]"
    check_keys(table, DRIVE_KEYS, where=where, file=file)
    motor_table = get_table(table, "motor", where=where, file=file)
    check_keys(motor_table, MOTOR_KEYS, where="[drive.motor]", file=file)
    motor = MotorTable(**{k: get_number(motor_table, k, where="[drive.motor]", file=file,
                                   positive=True) for k in MOTOR_KEYS})
    params_table = get_table(table, "params", where=where, file=file)
    params = {k: get_number(params_table, k, where="[drive.params]", file=file)
              for k in params_table}
    gear_ratio = get_number(table, "gear_ratio", where=where, file=file, default=100.0,
                            positive=True)
    check_drive(params, gear_ratio, dataclasses.asdict(motor), file=file)
    return Drive(
        motion=get_str(table, "motion", where=where, file=file, default="rotary",
                       choices=("rotary", "linear")),
        model=get_str(table, "model", where=where, file=file, default="two_mass",
                      choices=DRIVE_MODELS),
        gear_ratio=gear_ratio, motor=motor, params=params)


def _path(value: Any, file: Path, where: str) -> Path:
    if not isinstance(value, str) or not value:
        raise ProjectError(f"{file}: {where} must be a file path string, found {value!r}")
    check_path_text(value, what=f"{file}: {where}", error=ProjectError)
    try:
        return (file.parent / value).resolve()
    except (OSError, RuntimeError):  # a symbolic-link loop: said by the file check
        return (file.parent / value).absolute()


def _paths(value: Any, file: Path, where: str) -> tuple[Path, ...]:
    values = value if isinstance(value, list) else [value]
    if not values:
        raise ProjectError(f"{file}: {where} is an empty list; give at least one log file")
    return tuple(_path(v, file, where) for v in values)


def _str_map(table: dict, key: str, where: str, file: Path, *, values: str) -> dict[str, str]:
    mapping = get_table(table, key, where=where, file=file)
    for name, col in mapping.items():
        if name not in SIGNALS:
            raise ProjectError(f"{file}: {where}.{key} has {name!r}, which is not a canonical "
                               f"signal{suggest(name, SIGNALS)}; canonical signals: "
                               f"{', '.join(SIGNALS)}")
        if not isinstance(col, str) or not col:
            raise ProjectError(f"{file}: {where}.{key}.{name} must be a {values} string, "
                               f"found {col!r}")
    return dict(mapping)


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def experiment_table(name: str) -> str:
    """The TOML header of experiment ``name``: experiments.x, or experiments."a.b" when quoted."""
    return f"experiments.{name}" if _BARE_KEY.fullmatch(name) else f'experiments."{name}"'


def _dotted_name(name: str, table: dict) -> list[str] | None:
    """The key path of a table name TOML split at its dots ([experiments.a_0.5Nm] -> a_0, 5Nm)."""
    for key, sub in table.items():
        if isinstance(sub, dict):
            if "kind" in sub or "file" in sub:
                return [name, key]
            deeper = _dotted_name(key, sub)
            if deeper:
                return [name, *deeper]
    return None


def _experiment(name: str, table: Any, file: Path) -> Experiment:
    check_name(name, where="[experiments] table name", file=file, portable=False)
    where = f"[{experiment_table(name)}]"
    if not isinstance(table, dict):
        raise ProjectError(f"{file}: {where} must be a table")
    kind = table.get("kind")
    known = set(COMMON_EXPERIMENT_KEYS).union(*KIND_KEYS.values())
    dotted = _dotted_name(name, {k: v for k, v in table.items() if k not in known})
    if dotted:
        written = ".".join(dotted)
        raise ProjectError(f"{file}: [experiments.{written}] is read as nested tables, because a "
                           f"dot in a TOML table name separates tables (experiment {name!r} "
                           f"holding a table {dotted[1]!r}); quote the name: "
                           f'[experiments."{written}"]')
    if kind is None:
        raise ProjectError(f"{file}: {where} needs kind = one of {', '.join(KINDS)}")
    if kind not in KINDS:
        raise ProjectError(f"{file}: {where}.kind = {kind!r} is not a known experiment kind"
                           f"{suggest(str(kind), KINDS)}; known kinds: {', '.join(KINDS)}")
    check_keys(table, COMMON_EXPERIMENT_KEYS + KIND_KEYS[kind], where=where, file=file)
    if "file" not in table:
        raise ProjectError(f"{file}: {where} needs file = \"log.csv\" (or a list of logs)")
    get_str(table, "description", where=where, file=file)
    resample = table.get("resample", False)
    if not isinstance(resample, bool):
        raise ProjectError(f"{file}: {where}.resample must be true or false, found {resample!r}")
    options = {k: table[k] for k in KIND_KEYS[kind] + ("format",) if k in table}
    # the log format (docs/formats.md); "plateaus" is a friction_steps plateau table
    formats = ("log", *FORMATS) + (("plateaus",) if kind == "friction_steps" else ())
    get_str(table, "format", where=where, file=file, choices=formats)
    for (table_kind, key), names in OPTION_TABLE_KEYS.items():
        if table_kind == kind and key in options:
            sub = get_table(table, key, where=where, file=file)
            check_keys(sub, names, where=f"{where}.{key}", file=file)
            options[key] = {k: get_number(sub, k, where=f"{where}.{key}", file=file) for k in sub}
    check_options(kind, options, where=where, file=file)
    return Experiment(
        name=name, kind=kind,
        files=_paths(table["file"], file, f"{where}.file"),
        validation=_paths(table["validation"], file, f"{where}.validation")
        if "validation" in table else (),
        columns=_str_map(table, "columns", where, file, values="column name"),
        units=_str_map(table, "units", where, file, values="unit"),
        counts_per_rev=_counts_per_rev(table, where, file),
        nan_policy=get_str(table, "nan_policy", where=where, file=file, default="raise",
                           choices=NAN_POLICIES),
        sampling_tolerance=get_number(table, "sampling_tolerance", where=where, file=file,
                                      default=0.05, positive=True),
        resample=resample, options=options)


def _counts_per_rev(table: dict, where: str, file: Path) -> float | dict[str, float] | None:
    """``counts_per_rev = 4096``, or per signal ``counts_per_rev = { theta_m = 4096, ... }``."""
    value = table.get("counts_per_rev")
    if value is None or not isinstance(value, dict):
        return get_number(table, "counts_per_rev", where=where, file=file, positive=True)
    for name in value:
        if name not in SIGNALS:
            raise ProjectError(f"{file}: {where}.counts_per_rev has {name!r}, which is not a "
                               f"canonical signal{suggest(name, SIGNALS)}")
    return {name: get_number(value, name, where=f"{where}.counts_per_rev", file=file,
                             positive=True) for name in value}


def _design(table: dict, file: Path) -> dict[str, dict[str, Any]]:
    nested = table.get("drive")
    if isinstance(nested, dict) and "drive" not in DESIGN_KEYS:
        # [design.drive.position]: the loops' tables sit directly under [design]
        loop = next((k for k in nested if k in DESIGN_KEYS), None)
        written = f"[design.drive.{loop or next(iter(nested), '...')}]"
        raise ProjectError(f"{file}: {written} is not a table of the project file; the design "
                           f"tables are [design.<loop>] with a loop from "
                           f"{', '.join(DESIGN_KEYS)}"
                           + (f"; did you mean [design.{loop}]?" if loop else ""))
    check_keys(table, DESIGN_KEYS, where="[design]", file=file)
    design: dict[str, dict[str, Any]] = {}
    for loop, sub in table.items():
        where = f"[design.{loop}]"
        if not isinstance(sub, dict):
            raise ProjectError(f"{file}: {where} must be a table")
        check_keys(sub, DESIGN_KEYS[loop], where=where, file=file)
        values: dict[str, Any] = {}
        for key, value in sub.items():
            if key == "gains":
                gains = get_table(sub, "gains", where=where, file=file)
                check_keys(gains, GAIN_KEYS.get(loop, ()), where=f"{where}.gains", file=file)
                values["gains"] = {k: get_number(gains, k, where=f"{where}.gains", file=file,
                                                 minimum=0.0) for k in gains}
            elif key.endswith("_range"):
                if (not isinstance(value, list) or len(value) != 2
                        or not all(is_number(v) for v in value)  # true is not a number
                        or not value[0] < value[1]):
                    raise ProjectError(f"{file}: {where}.{key} must be [low, high], two numbers "
                                       f"with low < high, found {value!r}")
                values[key] = [float(v) for v in value]
            elif key == "filters":
                values[key] = copy.deepcopy(value)
            elif key == "tune":
                tune = get_table(sub, "tune", where=where, file=file)
                check_keys(tune, TUNE_KEYS, where=f"{where}.tune", file=file)
                values[key] = {k: get_str(tune, k, where=f"{where}.tune", file=file,
                                          choices=TUNE_KEYS[k]) for k in tune}
            elif key in DESIGN_CHOICES:
                values[key] = get_str(sub, key, where=where, file=file,
                                      choices=DESIGN_CHOICES[key])
            else:
                values[key] = get_number(sub, key, where=where, file=file, minimum=0.0)
            if key == "modulus_margin_max" and values[key] < 1.0:
                raise ProjectError(f"{file}: {where}.modulus_margin_max = {values[key]:g} can "
                                   "never hold (max |S| >= 1); give a bound >= 1, e.g. 2.0 "
                                   "(6 dB)")
        check_design_table(loop, values, where=where, file=file)
        if "filters" in values:     # checked at the loop's sample time (one line per problem)
            spec = {"speed": SpeedSpec, "torque": TorqueSpec, "position": PositionSpec}[loop]
            filters_from_table(values["filters"], where=where, file=file,
                               sample_time_s=values.get("sample_time_s",
                                                        spec().sample_time_s))
        design[loop] = values
    return design
