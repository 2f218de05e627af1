"""The bundled synthetic data sets, generated deterministically from the drive twin.

``jointlab datasets generate [--out DIR]`` writes every log of the default project
(``datasets/thesis_drive/``) with a sidecar JSON of the true parameters and the generating
settings. The truth is the thesis drive (Tables 5.2, 5.4–5.7) and each record follows the
experiment the thesis describes; ``datasets/README.md`` is the datasheet. Every random number
comes from one seeded generator per record, so a rerun reproduces the same numbers.

Numbers are written to :data:`FLOAT_FORMAT`'s 8 significant digits (a relative step of at most
1e-7). The simulation's round-off differs between BLAS builds and CPUs (SIMD paths, fused
multiply-adds) by ~1e-15 relative: rounding to 8 digits absorbs that except for the rare value
that lies within round-off of a rounding boundary, which then moves by one step. What a rerun
reproduces on any machine is therefore every value to one unit in its 8th digit and every
sidecar field but the byte hash (``tests/test_synthetic.py``). 8 digits lie far below every
sensor's resolution and noise (12-bit encoder 1.5e-3 rad, current 0.01 A, torque 0.01 N·m).

May import: :mod:`jointlab.artifacts`, :mod:`sysid` (data, models, simulate, frequency),
:mod:`design.drive.plant` and :mod:`design.drive.sampled` (the speed sweep's plant and PI).
"""

from __future__ import annotations

import gzip
import hashlib
import io
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from jointlab.artifacts import write_text
from jointlab.paths import REPO_ROOT
from sysid.firmware import Cascade
from sysid.models import CubicGearbox, DriveModel
from sysid.simulate import Environment, Sensors, simulate, simulate_cascade, step_sequence

DEFAULT_OUT = REPO_ROOT / "datasets" / "thesis_drive"
FLOAT_FORMAT = "%.8g"  #: 8 significant digits: see the module docstring
SEED = 5_2_2013  # Section 5.2, the drive of Paskarbeit et al. (2013)

#: output torque sensor noise (N·m) of the elastomer and clamp tests; motor current noise (A)
TORQUE_NOISE = 0.01
CURRENT_NOISE = 0.01


@dataclass(frozen=True)
class BundledLog:
    """One bundled log: file name, what it is for, and how it is made."""

    name: str
    purpose: str
    make: Callable[[np.random.Generator], tuple[pd.DataFrame, dict]]


def truth() -> DriveModel:
    """The drive that generates every record: Table 5.7 inertias and friction, Table 5.2 ECM,
    Table 5.5 cubic gearbox."""
    return DriveModel(gearbox=CubicGearbox())


def _frame(sim, columns: list[str]) -> pd.DataFrame:
    frame = sim.to_frame(extras=True)
    return frame[columns].copy()


def _friction_steps(rng):
    """Section 5.2.2, Fig. 5.6: 2.5 s constant-speed steps from −30 to 30 rad/s, speed loop."""
    levels = [-30, -25, -20, -15, -10, -7.5, -5, -2.5, 2.5, 5, 7.5, 10, 15, 20, 25, 30]
    model = truth()
    sim = simulate_cascade(model, duration=2.5 * len(levels),
                           omega_ref=step_sequence(levels, step_duration=2.5),
                           sensors=Sensors(current_noise_std=CURRENT_NOISE), rng=rng)
    frame = _frame(sim, ["t", "omega_m_ref", "omega_m", "tau_m"])
    return frame, {"levels_rad_s": levels, "step_duration_s": 2.5, "loop": "speed PI at 1 ms "
                   "(Table 5.8) with friction feed-forward", "current_noise_A": CURRENT_NOISE}


def _gearbox_clamp(rng):
    """Section 5.2.1: motor and gearbox with the gearbox output clamped, torques in ±8 N·m."""
    model = truth()
    duration, f = 20.0, 0.1
    amp = 8.0 / model.N  # motor torque for ±8 N·m at the output (friction makes it a bit less)
    # The clamp rig reads the motor angle with a 16-bit encoder: the drive's 12-bit one quantises
    # the torsion θ_m/N to 1.5e-5 rad (1 % of its range), which as an error in the regressor
    # biases the cubic coefficient by 4 % (docs/identification_friction_stiffness.md).
    sim = simulate(model, duration=duration, tau_m=lambda t: amp * 1.05 * np.sin(
        2 * np.pi * f * t), environment=Environment.clamped(at="gearbox"),
                   sensors=Sensors(encoder_bits=16, current_noise_std=CURRENT_NOISE), rng=rng)
    frame = _frame(sim, ["t", "theta_m", "theta_g", "tau_l"])
    frame["tau_l"] += rng.normal(0.0, TORQUE_NOISE, len(frame))
    return frame, {"input": f"motor torque {1.05 * amp:.4g} N·m · sin(2π·{f} Hz·t)",
                   "clamp": "gearbox output", "torque_sensor_noise_Nm": TORQUE_NOISE,
                   "motor_encoder_bits": 16}


def _elastomer(frequency_hz: float, cycles: int):
    def make(rng):
        """Section 5.1.2, Fig. 5.3: a lever with a mass swung at low or high frequency; the
        output torque is the torque computed about the pivot (an ideal sensor plus noise)."""
        model = truth()
        lever = Environment.lever(mass=2.0, length=0.5)
        duration = cycles / frequency_hz
        amp = 8.0 / model.N
        ramp = 1.0 / frequency_hz  # fade in over one cycle: no start-up transient
        sim = simulate(model, duration=duration,
                       tau_m=lambda t: amp * np.minimum(t / ramp, 1.0) * np.sin(
                           2 * np.pi * frequency_hz * t), environment=lever)
        frame = _frame(sim, ["t", "theta_g", "theta_l", "theta_s", "tau_l"])
        frame["tau_l"] += rng.normal(0.0, TORQUE_NOISE, len(frame))
        return frame, {"frequency_hz": frequency_hz, "cycles": cycles,
                       "lever": lever.to_dict(), "input": f"motor torque {amp:.3g} N·m sine",
                       "torque_sensor_noise_Nm": TORQUE_NOISE}
    return make


def _speed_profile(kind: str):
    """Periodic speed references of the gray-box records (Section 5.2.3)."""
    levels = np.array([5.0, 12.0, 20.0, 30.0, 8.0, 25.0, 15.0, 3.0, 18.0, 28.0])

    def square(t):
        # a 0.5 Hz square wave whose amplitude changes every period: the friction's viscous and
        # Coulomb parts are only separable when |ω| takes several values
        amp = levels[np.floor(np.asarray(t) / 2.0).astype(int) % levels.size]
        return amp * np.sign(np.sin(2 * np.pi * 0.5 * t)) + 3.0 * np.sin(2 * np.pi * 3.0 * t)

    def sines(t):
        return 15.0 * np.sin(2 * np.pi * 0.8 * t) + 8.0 * np.sin(2 * np.pi * 4.1 * t)

    def chirp(t):
        return 25.0 * np.sin(2 * np.pi * (0.2 + 0.15 * t) * t)

    return {"square": square, "sines": sines, "chirp": chirp}[kind]


def _graybox(kind: str, duration: float):
    def make(rng):
        model = truth()
        sim = simulate_cascade(model, duration=duration, omega_ref=_speed_profile(kind),
                               sensors=Sensors(current_noise_std=CURRENT_NOISE), rng=rng)
        # the free load side barely twists the elastomer (below one encoder count), so the
        # torsion is not logged; the output encoder is
        frame = _frame(sim, ["t", "omega_m_ref", "theta_m", "omega_m", "tau_m", "theta_l"])
        return frame, {"reference": kind, "duration_s": duration, "loop": "speed PI at 1 ms",
                       "current_noise_A": CURRENT_NOISE}
    return make


def _cascade(rng):
    """Section 5.4.1, Fig. 5.16: PD position control of the lever tracking ±0.4 rad steps."""
    model = truth()
    lever = Environment.lever(mass=1.0, length=0.3)
    ref = step_sequence([0.4, -0.4, 0.4, -0.4, 0.4, -0.4, 0.4, -0.4], step_duration=1.25)
    cascade = Cascade(k_p=10.0, d_p=0.5)  # d_p = 0.1 (Section 5.4.1) rings for > 10 s here
    sim = simulate_cascade(model, duration=10.0, theta_ref=ref, cascade=cascade,
                           environment=lever,
                           sensors=Sensors(current_noise_std=CURRENT_NOISE), rng=rng)
    frame = _frame(sim, ["t", "theta_l_ref", "tau_des", "omega_m_ref", "theta_m", "omega_m",
                         "tau_m", "theta_s", "theta_l"])
    frame = frame.rename(columns={"theta_l_ref": "theta_ref"})
    return frame, {"cascade": cascade.to_dict(), "reference": "±0.4 rad steps of 1.25 s",
                   "lever": lever.to_dict()}


#: the speed sweep: firmware speed PI (Table 5.8), multisine on its output (N·m), noise of the
#: backward-difference speed (rad/s; a 12-bit encoder count over 1 ms is 1.5 rad/s, uniform:
#: 0.44 rad/s std)
SWEEP_GAINS = {"k": 0.00312, "i": 0.312}
SWEEP = {"period_s": 0.5, "periods": 6, "band_hz": (2.0, 450.0), "lines": "all",
         "amplitude": 0.06, "phases": "schroeder", "speed_noise_rad_s": 0.44,
         "transient_periods": 1}


#: the flexible encoder coupling of datasets/examples/encoder_resonance: antiresonance and
#: resonance (Hz) with their damping ratios, unit DC gain
ENCODER_COUPLING = {"antiresonance_hz": 153.0, "zeta_antiresonance": 0.06,
                    "resonance_hz": 170.0, "zeta_resonance": 0.03}


def encoder_coupling():
    """``θ_encoder/θ_motor`` of :data:`ENCODER_COUPLING` (a python-control StateSpace)."""
    import control as ct

    c = ENCODER_COUPLING
    wz, wp = 2 * np.pi * c["antiresonance_hz"], 2 * np.pi * c["resonance_hz"]
    return ct.ss(ct.tf([1 / wz**2, 2 * c["zeta_antiresonance"] / wz, 1],
                       [1 / wp**2, 2 * c["zeta_resonance"] / wp, 1]))


def speed_sweep(rng, *, coupling: bool = False) -> tuple[pd.DataFrame, dict]:
    """A ``frequency_response`` experiment of the speed loop (issue 20): the twin's linear
    speed plant (motor torque to motor angle, :func:`design.drive.plant.speed_plant` of the
    truth, free load; with ``coupling``, read through :func:`encoder_coupling`) closed by the
    firmware's speed PI at 1 ms with one sample of compute delay and the backward-difference
    speed (:func:`sysid.frequency.closedloop.simulate_closed_loop`), a Schroeder multisine
    added to the PI's output; logged: the command ``u`` (N·m), the speed the PI reads
    ``omega_m`` and the excitation ``u_exc``."""
    import control as ct

    from design.drive.plant import PIGains, speed_plant
    from design.drive.sampled import discrete_pi
    from sysid.frequency.closedloop import simulate_closed_loop
    from sysid.frequency.excitation import multisine

    T = 1e-3
    exc = multisine(sample_time=T, period_s=SWEEP["period_s"], band=SWEEP["band_hz"],
                    lines=SWEEP["lines"], periods=SWEEP["periods"],
                    amplitude=SWEEP["amplitude"], phases=SWEEP["phases"])
    angle = ct.series(speed_plant(truth(), load="free"), ct.ss([[0.0]], [[1.0]], [[1.0]],
                                                               [[0.0]]))
    if coupling:
        angle = ct.series(angle, encoder_coupling())
    log = simulate_closed_loop(angle, discrete_pi(PIGains(**SWEEP_GAINS), T), sample_time=T,
                               excitation=exc.values, feedback="backward_difference",
                               noise_std=SWEEP["speed_noise_rad_s"],
                               seed=int(rng.integers(2**31)))
    frame = pd.DataFrame({"t": log.t, "u": log.u, "omega_m": log.y, "u_exc": log.u_exc})
    return frame, {**SWEEP, "loop": "speed", "gains": SWEEP_GAINS, "sample_time_s": T,
                   "crest_factor": exc.info.crest_factor,
                   "encoder_coupling": ENCODER_COUPLING if coupling else None}


RECORDS: tuple[BundledLog, ...] = (
    BundledLog("friction_steps.csv.gz", "friction identification (Section 5.2.2, Fig. 5.6)",
           _friction_steps),
    BundledLog("gearbox_clamp.csv.gz", "gearbox torsional stiffness (Section 5.2.1, Table 5.5)",
           _gearbox_clamp),
    BundledLog("elastomer_low.csv.gz", "ECM hysteresis, low frequency (Section 5.1.2, Fig. 5.3a)",
           _elastomer(0.2, 10)),
    BundledLog("elastomer_high.csv.gz", "ECM hysteresis, high frequency (Fig. 5.3b)",
           _elastomer(2.0, 10)),
    BundledLog("graybox_estimation.csv.gz", "gray-box estimation (Section 5.2.3)",
           _graybox("square", 20.0)),
    BundledLog("graybox_validation_1.csv.gz", "gray-box validation data 1 (Fig. 5.7a)",
           _graybox("sines", 15.0)),
    BundledLog("graybox_validation_2.csv.gz", "gray-box validation data 2 (Fig. 5.7b)",
           _graybox("chirp", 15.0)),
    BundledLog("cascade_pd.csv.gz", "closed-loop cascade with PD position control (Fig. 5.16)",
           _cascade),
    BundledLog("speed_sweep.csv.gz", "frequency response of the closed speed loop (issue 20: "
               "measured margins)", speed_sweep),
)


def _csv_bytes(frame: pd.DataFrame, gz: bool) -> bytes:
    text = frame.to_csv(index=False, float_format=FLOAT_FORMAT, lineterminator="\n")
    data = text.encode("utf-8")
    if gz:
        buf = io.BytesIO()
        # mtime=0 and no file name: the archive bytes depend only on the content
        with gzip.GzipFile(fileobj=buf, mode="wb", mtime=0, filename="") as fh:
            fh.write(data)
        data = buf.getvalue()
    return data


#: the bundled example projects' logs (datasets/examples/<name>/), made like RECORDS
EXAMPLES: dict[str, tuple[BundledLog, ...]] = {
    "encoder_resonance": (BundledLog(
        "speed_sweep.csv.gz", "frequency response of the closed speed loop, the encoder read "
        "through a flexible coupling the model lacks (datasets/examples/encoder_resonance)",
        lambda rng: speed_sweep(rng, coupling=True)),),
}
EXAMPLES_OUT = REPO_ROOT / "datasets" / "examples"


def generate(out: Path | None, *, progress: Callable[[str], None] = lambda _: None
             ) -> list[Path]:
    """Write every record and its sidecar JSON into ``out`` (default: the bundled folder) and
    the example projects' logs into ``out/examples/<name>/`` (default: datasets/examples)."""
    examples = Path(out) / "examples" if out is not None else EXAMPLES_OUT
    out = Path(out) if out is not None else DEFAULT_OUT
    written = _write(out, RECORDS, progress)
    for name, records in EXAMPLES.items():
        written += _write(examples / name, records, progress)
    return written


def _write(out: Path, records: tuple[BundledLog, ...], progress) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for i, record in enumerate(records):
        progress(f"generating {record.name}")
        rng = np.random.default_rng([SEED, i])
        frame, settings = record.make(rng)
        data = _csv_bytes(frame, record.name.endswith(".gz"))
        path = out / record.name
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_bytes(data)
        tmp.replace(path)
        sidecar = {
            "file": record.name, "purpose": record.purpose,
            "sha256": hashlib.sha256(data).hexdigest(),
            "n_samples": len(frame),
            "sample_time_s": float(frame["t"].iloc[1] - frame["t"].iloc[0]),
            "columns": {c: _unit(c) for c in frame.columns},
            "truth": truth().to_dict(), "settings": settings,
            "seed": [SEED, i], "float_format": FLOAT_FORMAT,
            "generator": "jointlab.synthetic (jointlab datasets generate)",
        }
        side = out / (record.name.split(".csv")[0] + ".json")
        write_text(side, json.dumps(sidecar, indent=2, sort_keys=False) + "\n")
        written += [path, side]
    return written


def _unit(name: str) -> str:
    from sysid.data import si_unit

    return si_unit(name)
