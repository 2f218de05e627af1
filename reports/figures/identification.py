"""Identification figures: friction (Fig. 5.6), gearbox stiffness, ECM hysteresis (Fig. 5.3) and
frequency response, gray-box validation overlays (Fig. 5.7).

Each drawer takes the typed result objects of :mod:`sysid.identified` (an experiment, or a piece
of it: a :class:`~sysid.fit_records.HysteresisLoop`, a :class:`~sysid.fit_records.ValidationRun`)
and draws what the identification stored; the model curves are the fitted models' own equations
(:mod:`sysid.friction_models`, the gearboxes of :mod:`sysid.models`) on a drawing grid. A
drawer that is given nothing to draw raises :class:`reports.figures.NoData`.

May import: numpy, :mod:`reports.figures`, :mod:`sysid.fit_records`,
:mod:`sysid.friction_models` and the standard library.
"""

from __future__ import annotations

import math

import numpy as np

from reports.figures import NoData, text
from sysid.fit_records import FrequencyResponseBand, HysteresisLoop, ValidationRun
from sysid.friction_models import FRICTION_MODELS

# ---- friction (Fig. 5.6(b)) ----------------------------------------------------------------


def draw_friction(ax, experiment) -> None:
    """Fig. 5.6(b): plateau means (stars, dashed, ±SE) and each model's friction curve; the
    selected model in black, the others in grey (eqs. (5.7)–(5.9))."""
    plateaus = getattr(experiment, "plateaus", None)
    if plateaus is None or len(plateaus) == 0:
        raise NoData("no plateau points")
    w, t = plateaus.omega_array, plateaus.tau_array
    order = np.argsort(w)
    wa, ta = w[order], t[order]
    ax.plot(wa, ta, "--", color="0.45", lw=0.8, zorder=2)
    if plateaus.tau_se:  # unknown standard errors are drawn as zero-length bars
        se = np.array([0.0 if s is None else s for s in plateaus.tau_se], dtype=float)
        ax.errorbar(wa, ta, yerr=se[order], fmt="none", ecolor="0.3", lw=0.8, capsize=2,
                    zorder=3)
    ax.plot(wa, ta, "*", color="#1f4e79", ms=7, label="plateau means (5.7)", zorder=4)
    grid = np.linspace(min(wa.min(), 0.0), max(wa.max(), 0.0), 801)
    grid = grid[grid != 0.0]
    selected = experiment.selected.model
    greys = ["#9aa5b1", "#d68910", "#8e44ad", "#2e8b57"]
    k = 0
    for name, fit in experiment.models.items():
        # the fitted model's own equations (the values may be unphysical: unchecked)
        model = FRICTION_MODELS[name].unchecked([fit[p].value for p in
                                                 FRICTION_MODELS[name].PARAMS])
        y = np.asarray(model.torque(grid), dtype=float)
        neg, pos = grid < 0, grid > 0
        sel = name == selected
        style = {"color": "black", "lw": 1.8, "zorder": 5} if sel else \
            {"color": greys[k % len(greys)], "lw": 1.1, "zorder": 3}
        k += 0 if sel else 1
        label = f"{text(name)}{' (selected)' if sel else ''}"
        ax.plot(grid[neg], y[neg], label=label, **style)
        ax.plot(grid[pos], y[pos], **style)
    ax.axhline(0, color="0.6", lw=0.6)
    ax.axvline(0, color="0.6", lw=0.6)
    unit = "m/s" if plateaus.motion == "linear" else "rad/s"
    ax.set_xlabel(f"motor speed ω [{unit}]")
    ax.set_ylabel("friction torque τ [N·m]" if unit == "rad/s" else "friction force [N]")
    ax.legend(loc="upper left", frameon=False)


# ---- static stiffness (gearbox clamp) ------------------------------------------------------


def draw_stiffness(ax, experiment, *, xlabel: str = "torsion [rad]",
                   ylabel: str = "torque [N·m]") -> None:
    """τ = k_fs·θ and τ = k_fs1·θ + k_fs3·θ³ (the :mod:`sysid.models` gearboxes' equations) over
    the fitted torsion range (``extra["torsion_range_rad"]``) from the fitted parameters, the
    selected model in black. The values are drawn as fitted, unchecked (an implausible fit,
    e.g. a negative stiffness, is drawn too; the report flags it)."""
    models = getattr(experiment, "models", None) or {}
    if not models:
        raise NoData("no fitted stiffness models")
    selected = experiment.selected.model
    for name, fit in models.items():
        v = fit.values
        lo, hi = fit.extra["torsion_range_rad"]
        th = np.linspace(lo, hi, 200)
        tau = v["k_fs"] * th if name == "linear" else v["k_fs1"] * th + v["k_fs3"] * th ** 3
        sel = name == selected
        ax.plot(th, tau, color="black" if sel else None, lw=1.6 if sel else 1.0,
                label=f"{text(name)}{' (selected)' if sel else ''}")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.legend(loc="upper left", frameon=False)


# ---- ECM hysteresis (Fig. 5.3) and frequency response ------------------------------------


def draw_hysteresis(ax, loop: HysteresisLoop) -> None:
    """Fig. 5.3: measured (grey) and ECM-computed (black dashed) torque against torsion."""
    if not isinstance(loop, HysteresisLoop) or not loop.theta_s:
        raise NoData("no hysteresis loop")
    ax.plot(loop.theta_s, loop.tau_measured, "-", color="0.72", lw=3.0, label="measured")
    ax.plot(loop.theta_s, loop.tau_model, "--", color="black", lw=0.9, dashes=(4, 3),
            label="ECM model")
    ax.set_xlabel("torsion θ_S [rad]")
    ax.set_ylabel("torque τ_S [N·m]")
    ax.set_title(text(loop.file))
    ax.legend(loc="upper left", frameon=False)


def draw_frequency_response(axes, experiment) -> None:
    """ECM(jω) magnitude and phase of an elastomer experiment with the uncertainty band;
    green: the band the records excite."""
    response = getattr(experiment, "frequency_response", None)
    if not isinstance(response, FrequencyResponseBand) or not response.omega_rad_s:
        raise NoData("no frequency response")
    band_rad_s = experiment.band_rad_s
    w = response.omega_rad_s
    ax_m = axes[0]
    ax_m.loglog(w, response.magnitude, color="black", label="|ECM(jω)|")
    if response.magnitude_lower is not None and response.magnitude_upper is not None:
        ax_m.fill_between(w, np.clip(response.magnitude_lower, 1e-300, None),
                          response.magnitude_upper, color="#1f4e79", alpha=0.2, lw=0,
                          label="uncertainty")
    if band_rad_s is not None:
        for ax in axes[:2]:
            ax.axvspan(band_rad_s[0], band_rad_s[1], color="#2e8b57", alpha=0.08, lw=0)
    ax_m.set_ylabel("|ECM| [N·m/rad]")
    ax_m.legend(loc="upper left", frameon=False)
    if len(axes) > 1:
        ax_p = axes[1]
        ax_p.semilogx(w, response.phase_deg, color="black")
        if response.phase_lower_deg is not None and response.phase_upper_deg is not None:
            ax_p.fill_between(w, response.phase_lower_deg, response.phase_upper_deg,
                              color="#1f4e79", alpha=0.2, lw=0)
        ax_p.set_ylabel("phase [deg]")
        ax_p.set_xlabel("ω [rad/s]")
    else:
        ax_m.set_xlabel("ω [rad/s]")


# ---- gray-box validation (Fig. 5.7) -------------------------------------------------------


def draw_validation(axes, run: ValidationRun) -> None:
    """Fig. 5.7: measured (grey solid) against simulated (black dashed), one axes per
    signal, with the fit percent in the title."""
    if not isinstance(run, ValidationRun) or not run.t or not run.signals:
        raise NoData("no time series in the validation record")
    for ax, (name, pair) in zip(axes, run.signals.items(), strict=False):
        ax.plot(run.t, pair.measured, "-", color="0.6", lw=1.4, label="measured")
        ax.plot(run.t, pair.simulated, "--", color="black", lw=1.0, label="model")
        f = run.fit_percent.get(name)
        ax.set_ylabel(text(name))
        ax.set_title(text(f"{name}: fit {f:.1f} %" if f is not None and math.isfinite(f)
                          else name), loc="left")
        ax.legend(loc="upper right", frameon=False)
    axes[min(len(run.signals), len(axes)) - 1].set_xlabel("t [s]")
