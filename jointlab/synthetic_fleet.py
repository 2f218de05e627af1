"""A synthetic production fleet: N twin drives with a realistic spread and planted faults.

``jointlab datasets generate --fleet N --seed S --out DIR`` writes::

    DIR/fleet.toml              the fleet file (template, drives, acceptance limits)
    DIR/template/project.toml   the end-of-line test: friction steps, clamp test, ECM swing
    DIR/drives/drive_NN/        one folder per drive: friction.csv, clamp.csv, elastomer.csv
    DIR/drives/drive_NN/truth.json  the drive's true parameters and its planted fault

Each drive is the thesis drive (Tables 5.2, 5.5, 5.7) with its friction (F_vd, F_vs), stiffness
(ECM k1, k2, k3; gearbox k_fs1) and inertias (J_m, J_g, J_l) scaled by ``1 + SPREAD·z``, z
standard normal clipped to ±2.5 (a drive of a good batch is never far out). Three drives carry
planted faults: ``friction_3x`` (F_vd, F_vs × 3: a bearing running dry), ``soft_elastomer``
(k1 × 0.7: a soft elastomer batch) and ``corrupt_log`` (a spreadsheet error value written into
one line of its friction log). The records are short end-of-line versions of the thesis
experiments (Sections 5.1.2, 5.2.1, 5.2.2) so that a drive identifies in seconds.

May import: :mod:`jointlab.synthetic`, :mod:`jointlab.artifacts`, :mod:`sysid`.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

from jointlab.artifacts import write_text
from jointlab.synthetic import CURRENT_NOISE, TORQUE_NOISE, _csv_bytes, _speed_profile
from sysid.friction_models import CoulombViscousFriction
from sysid.models import CubicGearbox, DriveModel
from sysid.simulate import Environment, Sensors, simulate, simulate_cascade, step_sequence

SPREAD = 0.03
FAULTS = ("friction_3x", "soft_elastomer", "corrupt_log")
#: the cell a corrupt log gets, as a spreadsheet export writes it
CORRUPT_CELL = "#VALUE!"
FRICTION_LEVELS = (-30.0, -20.0, -10.0, -5.0, 5.0, 10.0, 20.0, 30.0)
STEP_S = 1.0


def drive_truth(rng: np.random.Generator, fault: str | None) -> DriveModel:
    """A drive of the fleet: the thesis drive with a few % spread, and its fault if any."""
    base = DriveModel(gearbox=CubicGearbox())

    def f() -> float:
        return float(1.0 + SPREAD * np.clip(rng.standard_normal(), -2.5, 2.5))

    fr, k = base.friction, base.ecm
    friction = CoulombViscousFriction(F_vd=fr.F_vd * f(), F_vs=fr.F_vs * f())
    ecm = replace(k, k1=k.k1 * f(), k2=k.k2 * f(), k3=k.k3 * f())
    gearbox = replace(base.gearbox, k_fs1=base.gearbox.k_fs1 * f())
    inertia = {"J_m": base.J_m * f(), "J_g": base.J_g * f(), "J_l": base.J_l * f()}
    if fault == "friction_3x":
        friction = CoulombViscousFriction(F_vd=3 * friction.F_vd, F_vs=3 * friction.F_vs)
    elif fault == "soft_elastomer":
        ecm = replace(ecm, k1=0.7 * ecm.k1)
    return replace(base, friction=friction, ecm=ecm, gearbox=gearbox, **inertia)


def _friction(model: DriveModel, rng):
    """Section 5.2.2 in short: 1 s constant-speed plateaus under the speed loop."""
    sim = simulate_cascade(model, duration=STEP_S * len(FRICTION_LEVELS),
                           omega_ref=step_sequence(list(FRICTION_LEVELS), step_duration=STEP_S),
                           sensors=Sensors(current_noise_std=CURRENT_NOISE), rng=rng)
    return sim.to_frame(extras=True)[["t", "omega_m_ref", "omega_m", "tau_m"]].copy()


def _clamp(model: DriveModel, rng):
    """Section 5.2.1 in short: one 0.25 Hz torque sine with the gearbox output clamped. The
    rig's motor encoder has 20 bits: at 16 the torsion quantum θ_m/N (9.6e-7 rad) times k_fs1
    is half the torque noise, and the quantised regressor scatters k_fs1, k_fs3 by twice their
    σ̂ (errors in variables)."""
    amp, f = 1.05 * 8.0 / model.N, 0.25
    sim = simulate(model, duration=4.0, tau_m=lambda t: amp * np.sin(2 * np.pi * f * t),
                   environment=Environment.clamped(at="gearbox"),
                   sensors=Sensors(encoder_bits=20, current_noise_std=CURRENT_NOISE), rng=rng)
    frame = sim.to_frame(extras=True)[["t", "theta_m", "theta_g", "tau_l"]].copy()
    frame["tau_l"] += rng.normal(0.0, TORQUE_NOISE, len(frame))
    return frame


def _elastomer(frequency_hz: float, cycles: int):
    def make(model: DriveModel, rng):
        """Section 5.1.2 (Fig. 5.3): the lever swung at one frequency, faded in over a cycle.
        The end-of-line rig reads the torsion with a 16-bit encoder: the drive's 12-bit one
        biases k3 by ~0.1 % through the quantised regressor (errors in variables), several σ̂
        of these short records."""
        lever = Environment.lever(mass=2.0, length=0.5)
        amp, f = 8.0 / model.N, frequency_hz
        sim = simulate(model, duration=cycles / f, tau_m=lambda t: amp * np.minimum(
            t * f, 1.0) * np.sin(2 * np.pi * f * t), environment=lever,
                       sensors=Sensors(encoder_bits=16))
        frame = sim.to_frame(extras=True)[["t", "theta_g", "theta_l", "theta_s", "tau_l"]].copy()
        frame["tau_l"] += rng.normal(0.0, TORQUE_NOISE, len(frame))
        return frame
    return make


def _graybox(model: DriveModel, rng):
    """Section 5.2.3 in short: 8 s of the speed-loop square wave of changing amplitude."""
    sim = simulate_cascade(model, duration=8.0, omega_ref=_speed_profile("square"),
                           sensors=Sensors(current_noise_std=CURRENT_NOISE), rng=rng)
    cols = ["t", "omega_m_ref", "theta_m", "omega_m", "tau_m", "theta_l"]
    return sim.to_frame(extras=True)[cols].copy()


#: log file -> (experiment, record maker)
RECORDS: dict[str, tuple[str, Callable]] = {
    "friction.csv": ("friction", _friction),
    "clamp.csv": ("gearbox", _clamp),
    "elastomer_low.csv": ("elastomer", _elastomer(0.2, 5)),
    "elastomer_high.csv": ("elastomer", _elastomer(2.0, 10)),
    "graybox.csv": ("graybox", _graybox),
}

TEMPLATE = """\
# The end-of-line test of one drive (written by jointlab datasets generate --fleet).
name = "eol-test"
description = "End-of-line identification and check of an elastic joint drive"

[drive]
motion = "rotary"
model = "two_mass"
gear_ratio = 100

[drive.motor]
k_t = 0.033
R = 0.69
L = 0.5e-3
V_supply = 24.0
i_max = 4.5
omega_max = 700.0

[experiments.friction]          # Section 5.2.2
kind = "friction_steps"
file = "friction.csv"
models = ["coulomb_viscous"]

[experiments.gearbox]           # Section 5.2.1
kind = "gearbox_clamp"
file = "clamp.csv"
models = ["cubic"]

[experiments.elastomer]         # Section 5.1.2
kind = "elastomer"
file = ["elastomer_low.csv", "elastomer_high.csv"]

[experiments.graybox]           # Section 5.2.3: the inertias
kind = "graybox"
file = "graybox.csv"
start = { J_m = 15.8e-6, J_g = 3.7e-6, J_l = 4.3e-6 }

[design.speed]
phase_margin_deg = 45
overshoot_max = 0.20
settling_time_max_s = 0.100
bandwidth_max_rad_s = 240    # Table 5.8's gains: 215 rad/s nominal, ±3 % inertia spread
zero_rad_s = 100
max_speed_rad_s = 700
sample_time_s = 0.001
gains = { k = 0.00312, i = 0.312 }   # Table 5.8

[design.torque]
bandwidth_rad_s = 30
settling_time_max_s = 0.7
overshoot_max = 0.6
sample_time_s = 0.004
gains = { k = 10, i = 300 }          # Table 5.8

[design.position]
k_p_range = [0.001, 200]
d_p_range = [0.001, 3]       # thesis: 10; sampled at 6 ms with its delay, d_p > 3.16 is unstable
sample_time_s = 0.006
"""

FLEET = """\
# A synthetic fleet of {n} drives (jointlab datasets generate --fleet {n} --seed {seed}).
name = "synthetic-fleet-{seed}"
project = "template/project.toml"

[drives]
glob = "drives/drive_*"

{meta}
# Limits relative to the fleet's nominal value (the median over the identified drives).
[acceptance.params."friction.F_vd"]
relative = 0.5
[acceptance.params."friction.F_vs"]
relative = 0.5
[acceptance.params."elastomer.k1"]
relative = 0.15
[acceptance.params."elastomer.k3"]
relative = 0.15
[acceptance.params."gearbox.k_fs1"]
relative = 0.15

[acceptance.checks]
specs = "all"
"""


def generate_fleet(out: Path, *, n: int, seed: int,
                   progress: Callable[[str], None] = lambda _: None) -> list[Path]:
    """Write the fleet of ``n`` drives (n >= 4: three faults and a good drive) into ``out``."""
    from sysid.errors import ProjectError

    if n < 4:
        raise ProjectError(f"--fleet {n}: a synthetic fleet needs at least 4 drives (three "
                           "planted faults and one good drive)")
    out = Path(out)
    rng = np.random.default_rng([seed, 15])
    faulty = rng.choice(n, size=len(FAULTS), replace=False)
    fault_of = {int(i): f for i, f in zip(faulty, FAULTS, strict=True)}
    written = [write_text(out / "template" / "project.toml", TEMPLATE)]
    meta = []
    for i in range(n):
        name = f"drive_{i + 1:02d}"
        progress(f"fleet: generating {name} ({i + 1}/{n})")
        drive_rng = np.random.default_rng([seed, 15, i])
        fault = fault_of.get(i)
        model = drive_truth(drive_rng, fault)
        folder = out / "drives" / name
        files = {}
        for j, (file, (_, make)) in enumerate(RECORDS.items()):
            frame = make(model, np.random.default_rng([seed, 15, i, j]))
            data = _csv_bytes(frame, gz=False)
            if fault == "corrupt_log" and file == "friction.csv":
                data, line = _corrupt(data, drive_rng)
                files[file] = {"corrupt_line": line, "corrupt_cell": CORRUPT_CELL}
            path = folder / file
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f".{path.name}.tmp")
            tmp.write_bytes(data)
            tmp.replace(path)
            written.append(path)
        truth = {"drive": name, "fault": fault, "spread": SPREAD, "seed": [seed, 15, i],
                 "truth": model.to_dict(), "params": truth_params(model), "files": files}
        written.append(write_text(folder / "truth.json", json.dumps(truth, indent=2) + "\n"))
        batch = 1 + i * 3 // n
        meta.append(f'[drives.meta.{name}]\nserial = "SEA-{seed % 1000:03d}-{i + 1:04d}"\n'
                    f'batch = "B{batch}"\ndate = {_date(i)}\n')
    written.append(write_text(out / "fleet.toml", FLEET.format(n=n, seed=seed,
                                                               meta="\n".join(meta))))
    return written


def truth_params(model: DriveModel) -> dict[str, float]:
    """The fleet's parameter names (``experiment.param``) -> the drive's true value."""
    return {"friction.F_vd": model.friction.F_vd, "friction.F_vs": model.friction.F_vs,
            "gearbox.k_fs1": model.gearbox.k_fs1,
            **{f"graybox.{k}": getattr(model, k) for k in ("J_m", "J_g", "J_l")},
            "graybox.F_vd": model.friction.F_vd, "graybox.F_vs": model.friction.F_vs,
            "gearbox.k_fs3": model.gearbox.k_fs3,
            **{f"elastomer.{k}": getattr(model.ecm, k) for k in ("k1", "k2", "k3", "d1", "d2")}}


def _date(i: int) -> str:
    """Production dates: three drives a day from 1 Dec 2026."""
    return f"2026-12-{1 + i // 3:02d}"


def _corrupt(data: bytes, rng: np.random.Generator) -> tuple[bytes, int]:
    """Replace the torque cell of one data line by a spreadsheet error value."""
    lines = data.split(b"\n")
    line = int(rng.integers(2, len(lines) - 1))  # 1-based file line (header is line 1)
    cells = lines[line - 1].split(b",")
    cells[-1] = CORRUPT_CELL.encode()
    lines[line - 1] = b",".join(cells)
    return b"\n".join(lines), line


__all__ = ["generate_fleet", "drive_truth", "truth_params", "FAULTS"]
