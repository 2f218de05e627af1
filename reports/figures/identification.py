"""Identification figures: friction (Fig. 5.6), gearbox stiffness, ECM hysteresis (Fig. 5.3) and
frequency response, gray-box validation overlays (Fig. 5.7).

Each drawer reads one experiment entry of ``identified.json`` (or a piece of it) and tolerates
missing and extra keys; :class:`reports.figures.NoData` when nothing drawable is there.
"""

from __future__ import annotations

import math

import numpy as np

from reports.figures import NoData, array, first, num, text

X_KEYS = ("x", "torsion", "theta_s", "theta", "angle", "omega")
Y_KEYS = ("y", "tau", "tau_l", "torque", "tau_measured")
YHAT_KEYS = ("y_hat", "tau_hat", "model", "fit", "tau_model")


def _models(entry: dict) -> dict:
    models = entry.get("models") if isinstance(entry, dict) else None
    return models if isinstance(models, dict) else {}


def _selected(entry: dict) -> str | None:
    sel = entry.get("selected") if isinstance(entry, dict) else None
    if isinstance(sel, dict):
        return sel.get("model")
    return sel if isinstance(sel, str) else None


def _values(model: dict) -> dict[str, float]:
    params = model.get("params") if isinstance(model, dict) else None
    out = {}
    if isinstance(params, dict):
        for name, p in params.items():
            v = num(p.get("value")) if isinstance(p, dict) else num(p)
            if v is not None:
                out[name] = v
    return out


# ---- friction (Fig. 5.6(b)) ----------------------------------------------------------------


def friction_points(entry: dict) -> tuple[list, list, list | None] | None:
    """Plateau means (ω̄, τ̄, SE_τ) from ``entry["plateaus"]`` or a model's ``extra``."""
    pl = entry.get("plateaus") if isinstance(entry, dict) else None
    if isinstance(pl, dict):
        w, t = array(pl.get("omega")), array(pl.get("tau"))
        if w and t and len(w) == len(t):
            se = pl.get("tau_se")
            se = [num(s) if num(s) is not None else 0.0 for s in se] \
                if isinstance(se, list) and len(se) == len(w) else None
            return w, t, se
    for model in _models(entry).values():
        extra = model.get("extra") or {}
        w, t = array(extra.get("plateau_omega")), array(extra.get("plateau_tau"))
        if w and t and len(w) == len(t):
            return w, t, None
    return None


def friction_curve(name: str, model: dict, omega: np.ndarray) -> np.ndarray | None:
    """The model's curve: ``extra["curve"]`` if the fitter stored one, else the fitted
    parameters evaluated by :func:`sysid.friction.friction_torque` (the fitter's own model
    function; drawing, not estimating)."""
    extra = model.get("extra") or {}
    curve = extra.get("curve")
    if isinstance(curve, dict):
        w, t = array(first(curve, "omega", "x")), array(first(curve, "tau", "y"))
        if w and t and len(w) == len(t):
            return np.interp(omega, w, t, left=np.nan, right=np.nan)
    try:
        from sysid.friction import friction_torque
        values = _values(model)
        return np.asarray(friction_torque(name, values, omega), dtype=float)
    except Exception:  # noqa: BLE001 - an unknown model or parameter set: fall back
        w, t = array(extra.get("plateau_omega")), array(extra.get("tau_hat"))
        if w and t and len(w) == len(t):
            order = np.argsort(w)
            return np.interp(omega, np.asarray(w)[order], np.asarray(t)[order],
                             left=np.nan, right=np.nan)
    return None


def draw_friction(ax, entry: dict) -> None:
    """Fig. 5.6(b): plateau means (stars, dashed) and each model's friction curve; the
    selected model in black, the others in grey (eqs. (5.7)–(5.9))."""
    pts = friction_points(entry)
    if pts is None:
        raise NoData("no plateau points (plateaus.omega/tau or extra.plateau_omega/tau)")
    w, t, se = pts
    order = np.argsort(w)
    wa, ta = np.asarray(w)[order], np.asarray(t)[order]
    ax.plot(wa, ta, "--", color="0.45", lw=0.8, zorder=2)
    if se is not None:
        ax.errorbar(wa, ta, yerr=np.asarray(se)[order], fmt="none", ecolor="0.3", lw=0.8,
                    capsize=2, zorder=3)
    ax.plot(wa, ta, "*", color="#1f4e79", ms=7, label="plateau means (5.7)", zorder=4)
    grid = np.linspace(min(wa.min(), 0.0), max(wa.max(), 0.0), 801)
    grid = grid[grid != 0.0]
    selected = _selected(entry)
    greys = ["#9aa5b1", "#d68910", "#8e44ad", "#2e8b57"]
    k = 0
    for name, model in _models(entry).items():
        y = friction_curve(name, model, grid)
        if y is None:
            continue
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
    unit = "m/s" if (entry.get("plateaus") or {}).get("motion") == "linear" else "rad/s"
    ax.set_xlabel(f"motor speed ω [{unit}]")
    ax.set_ylabel("friction torque τ [N·m]" if unit == "rad/s" else "friction force [N]")
    ax.legend(loc="upper left", frameon=False)


# ---- static stiffness (gearbox clamp), generic points + model lines -----------------------


def model_points(model: dict) -> tuple[list, list, list | None] | None:
    """(x, y, ŷ) of a fit's ``extra``: the first of :data:`X_KEYS`/:data:`Y_KEYS`/
    :data:`YHAT_KEYS` present with matching lengths."""
    extra = (model or {}).get("extra") or {}
    x = next((array(extra[k]) for k in X_KEYS if array(extra.get(k))), None)
    y = next((array(extra[k]) for k in Y_KEYS if array(extra.get(k))), None)
    if not x or not y or len(x) != len(y):
        return None
    yh = next((array(extra[k]) for k in YHAT_KEYS if array(extra.get(k))), None)
    return x, y, (yh if yh and len(yh) == len(x) else None)


def draw_stiffness(ax, entry: dict, *, xlabel: str = "torsion [rad]",
                   ylabel: str = "torque [N·m]") -> None:
    """Measured torque against torsion with every model's prediction (selected in black)."""
    selected = _selected(entry)
    drawn = False
    for name, model in _models(entry).items():
        pts = model_points(model)
        if pts is None:
            continue
        x, y, yh = pts
        order = np.argsort(x)
        if not drawn:
            ax.plot(np.asarray(x)[order], np.asarray(y)[order], ".", color="0.55", ms=2.5,
                    label="measured")
            drawn = True
        if yh is not None:
            sel = name == selected
            ax.plot(np.asarray(x)[order], np.asarray(yh)[order], "-",
                    color="black" if sel else None, lw=1.6 if sel else 1.0,
                    label=f"{text(name)}{' (selected)' if sel else ''}")
    if not drawn:
        drawn = _stiffness_curves(ax, entry, selected)
    if not drawn:
        raise NoData("no x/y data and no torsion range with k_fs/k_fs1 in any model")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.legend(loc="upper left", frameon=False)


def _stiffness_curves(ax, entry: dict, selected) -> bool:
    """sysid.gearbox stores no points: draw τ = k_fs·θ and τ = k_fs1·θ + k_fs3·θ³ over the
    fitted torsion range (``extra["torsion_range_rad"]``) from the fitted parameters."""
    drawn = False
    for name, model in _models(entry).items():
        v = _values(model)
        rng = array(((model or {}).get("extra") or {}).get("torsion_range_rad"))
        if not rng or len(rng) != 2 or not ({"k_fs"} <= v.keys() or {"k_fs1"} <= v.keys()):
            continue
        th = np.linspace(rng[0], rng[1], 200)
        tau = v["k_fs"] * th if "k_fs" in v else v["k_fs1"] * th + v.get("k_fs3", 0.0) * th ** 3
        sel = name == selected
        ax.plot(th, tau, color="black" if sel else None, lw=1.6 if sel else 1.0,
                label=f"{text(name)}{' (selected)' if sel else ''}")
        drawn = True
    return drawn


# ---- ECM hysteresis (Fig. 5.3) and frequency response ------------------------------------


def hysteresis_loops(entry: dict) -> list[dict]:
    """Loops ``[{x, y, y_hat, label}]`` from the selected (else any) model's ``extra``:
    ``extra["loops"]`` / ``extra["hysteresis"]`` (a dict or a list of dicts). sysid.elastomer
    stores ``{file, t, theta_s, tau_measured, tau_model}`` per record."""
    models = _models(entry)
    order = [_selected(entry)] + [m for m in models if m != _selected(entry)]
    for name in order:
        extra = (models.get(name) or {}).get("extra") or {}
        raw = first(extra, "loops", "hysteresis")
        if isinstance(raw, dict):
            raw = [raw]
        loops = []
        for i, lp in enumerate(raw or []):
            if not isinstance(lp, dict):
                continue
            x = next((array(lp[k]) for k in X_KEYS if array(lp.get(k))), None)
            y = next((array(lp[k]) for k in Y_KEYS if array(lp.get(k))), None)
            yh = next((array(lp[k]) for k in YHAT_KEYS if array(lp.get(k))), None)
            if x and (y or yh):
                loops.append({"x": x, "y": y if y and len(y) == len(x) else None,
                              "y_hat": yh if yh and len(yh) == len(x) else None,
                              "label": lp.get("label") or lp.get("file") or f"loop {i + 1}"})
        if loops:
            return loops
    return []


def draw_hysteresis(ax, loop: dict) -> None:
    """Fig. 5.3: measured (grey) and ECM-computed (black dashed) torque against torsion."""
    x = loop.get("x")
    if not x:
        raise NoData("empty loop")
    if loop.get("y"):
        ax.plot(x, loop["y"], "-", color="0.72", lw=3.0, label="measured")
    if loop.get("y_hat"):
        ax.plot(x, loop["y_hat"], "--", color="black", lw=0.9, dashes=(4, 3),
                label="ECM model")
    ax.set_xlabel("torsion θ_S [rad]")
    ax.set_ylabel("torque τ_S [N·m]")
    if loop.get("label"):
        ax.set_title(text(loop["label"]))
    ax.legend(loc="upper left", frameon=False)


def draw_frequency_response(axes, data: dict) -> None:
    """ECM(jω) magnitude and phase with the uncertainty band (lower/upper or ±stderr)."""
    w = array(first(data, "omega", "omega_rad_s", "frequency_rad_s"))
    mag = array(first(data, "magnitude", "mag"))
    if not w or not mag or len(w) != len(mag):
        raise NoData("no omega/magnitude arrays")
    ax_m = axes[0]
    ax_m.loglog(w, mag, color="black", label="|ECM(jω)|")
    lo, hi = array(data.get("magnitude_lower")), array(data.get("magnitude_upper"))
    if lo is None and array(data.get("magnitude_stderr")):
        sd = np.asarray(data["magnitude_stderr"], float)
        lo, hi = list(np.asarray(mag) - 2 * sd), list(np.asarray(mag) + 2 * sd)
    if lo and hi and len(lo) == len(w) == len(hi):
        ax_m.fill_between(w, np.clip(lo, 1e-300, None), hi, color="#1f4e79", alpha=0.2,
                          lw=0, label=data.get("band_label", "uncertainty"))
    pts = data.get("measured")
    if isinstance(pts, dict) and array(pts.get("omega")) and array(pts.get("magnitude")):
        ax_m.loglog(pts["omega"], pts["magnitude"], "o", ms=3, color="#c0392b",
                    label="measured")
    band = array(data.get("band_rad_s"))
    if band and len(band) == 2:
        for ax in axes[:2]:
            ax.axvspan(band[0], band[1], color="#2e8b57", alpha=0.08, lw=0)
    ax_m.set_ylabel(text(data.get("magnitude_unit", "|ECM| [N·m/rad]")))
    ax_m.legend(loc="upper left", frameon=False)
    ph = array(first(data, "phase_deg", "phase"))
    if len(axes) > 1:
        ax_p = axes[1]
        if ph and len(ph) == len(w):
            ax_p.semilogx(w, ph, color="black")
            plo = array(first(data, "phase_lower", "phase_lower_deg"))
            phi = array(first(data, "phase_upper", "phase_upper_deg"))
            if plo and phi and len(plo) == len(w) == len(phi):
                ax_p.fill_between(w, plo, phi, color="#1f4e79", alpha=0.2, lw=0)
        ax_p.set_ylabel("phase [deg]")
        ax_p.set_xlabel("ω [rad/s]")
    else:
        ax_m.set_xlabel("ω [rad/s]")


# ---- gray-box validation (Fig. 5.7) -------------------------------------------------------


def validation_signals(item: dict) -> tuple[list | None, dict[str, tuple[list, list]]]:
    """(t, {signal: (measured, simulated)}) of one validation record. Accepts
    ``{"t", "signals": {name: {"measured", "simulated"}}}`` and
    ``{"t", "measured": {name: [...]}, "simulated": {name: [...]}}``."""
    if not isinstance(item, dict):
        return None, {}
    t = array(item.get("t"))
    out: dict[str, tuple[list, list]] = {}
    sig = item.get("signals")
    if isinstance(sig, dict):
        for name, s in sig.items():
            if not isinstance(s, dict):
                continue
            m = array(first(s, "measured", "y"))
            p = array(first(s, "simulated", "y_hat", "model"))
            tt = array(s.get("t")) or t
            if tt and m and p and len(tt) == len(m) == len(p):
                out[name] = (m, p)
                t = tt
    meas, sim = item.get("measured"), item.get("simulated")
    if isinstance(meas, dict) and isinstance(sim, dict) and t:
        for name in meas:
            m, p = array(meas.get(name)), array(sim.get(name))
            if m and p and len(m) == len(p) == len(t):
                out.setdefault(name, (m, p))
    return t, out


def draw_validation(axes, item: dict) -> None:
    """Fig. 5.7: measured (grey solid) against simulated (black dashed), one axes per
    signal, with the fit percent in the title when the record has it."""
    t, sig = validation_signals(item)
    if not t or not sig:
        raise NoData("no time series in the validation record")
    fits = item.get("fit_percent") if isinstance(item.get("fit_percent"), dict) else {}
    for ax, (name, (m, p)) in zip(axes, sig.items(), strict=False):
        ax.plot(t, m, "-", color="0.6", lw=1.4, label="measured")
        ax.plot(t, p, "--", color="black", lw=1.0, label="model")
        f = num(fits.get(name))
        ax.set_ylabel(text(name))
        ax.set_title(text(f"{name}: fit {f:.1f} %" if f is not None and math.isfinite(f)
                          else name), loc="left")
        ax.legend(loc="upper right", frameon=False)
    axes[min(len(sig), len(axes)) - 1].set_xlabel("t [s]")
