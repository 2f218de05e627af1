"""Plateaus judged against the noise of the run (Section 5.2.2, eq. (5.7)), issue 10 item 5.

A concatenated raw steady-state log of the RViM lead-screw drive 1 (Mablekos-Alexiou, da Cruz,
Bergeles, T-RO 2021; bundled in datasets/real/rvim_friction) has runs at ±2 rpm whose speed
noise (std 0.25 rad/s, an encoder-quantised EPOS speed) is larger than their mean (0.22 rad/s),
though no sample changes sign. A fixed "|mean| ≥ 3·std" rule dropped them, and with them the
Stribeck region at low speed.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sysid.data import Log, load_log
from sysid.plateaus import detect_plateaus

DRIVE1 = Path(__file__).resolve().parents[1] / "datasets" / "real" / "rvim_friction" / "driveNo1"


def _rpm(path: Path) -> float:
    return -float(path.stem[1:]) if path.stem.startswith("n") else float(path.stem)


def concatenated_log(tmp_path: Path, *, reference: bool) -> Path:
    """The 32 steady-state runs of drive 1, -200 … 200 rpm, appended into one raw log."""
    files = sorted((DRIVE1 / "steady_state").glob("*.csv"), key=_rpm)
    assert len(files) == 32, "the bundled rvim_friction data set is incomplete"
    parts, t0 = [], 0.0
    for f in files:
        run = pd.read_csv(f)
        t = run["t_s"].to_numpy()
        part = pd.DataFrame({"t": t + t0, "omega_m": run["w_motor_avg_rad_s"],
                             "tau_m": run["tau_motor_avg_Nm"]})
        if reference:
            part["omega_m_ref"] = _rpm(f) * math.pi / 30
        parts.append(part)
        t0 += t[-1] + float(np.mean(np.diff(t)))
    path = tmp_path / ("with_ref.csv" if reference else "raw.csv")
    pd.concat(parts).to_csv(path, index=False, float_format="%.9g")
    return path


@pytest.mark.parametrize("reference", [True, False], ids=["omega_m_ref", "speed_only"])
def test_slow_runs_of_a_raw_log_are_kept_and_the_stribeck_region_appears(tmp_path, reference):
    # the sampling interval is 6.4 ms at 200 rpm and 128 ms at 2 rpm: the tolerance is raised,
    # as a user of this log must
    log = load_log(concatenated_log(tmp_path, reference=reference), kind="friction_steps",
                   sampling_tolerance=100.0)
    table = detect_plateaus(log)
    assert len(table) == 32 and table.dropped == (), table.dropped
    w, tau = table.omega_array, table.tau_array
    se = np.asarray(table.tau_se, dtype=float)
    order = np.argsort(w)

    # one plateau per run, at the run's mean speed: the settled 60 % of a run against all of its
    # samples agree within half a quantum of the EPOS speed (1 rpm = 0.105 rad/s)
    per_file = pd.read_csv(DRIVE1 / "friction_map.csv").sort_values("w_mean_rad_s")
    assert np.allclose(w[order], per_file["w_mean_rad_s"], atol=0.05)
    slow = np.abs(w) <= 1.4
    assert slow.sum() == 4 and np.abs(w[slow]).min() < 0.25

    for side in (w > 0, w < 0):
        mag = np.abs(tau[side])
        k_min = int(np.argmin(mag))
        # Stribeck: |τ| falls from the slow runs to a minimum at a few rad/s, then rises
        low = side & slow
        excess = np.abs(tau[low]).mean() - mag[k_min]
        se_excess = math.hypot(math.sqrt(np.sum(se[low] ** 2)) / low.sum(), se[side][k_min])
        assert excess > 2.0 * se_excess, (excess, se_excess)
        assert 2.0 < abs(w[side][k_min]) < 8.0
        assert np.abs(tau[side]).max() > mag[k_min]


def _log(t, omega, tau):
    return Log.from_arrays(t=t, signals={"omega_m": omega, "tau_m": tau,
                                         "omega_m_ref": np.full(t.size, 1.0)})


def test_quantised_slow_run_with_noise_above_its_mean_is_kept(rng):
    # true speed 0.2 rad/s read through a speed quantum of 1.53 rad/s (12-bit encoder at 1 kHz):
    # samples are 0 or 1.53, std ≈ 0.5 > mean, and never negative
    t = np.arange(4000) * 1e-3
    angle_counts = np.floor(0.2 * t / (2 * np.pi / 4096) + rng.uniform(0, 1))
    omega = np.r_[0.0, np.diff(angle_counts)] * (2 * np.pi / 4096) / 1e-3
    assert omega.std() > omega.mean() and omega.min() >= 0.0
    tab = detect_plateaus(_log(t, omega, 0.004 + 1e-4 * rng.standard_normal(t.size)))
    assert len(tab) == 1 and tab.omega[0] == pytest.approx(0.2, abs=0.02)


def test_run_that_changes_sign_after_settling_is_dropped(rng):
    # a slow oscillation through zero: its Coulomb term flips, eq. (5.7) does not hold
    t = np.arange(4000) * 1e-3
    omega = 0.3 + np.sin(2 * np.pi * 2.0 * t) + 0.01 * rng.standard_normal(t.size)
    with pytest.raises(Exception, match="no constant-speed plateau"):
        detect_plateaus(_log(t, omega, np.sign(omega) * 0.004))
    # a run at 2 rad/s whose mean is far from zero, but that reverses for 0.1 s after settling
    omega = 2.0 + 0.01 * rng.standard_normal(t.size)
    omega[3000:3100] = -0.5
    with pytest.raises(Exception, match="no constant-speed plateau"):
        detect_plateaus(_log(t, omega, np.sign(omega) * 0.004))
    omega[3000:3100] = 2.0
    assert len(detect_plateaus(_log(t, omega, np.sign(omega) * 0.004))) == 1


def test_the_reason_for_a_sign_change_is_reported(rng):
    t = np.arange(8000) * 1e-3
    omega = np.r_[np.full(4000, 2.0), np.full(4000, 3.0)] + 0.01 * rng.standard_normal(t.size)
    omega[3000:3100] = -0.5
    ref = np.r_[np.full(4000, 2.0), np.full(4000, 3.0)]
    tab = detect_plateaus(Log.from_arrays(t=t, signals={
        "omega_m": omega, "tau_m": np.sign(omega) * 0.004, "omega_m_ref": ref}))
    assert len(tab) == 1 and tab.omega[0] == pytest.approx(3.0, abs=0.01)
    assert len(tab.dropped) == 1 and "changes sign after settling" in tab.dropped[0]


def test_run_at_zero_speed_is_dropped_as_not_significant(rng):
    t = np.arange(4000) * 1e-3
    omega = 0.05 * rng.standard_normal(t.size)
    ref = np.r_[np.zeros(2000), np.full(2000, 2.0)]
    omega[2000:] += 2.0
    tab = detect_plateaus(Log.from_arrays(t=t, signals={
        "omega_m": omega, "tau_m": np.full(t.size, 0.004), "omega_m_ref": ref}))
    assert len(tab) == 1 and any("not significantly away from zero" in d for d in tab.dropped)
