"""Muscle configuration (``muscle.toml``): strict TOML into frozen dataclasses.

Unknown keys are rejected by name with a did-you-mean (``sysid.config``); every error is a
:class:`~sysid.errors.ProjectError` naming the file and the key path.

May import: :mod:`sysid.config`, :mod:`sysid.errors`, :mod:`sysid.serial` (never :mod:`jointlab`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from sysid.config import check_keys, get_number, get_str, get_table, read_toml
from sysid.errors import ProjectError
from sysid.serial import Record


@dataclass(frozen=True)
class CurvesConfig(Record):
    alpha_min: float = -1.0471975511965976
    alpha_max: float = 1.0
    n_points: int = 121
    coactivations: tuple[float, ...] = (0.2, 0.4, 0.6, 0.8, 1.0)
    omega: float = 0.0


@dataclass(frozen=True)
class SplineConfig(Record):
    m: tuple[int, ...] = (4, 6, 8, 10)
    n_points: int = 1000
    random_starts: int = 3
    split_spread: int = 1
    seed: int = 0


@dataclass(frozen=True)
class NodesConfig(Record):
    ratio: float = 1.5
    n_grid: int = 4001


@dataclass(frozen=True)
class NodePredictionConfig(Record):
    c1_values: int = 4
    w_values: int = 3
    l_off_values: int = 11
    n_grid: int = 1001
    spline: Literal["fitted", "table_2_5", "table_2_6"] = "fitted"
    spline_m: int = 6


@dataclass(frozen=True)
class OptimalSetupConfig(Record):
    n_angles: int = 7
    smoothing: float = 0.01
    random_starts: int = 3
    screen: int = 400
    seed: int = 0
    include_table_3_5_start: bool = True
    include_table_3_4_start: bool = False
    max_iter: int = 400
    coarse_angles: int = 4
    coarse_max_iter: int = 150
    refine_best: int = 1
    continuation: tuple[float, ...] = (0.003, 0.001)
    smoothing_study: tuple[float, ...] = (0.1,)
    surface_angles: int = 19
    unreachable_penalty: float = 1.0


@dataclass(frozen=True)
class MuscleConfig(Record):
    """Settings of :func:`design.muscle.analysis.run_muscle_analyses`."""

    curves: CurvesConfig = field(default_factory=CurvesConfig)
    spline: SplineConfig = field(default_factory=SplineConfig)
    nodes: NodesConfig = field(default_factory=NodesConfig)
    node_prediction: NodePredictionConfig = field(default_factory=NodePredictionConfig)
    optimal_setup: OptimalSetupConfig = field(default_factory=OptimalSetupConfig)
    source: str = "<defaults>"


def default_muscle_config_path() -> Path:
    """The packaged ``jointlab/defaults/muscle.toml``.

    Found relative to this package (``design`` and ``jointlab`` are installed side by side), so
    that ``design`` does not import ``jointlab`` (docs/architecture.md).
    """
    return Path(__file__).resolve().parents[2] / "jointlab" / "defaults" / "muscle.toml"


def _int(table, key, *, where, file, default, minimum=None):
    if key in table and (isinstance(table[key], bool) or not isinstance(table[key], int)):
        raise ProjectError(f"{file}: {where}.{key} must be an integer, found {table[key]!r}")
    v = get_number(table, key, where=where, file=file, default=default, minimum=minimum)
    return int(v)


def _bool(table, key, *, where, file, default):
    if key not in table:
        return default
    if not isinstance(table[key], bool):
        raise ProjectError(f"{file}: {where}.{key} must be true or false, found {table[key]!r}")
    return table[key]


def _numbers(table, key, *, where, file, default, integer=False, positive=False):
    if key not in table:
        return default
    value = table[key]
    if not isinstance(value, list) or not value:
        raise ProjectError(f"{file}: {where}.{key} must be a non-empty list of numbers, "
                           f"found {value!r}")
    out = []
    for i, v in enumerate(value):
        ok = isinstance(v, int) if integer else isinstance(v, int | float)
        if isinstance(v, bool) or not ok:
            kind = "integers" if integer else "numbers"
            raise ProjectError(f"{file}: {where}.{key}[{i}] must be one of a list of {kind}, "
                               f"found {v!r}")
        if positive and v <= 0:
            raise ProjectError(f"{file}: {where}.{key}[{i}] must be > 0, found {v!r}")
        out.append(int(v) if integer else float(v))
    return tuple(out)


def parse_muscle_config(data: dict[str, Any], *, file: str | Path = "<muscle config>"
                        ) -> MuscleConfig:
    """Validate a parsed TOML mapping (see :func:`load_muscle_config`)."""
    check_keys(data, ["curves", "spline", "nodes", "node_prediction", "optimal_setup"],
               where="the top level", file=file)

    t = get_table(data, "curves", where="", file=file)
    w = "[curves]"
    check_keys(t, ["alpha_min", "alpha_max", "n_points", "coactivations", "omega"], where=w,
               file=file)
    d = CurvesConfig()
    curves = CurvesConfig(
        alpha_min=get_number(t, "alpha_min", where="curves", file=file, default=d.alpha_min),
        alpha_max=get_number(t, "alpha_max", where="curves", file=file, default=d.alpha_max),
        n_points=_int(t, "n_points", where="curves", file=file, default=d.n_points, minimum=2),
        coactivations=_numbers(t, "coactivations", where="curves", file=file,
                               default=d.coactivations),
        omega=get_number(t, "omega", where="curves", file=file, default=d.omega))
    if curves.alpha_max <= curves.alpha_min:
        raise ProjectError(f"{file}: curves.alpha_max ({curves.alpha_max:g}) must be larger "
                           f"than curves.alpha_min ({curves.alpha_min:g})")
    if any(not 0 <= a <= 1 for a in curves.coactivations):
        raise ProjectError(f"{file}: curves.coactivations must lie in [0, 1], found "
                           f"{list(curves.coactivations)}")

    t = get_table(data, "spline", where="", file=file)
    check_keys(t, ["m", "n_points", "random_starts", "split_spread", "seed"], where="[spline]",
               file=file)
    d = SplineConfig()
    ms = _numbers(t, "m", where="spline", file=file, default=d.m, integer=True, positive=True)
    if any(m % 2 for m in ms):
        raise ProjectError(f"{file}: spline.m must hold even numbers (Section 2.3.3), found "
                           f"{list(ms)}")
    spline = SplineConfig(
        m=ms,
        n_points=_int(t, "n_points", where="spline", file=file, default=d.n_points, minimum=10),
        random_starts=_int(t, "random_starts", where="spline", file=file,
                           default=d.random_starts, minimum=0),
        split_spread=_int(t, "split_spread", where="spline", file=file, default=d.split_spread,
                          minimum=0),
        seed=_int(t, "seed", where="spline", file=file, default=d.seed, minimum=0))

    t = get_table(data, "nodes", where="", file=file)
    check_keys(t, ["ratio", "n_grid"], where="[nodes]", file=file)
    d = NodesConfig()
    nodes = NodesConfig(
        ratio=get_number(t, "ratio", where="nodes", file=file, default=d.ratio, positive=True),
        n_grid=_int(t, "n_grid", where="nodes", file=file, default=d.n_grid, minimum=10))

    t = get_table(data, "node_prediction", where="", file=file)
    check_keys(t, ["c1_values", "w_values", "l_off_values", "n_grid", "spline", "spline_m"],
               where="[node_prediction]", file=file)
    d = NodePredictionConfig()
    w = "node_prediction"
    npred = NodePredictionConfig(
        c1_values=_int(t, "c1_values", where=w, file=file, default=d.c1_values, minimum=1),
        w_values=_int(t, "w_values", where=w, file=file, default=d.w_values, minimum=1),
        l_off_values=_int(t, "l_off_values", where=w, file=file, default=d.l_off_values,
                          minimum=1),
        n_grid=_int(t, "n_grid", where=w, file=file, default=d.n_grid, minimum=10),
        spline=get_str(t, "spline", where=w, file=file, default=d.spline,
                       choices=["fitted", "table_2_5", "table_2_6"]),
        spline_m=_int(t, "spline_m", where=w, file=file, default=d.spline_m, minimum=2))
    if npred.spline == "fitted" and npred.spline_m not in spline.m:
        raise ProjectError(f"{file}: node_prediction.spline_m = {npred.spline_m} is not one of "
                           f"spline.m = {list(spline.m)}")

    t = get_table(data, "optimal_setup", where="", file=file)
    check_keys(t, ["n_angles", "smoothing", "random_starts", "screen", "seed",
                   "include_table_3_5_start", "include_table_3_4_start",
                   "max_iter", "coarse_angles", "coarse_max_iter", "refine_best",
                   "continuation",
                   "smoothing_study", "surface_angles",
                   "unreachable_penalty"], where="[optimal_setup]",
               file=file)
    d = OptimalSetupConfig()
    w = "optimal_setup"
    opt = OptimalSetupConfig(
        n_angles=_int(t, "n_angles", where=w, file=file, default=d.n_angles, minimum=2),
        smoothing=get_number(t, "smoothing", where=w, file=file, default=d.smoothing,
                             positive=True),
        random_starts=_int(t, "random_starts", where=w, file=file, default=d.random_starts,
                           minimum=0),
        screen=_int(t, "screen", where=w, file=file, default=d.screen, minimum=1),
        seed=_int(t, "seed", where=w, file=file, default=d.seed, minimum=0),
        include_table_3_5_start=_bool(t, "include_table_3_5_start", where=w, file=file,
                                      default=d.include_table_3_5_start),
        include_table_3_4_start=_bool(t, "include_table_3_4_start", where=w, file=file,
                                      default=d.include_table_3_4_start),
        max_iter=_int(t, "max_iter", where=w, file=file, default=d.max_iter, minimum=1),
        coarse_angles=_int(t, "coarse_angles", where=w, file=file, default=d.coarse_angles,
                           minimum=0),
        coarse_max_iter=_int(t, "coarse_max_iter", where=w, file=file,
                             default=d.coarse_max_iter, minimum=1),
        refine_best=_int(t, "refine_best", where=w, file=file, default=d.refine_best,
                         minimum=1),
        continuation=(_numbers(t, "continuation", where=w, file=file,
                               default=d.continuation, positive=True)
                      if t.get("continuation", None) != [] else ()),
        smoothing_study=(_numbers(t, "smoothing_study", where=w, file=file,
                                  default=d.smoothing_study, positive=True)
                         if t.get("smoothing_study", None) != [] else ()),
        surface_angles=_int(t, "surface_angles", where=w, file=file,
                            default=d.surface_angles, minimum=2),
        unreachable_penalty=get_number(t, "unreachable_penalty", where=w, file=file,
                                       default=d.unreachable_penalty, minimum=0.0))
    if opt.coarse_angles == 1:
        raise ProjectError(f"{file}: optimal_setup.coarse_angles = 1 must be 0 (off) or at least "
                           f"2 (it is skipped when not below n_angles)")
    return MuscleConfig(curves=curves, spline=spline, nodes=nodes, node_prediction=npred,
                        optimal_setup=opt, source=str(file))


def load_muscle_config(path: str | Path | None = None) -> MuscleConfig:
    """Read and validate ``MUSCLE.toml`` (the packaged default when ``path`` is None)."""
    path = Path(path) if path is not None else default_muscle_config_path()
    return parse_muscle_config(read_toml(path, what="muscle file"), file=path)
