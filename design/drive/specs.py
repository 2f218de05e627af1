"""The loop specs of the cascade, as the project file's ``[design.<loop>]`` tables give them
(docs/interface.md; defaults: the thesis's Table 5.8 and Sections 5.3.1-5.3.3).

Holds :class:`SpeedSpec`, :class:`TorqueSpec` and :class:`PositionSpec` (records: design.json
stores them). Each loop's spec carries its firmware filters
(:class:`design.drive.filters.FirmwareFilter`, designed at the loop's sample time); a loop
without filters writes no ``filters`` key, so its JSON is the one written before filters
existed. May import :mod:`design.drive.filters` and :mod:`sysid.serial`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from design.drive.filters import FirmwareFilter, filters_from_table
from sysid.serial import Record

__all__ = ["SpeedSpec", "TorqueSpec", "PositionSpec"]


def _get(table: Mapping[str, Any], key: str, default: Any) -> Any:
    v = table.get(key, default)
    return default if v is None else v


class _Filtered:
    """The ``filters`` field of a loop's spec: written only when there are filters."""

    def to_dict(self) -> dict[str, Any]:
        d = super().to_dict()  # type: ignore[misc]
        if not self.filters:  # type: ignore[attr-defined]
            del d["filters"]
        return d


def _filters(table: Mapping[str, Any], T: float, loop: str) -> tuple[FirmwareFilter, ...]:
    return filters_from_table(table.get("filters", []), sample_time_s=T,
                              where=f"[design.{loop}]")


def _range(v: Any) -> tuple[float, float]:
    lo, hi = v
    return float(lo), float(hi)


@dataclass(frozen=True)
class SpeedSpec(_Filtered, Record):
    """Speed-loop specs of Section 5.3.1 (defaults: the thesis's values).

    ``speed_step_rad_s`` is the reference step of the initial-value check ``k ω_step <= u_max``
    (30 rad/s: the step of Fig. 5.12); ``max_speed_rad_s`` that of the final-value check
    ``ω_max/G_ω(0) <= u_max`` (700 rad/s, Table 5.8 footnote 8). ``delay_samples`` is the
    computation delay of the discrete loop; ``filters`` the firmware filters on the PI's
    output (docs/design.md, "Firmware filters").
    """

    phase_margin_deg: float = 45.0
    overshoot_max: float = 0.20
    settling_time_max_s: float = 0.100
    bandwidth_max_rad_s: float = 200.0
    zero_rad_s: float = 100.0
    sample_time_s: float = 1e-3
    max_speed_rad_s: float = 700.0
    speed_step_rad_s: float = 30.0
    delay_samples: int = 1
    #: the smaller of the upper and lower gain margins, dB; max |S| (2.0 is 6 dB): model and
    #: measured loops (docs/frequency_response.md)
    gain_margin_min_db: float | None = 6.0
    modulus_margin_max: float | None = 2.0
    filters: tuple[FirmwareFilter, ...] = ()

    @classmethod
    def from_table(cls, table: Mapping[str, Any]) -> SpeedSpec:
        d = cls()
        kw: dict[str, Any] = {f: float(_get(table, f, getattr(d, f))) for f in (
            "phase_margin_deg", "overshoot_max", "settling_time_max_s", "bandwidth_max_rad_s",
            "zero_rad_s", "sample_time_s", "max_speed_rad_s", "speed_step_rad_s",
            "gain_margin_min_db", "modulus_margin_max")}
        return cls(**kw, filters=_filters(table, kw["sample_time_s"], "speed"))


@dataclass(frozen=True)
class TorqueSpec(_Filtered, Record):
    """Torque-loop specs of Section 5.3.2: ``-3 dB`` bandwidth ``bandwidth_rad_s`` within
    ``±bandwidth_tolerance`` (relative), settling time, overshoot, optional phase margin, the
    load case the loop is designed on, the 4 ms sample time (4x the speed loop) and the
    firmware ``filters`` on the torque PI's output."""

    bandwidth_rad_s: float = 30.0
    bandwidth_tolerance: float = 0.2
    settling_time_max_s: float = 0.5
    overshoot_max: float = 0.0
    phase_margin_deg: float | None = None
    sample_time_s: float = 4e-3
    load: str = "clamped"
    delay_samples: int = 1
    #: as the speed loop's; no max |S| by default: Table 5.8's torque PI has a 26 deg phase
    #: margin, so max |S| >= 1/(2 sin 13 deg) = 2.2 (the thesis sets no torque margin)
    gain_margin_min_db: float | None = 6.0
    modulus_margin_max: float | None = None
    filters: tuple[FirmwareFilter, ...] = ()

    @classmethod
    def from_table(cls, table: Mapping[str, Any]) -> TorqueSpec:
        d = cls()
        kw: dict[str, Any] = {f: float(_get(table, f, getattr(d, f))) for f in (
            "bandwidth_rad_s", "bandwidth_tolerance", "settling_time_max_s", "overshoot_max",
            "sample_time_s")}
        for f in ("phase_margin_deg", "gain_margin_min_db", "modulus_margin_max"):
            if table.get(f) is not None:
                kw[f] = float(table[f])
        kw["load"] = str(table.get("load", d.load))
        return cls(**kw, filters=_filters(table, kw["sample_time_s"], "torque"))


@dataclass(frozen=True)
class PositionSpec(_Filtered, Record):
    """Position PD ranges of Table 5.8 (``k_p`` 0.001…200 N·m/rad, ``d_p`` 0.001…10
    N·m·s/rad) that must be stable, the 6 ms sample time of Section 5.3.3, the
    computation delay of the sampled PD (samples of its own period) and the firmware
    ``filters`` on the PD's output (the torque demand)."""

    k_p_range: tuple[float, float] = (0.001, 200.0)
    d_p_range: tuple[float, float] = (0.001, 10.0)
    sample_time_s: float = 6e-3
    delay_samples: int = 1
    filters: tuple[FirmwareFilter, ...] = ()

    @classmethod
    def from_table(cls, table: Mapping[str, Any]) -> PositionSpec:
        d = cls()
        T = float(table.get("sample_time_s", d.sample_time_s))
        return cls(k_p_range=_range(table.get("k_p_range", d.k_p_range)),
                   d_p_range=_range(table.get("d_p_range", d.d_p_range)),
                   sample_time_s=T, filters=_filters(table, T, "position"))
