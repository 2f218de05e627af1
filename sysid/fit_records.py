"""Typed records of what the fits produce besides their :class:`~sysid.results.FitResult`.

The kind-specific parts of an ``identified.json`` entry (:mod:`sysid.identified`), each a frozen
:class:`sysid.serial.Record` with ``from_dict(to_dict(x)) == x``:

* :class:`ValidationFit`: the fit percent of a fitted model on one validation record (ECM);
* :class:`SignalPair`, :class:`ValidationRun`: a free-run validation of the gray-box model with
  its decimated measured and simulated signals (the Fig. 5.7 overlays);
* :class:`GrayboxStart`: the gray-box fit's starting values and where they came from;
* :class:`CrossTest`: the IDIM estimate on another log (``Script_IDIM_LS_CTV.m``);
* :class:`EMPSSummary`: the closed-loop EMPS run with the identified parameters;
* :class:`ECMDiscretisationCheck`: how well the firmware's discrete ECM reproduces ECM(s);
* :class:`HysteresisLoop`, :class:`FrequencyResponseBand`: the ECM fit's Fig. 5.3 loops and its
  ECM(jω) with the uncertainty band.

The plateau table of a friction experiment is :class:`sysid.plateaus.PlateauTable`. Imports only
:mod:`sysid.serial`.
"""

from __future__ import annotations

from dataclasses import dataclass

from sysid.serial import Record

__all__ = ["ValidationFit", "SignalPair", "ValidationRun", "GrayboxStart", "CrossTest",
           "EMPSSummary", "ECMDiscretisationCheck", "HysteresisLoop", "FrequencyResponseBand"]


@dataclass(frozen=True)
class ValidationFit(Record):
    """``fit_percent`` (output → NRMSE fit %, :func:`sysid.results.fit_percent`) on ``file``."""

    file: str
    fit_percent: dict[str, float]


@dataclass(frozen=True)
class SignalPair(Record):
    """Measured and simulated samples of one output (same length, decimated)."""

    measured: tuple[float, ...]
    simulated: tuple[float, ...]


@dataclass(frozen=True)
class ValidationRun(Record):
    """A free-run simulation of the fitted model on one validation record: the fit per output,
    their mean, and the decimated time ``t`` with each output's :class:`SignalPair`."""

    file: str
    fit_percent: dict[str, float]
    fit_percent_mean: float
    t: tuple[float, ...]
    signals: dict[str, SignalPair]


@dataclass(frozen=True)
class GrayboxStart(Record):
    """The gray-box fit's starting values λ₀ and the sources of the friction and the held ECM."""

    values: dict[str, float]
    friction_from: str
    ecm_from: str


@dataclass(frozen=True)
class CrossTest(Record):
    """The fitted IDIM θ on another log with the same processing: condition number of the
    decimated Φ, ‖y − Φθ̂‖, 100·‖y − Φθ̂‖/‖y‖, MATLAB ``std`` of the error, the NRMSE fit and
    the number of decimated samples."""

    file: str
    cond: float
    error_norm: float
    relative_error_percent: float
    std_error: float
    fit_percent: float
    n_decimated: int


@dataclass(frozen=True)
class EMPSSummary(Record):
    """A closed-loop EMPS run (:func:`sysid.emps.simulate_emps`): relative errors (%) of
    position, velocity, acceleration and force, the parameters and settings used, samples,
    saturated samples and samples ending at rest."""

    source: str
    relative_errors_percent: dict[str, float]
    params: dict[str, float]
    settings: dict[str, object]
    n_samples: int
    n_saturated: int
    n_stuck: int


@dataclass(frozen=True)
class ECMDiscretisationCheck(Record):
    """How well the firmware's estimator :class:`sysid.firmware.DiscreteECM` (Tustin at the
    torque-loop period) reproduces the fitted ``ECM(s)``.

    ``num``/``den``: the estimator's transfer function in z, highest power first,
    ``den[0] = 1``. ``max_relative_error`` is ``max |ECM_d(e^{jωT}) − ECM(jω)| / |ECM(jω)|`` over
    ``band_rad_s`` (the band the records excite); ``max_relative_error_to_omega`` the same from 0
    up to ``omega_check_rad_s`` (a tenth of the Nyquist frequency π/T).
    ``estimator_coefficient_difference``: largest absolute difference of the normalised
    coefficients of the estimator's state-space recursion (what ``DiscreteECM.step`` runs)
    against its transfer function.
    """

    num: tuple[float, ...]
    den: tuple[float, ...]
    dt: float
    method: str
    band_rad_s: tuple[float, float]
    max_relative_error: float
    omega_check_rad_s: float
    max_relative_error_to_omega: float
    estimator_coefficient_difference: float


@dataclass(frozen=True)
class HysteresisLoop(Record):
    """One record's torsion–torque loop (Fig. 5.3), decimated: time ``t`` (s), torsion
    ``theta_s`` (rad), the measured and the ECM model's torque (N·m)."""

    file: str
    t: tuple[float, ...]
    theta_s: tuple[float, ...]
    tau_measured: tuple[float, ...]
    tau_model: tuple[float, ...]


@dataclass(frozen=True)
class FrequencyResponseBand(Record):
    """``|ECM(jω)|`` and its phase on ``omega_rad_s`` with the ±``n_sigma``·σ band from the
    parameter covariance (delta method; the band fields are None without a covariance)."""

    omega_rad_s: tuple[float, ...]
    magnitude: tuple[float, ...]
    phase_deg: tuple[float, ...]
    n_sigma: float
    magnitude_lower: tuple[float, ...] | None = None
    magnitude_upper: tuple[float, ...] | None = None
    phase_lower_deg: tuple[float, ...] | None = None
    phase_upper_deg: tuple[float, ...] | None = None
    relative_sigma_magnitude: tuple[float, ...] | None = None
    sigma_phase_deg: tuple[float, ...] | None = None
