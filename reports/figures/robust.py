"""Figures of the robust section (robust.json): Bode band, histograms, Routh region band, drawn
from the records of :mod:`design.drive.robust.artifact`.

May import: numpy, :mod:`reports.figures` and the standard library.
"""

from __future__ import annotations

import numpy as np

from reports.figures import NoData, array, num


def draw_bode_band(axes, data: dict) -> None:
    """``data``: {"loop": "speed"|"torque", "bode": the robust artifact's ``bode`` (name ->
    :class:`design.drive.robust.artifact.BodeBand`)}: the envelope over the draws (shaded) with
    the nominal curve, continuous and discrete."""
    ax_m, ax_p = axes
    drawn = False
    for tag, colour in (("continuous", "C0"), ("discrete", "C3")):
        b = data["bode"].get(f"{data['loop']}.{tag}")
        if not b:
            continue
        w = np.asarray(array(b.omega), float)
        for ax, lo, hi, nom in ((ax_m, b.mag_min, b.mag_max, b.nominal_mag),
                                (ax_p, b.phase_min, b.phase_max, b.nominal_phase)):
            ax.fill_between(w, array(lo), array(hi), color=colour, alpha=0.3, lw=0,
                            label=f"{tag}: band over the draws")
            if nom:
                ax.semilogx(w, array(nom), color=colour, lw=1, label=f"{tag}: nominal")
        drawn = True
    if not drawn:
        raise NoData("no Bode band in robust.json")
    ax_m.set_xscale("log")
    ax_p.set_xscale("log")
    ax_m.axhline(0, color="k", lw=0.5)
    ax_p.axhline(-180, color="k", lw=0.5)
    ax_m.set_ylabel("|L| (dB)")
    ax_p.set_ylabel("∠L (deg)")
    ax_p.set_xlabel("ω (rad/s)")
    ax_m.legend(fontsize=7)


def draw_histograms(axes, data: dict) -> None:
    """``data``: {"values": {label: [..]}, "spec": {label: value|None}, "unit": {label: str}}."""
    for ax, (label, vals) in zip(axes, data["values"].items(), strict=False):
        v = np.asarray([x for x in vals if x is not None], float)
        if v.size == 0:
            ax.text(0.5, 0.5, "no stable draw", transform=ax.transAxes, ha="center")
            continue
        # one filled outline, not 40 bar patches: the same picture, a tenth of the drawing
        ax.hist(v, bins=40, color="C0", alpha=0.8, histtype="stepfilled", lw=0)
        spec = num(data["spec"].get(label))
        span = max(float(np.ptp(v)), 1e-12 * max(1.0, abs(float(v.mean()))))
        if spec is not None and abs(spec - float(np.median(v))) <= 10 * span:
            ax.axvline(spec, color="C3", lw=1.5, label=f"spec {spec:g}")
            ax.legend(fontsize=7)
        elif spec is not None:       # far off: a line there would squash the histogram
            side = "left" if spec < v.min() else "right"
            ax.text(0.02 if side == "left" else 0.98, 0.92, f"spec {spec:g}: off scale, "
                    f"{side}", transform=ax.transAxes, color="C3", fontsize=7,
                    ha="left" if side == "left" else "right")
        ax.set_xlabel(f"{label} ({data['unit'][label]})")
        ax.set_ylabel("draws")


def draw_routh_band(ax, data) -> None:
    """The (k, i) region of a :class:`design.drive.robust.artifact.RouthBand`: nominal boundary,
    the band over the draws, the gains."""
    k = np.asarray(array(data.k), float)
    nom = np.asarray([np.nan if x is None else x for x in data.nominal], float)
    lo = np.asarray([np.nan if x is None else x for x in data.band_min], float)
    hi = np.asarray([np.nan if x is None else x for x in data.band_max], float)
    if not np.any(np.isfinite(nom)):
        raise NoData("no Routh boundary")
    ax.fill_between(k, lo, hi, color="C1", alpha=0.4, lw=0,
                    label=f"boundary band over {data.n_drives} draws")
    ax.loglog(k, nom, color="C0", label="nominal boundary i_upper(k)")
    g = data.gains
    ax.plot([g.k], [g.i], "k*", ms=9, label=f"gains k = {g.k:g}, i = {g.i:g}")
    ax.set_xlabel("k_τ")
    ax.set_ylabel("i_τ")
    ax.legend(fontsize=7)
