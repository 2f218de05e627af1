"""Control-design figures: Bode with margins (Figs. 5.11, 5.13 left), root locus with the
forbidden region (Fig. 5.13 right), step responses against their spec boxes (Fig. 5.12(b)),
the (k_τ, i_τ) stability region (Section 5.3.2, Routh–Hurwitz), impedance envelopes with the
passivity bound (Fig. 5.14).

Inputs are pieces of ``design.json``. Curves come from the arrays the design step stored
(``bode``, ``step``, ``root_locus``); when a loop has only its transfer function
(``num``/``den``, highest power first, with ``dt`` for a discrete loop) the Bode curve is the
stored polynomial ratio evaluated at ``jω`` (or ``e^{jωdt}``) and the root locus the roots of
``den + k·num`` — drawing the stored result, not redesigning. Margins, crossovers and poles
are always the design step's numbers (``verdict``), never recomputed here.
"""

from __future__ import annotations

import math

import numpy as np

from reports.figures import NoData, array, complex_list, first, num, text

# ---- transfer functions --------------------------------------------------------------------


def tf(obj) -> dict | None:
    """``{num, den, dt}`` from a dict holding ``num``/``den`` coefficient lists."""
    if not isinstance(obj, dict):
        return None
    n, d = array(obj.get("num")), array(obj.get("den"))
    if not n or not d or not any(d):
        return None
    dt = num(first(obj, "dt", "sample_time_s"))
    return {"num": n, "den": d, "dt": dt if dt and dt > 0 else None}


def open_loops(loop: dict) -> list[dict]:
    """Labelled open loops of a ``design.json`` loop: continuous, discrete and any
    ``cases`` (e.g. Fig. 5.13's stable design against the doubled integral gain)."""
    out = []
    ol = loop.get("open_loop")
    if isinstance(ol, dict) and tf(ol) is None:  # {"continuous": {...}, "discrete": {...}}
        pairs = [("continuous", ol.get("continuous")), ("discrete", ol.get("discrete"))]
    else:
        pairs = [("continuous", first(loop, "open_loop", "open_loop_continuous")),
                 ("discrete", loop.get("open_loop_discrete"))]
    if not any(tf(p) for _, p in pairs):
        pairs = [("continuous", loop)]  # num/den at loop level
    for label, piece in pairs:
        t = tf(piece)
        if t is not None:
            dt = t["dt"] if label == "discrete" else None
            if label == "discrete" and dt is None:
                dt = num(first(loop, "dt", "sample_time_s"))
            out.append({**t, "dt": dt, "label": label,
                        "verdict": (piece.get("verdict") if isinstance(piece, dict) else None)
                        or (loop.get("verdict") if label == "continuous" else None)
                        or (loop.get("verdict_discrete") if label == "discrete" else None)})
    for i, case in enumerate(loop.get("cases") or []):
        t = tf(first(case, "open_loop") or case) if isinstance(case, dict) else None
        if t is not None:
            out.append({**t, "label": str(case.get("label", f"case {i + 1}")),
                        "verdict": case.get("verdict"), "case": True})
    return out


#: relative accuracy required of a polynomial value before a point of the discrete curve is
#: drawn (see :func:`polynomial_accuracy`)
DISCRETE_RTOL = 1e-3


def polynomial_accuracy(coeffs, z) -> np.ndarray:
    """Bound on the relative rounding error of ``polyval(coeffs, z)``: ``n·eps·Σ|a_k||z|^k /
    |p(z)|`` (Higham, *Accuracy and Stability of Numerical Algorithms*, eq. (5.3)).

    A high-order discrete loop with poles clustered near ``z = 1`` (integrators, slow plant
    poles) has ``|p(e^{jωdt})|`` many orders of magnitude below its coefficients at small
    ``ω·dt``: there the stored coefficients no longer determine the value (the torque loop's
    phase went to −35 000° that way), and factoring into roots does not help because the roots
    near 1 are just as ill-determined by the coefficients.
    """
    a = np.asarray(coeffs, float)
    zz = np.abs(np.asarray(z))
    bound = np.zeros(zz.shape)
    for c in a:  # Horner on |a_k| and |z|
        bound = bound * zz + abs(c)
    with np.errstate(divide="ignore", invalid="ignore"):
        return len(a) * np.finfo(float).eps * bound / np.abs(np.polyval(a, z))


def freq_response(sys: dict, omega: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray,
                                                                       np.ndarray]:
    """(ω, |L| in dB, unwrapped phase in deg) of a stored ``num``/``den``.

    For a discrete loop the curve stops at 0.9·Nyquist and starts where both polynomials can
    be evaluated to :data:`DISCRETE_RTOL` (:func:`polynomial_accuracy`): below that frequency
    the points are dropped rather than drawn as noise.
    """
    n, d, dt = np.asarray(sys["num"], float), np.asarray(sys["den"], float), sys.get("dt")
    if omega is None:
        roots = np.concatenate([np.roots(n), np.roots(d)]) if len(n) + len(d) > 2 else []
        if dt:
            roots = [np.log(complex(r)) / dt for r in roots if r != 0]
        mags = [abs(r) for r in roots if abs(r) > 1e-9]
        lo = 10 ** math.floor(math.log10(min(mags) / 10)) if mags else 1e-2
        hi = 10 ** math.ceil(math.log10(max(mags) * 10)) if mags else 1e3
        if dt:  # stop short of Nyquist: a Tustin zero at z = -1 would plunge to -inf dB
            hi = min(hi, 0.9 * math.pi / dt)
            lo = min(lo, hi / 1e3)
        omega = np.logspace(math.log10(lo), math.log10(hi), 1200)
    omega = np.asarray(omega, float)
    x = np.exp(1j * omega * dt) if dt else 1j * omega
    if dt:
        err = np.maximum(polynomial_accuracy(n, x), polynomial_accuracy(d, x))
        bad = np.flatnonzero(~(err <= DISCRETE_RTOL))
        if bad.size:
            keep = slice(int(bad.max()) + 1, None)
            omega, x = omega[keep], x[keep]
    with np.errstate(divide="ignore", invalid="ignore"):
        h = np.polyval(n, x) / np.polyval(d, x)
    mag = 20 * np.log10(np.abs(h))
    phase = np.degrees(np.unwrap(np.angle(h)))
    return omega, mag, phase


def _bode_arrays(piece) -> tuple | None:
    if not isinstance(piece, dict):
        return None
    w = array(first(piece, "omega", "omega_rad_s"))
    db = array(first(piece, "mag_db", "magnitude_db"))
    if db is None and array(first(piece, "magnitude", "mag")):
        db = list(20 * np.log10(np.abs(np.asarray(first(piece, "magnitude", "mag"), float))))
    ph = array(first(piece, "phase_deg", "phase"))
    if w and db and ph and len(w) == len(db) == len(ph):
        return np.asarray(w), np.asarray(db), np.asarray(ph)
    return None


# ---- Bode (Figs. 5.11, 5.13 left) ----------------------------------------------------------

#: line styles of the Bode and step curves by label keyword (designed solid, firmware dashed)
_STYLE = {"continuous": ("black", "-"), "discrete": ("#c0392b", "-"),
          "firmware continuous": ("0.5", "--"), "firmware discrete": ("#1f4e79", "--")}
_COLOURS = ["black", "#c0392b", "0.55", "#1f4e79", "#2e8b57", "#d68910"]


def _style(label: str, i: int) -> tuple[str, str]:
    key = str(label).lower().replace("designed ", "").replace("(", "").replace(")", "").strip()
    return _STYLE.get(key, (_COLOURS[i % len(_COLOURS)], "-" if i < 2 else "--"))


def bode_curves(loop: dict, omega: np.ndarray | None = None) -> list[tuple]:
    """``(label, ω, dB, deg, verdict)`` for every stored Bode curve of ``loop`` (``bode`` as one
    dict, a list of dicts, ``{cases: [...]}`` or ``{continuous: {...}, discrete: {...}}``),
    else every open loop's ``num``/``den`` evaluated by :func:`freq_response`."""
    curves = []
    stored = loop.get("bode")
    if isinstance(stored, dict) and isinstance(stored.get("cases"), list):
        stored = stored["cases"]
    if isinstance(stored, dict) and _bode_arrays(stored) is None:
        stored = [dict(v, label=v.get("label", k)) for k, v in stored.items()
                  if isinstance(v, dict)]
    if isinstance(stored, dict):
        stored = [dict(stored, label=stored.get("label", "open loop"))]
    for piece in stored if isinstance(stored, list) else []:
        arr = _bode_arrays(piece)
        if arr is not None:
            label = str(piece.get("label", "open loop"))
            verdict = piece.get("verdict") or (loop.get("verdict_discrete") if "discrete" in
                                               label else loop.get("verdict"))
            curves.append((label, *arr, verdict))
    if not curves:
        for sys in open_loops(loop):
            w = omega
            if w is not None and sys.get("dt"):
                w = w[w <= 0.9 * math.pi / sys["dt"]]
            w, db, ph = freq_response(sys, w if w is not None and len(w) else None)
            if len(w):
                curves.append((sys["label"], w, db, ph, sys.get("verdict")))
    return curves


def draw_bode(axes, loop: dict) -> None:
    """Magnitude (dB) and phase (deg) of every open loop of ``loop`` (and of ``loop["compare"]``,
    e.g. the firmware gains, dashed); gain crossovers (dashed vertical), phase margins (bar
    from the curve to −180°, with the value) and phase crossovers (upper/lower gain margin)
    from the stored verdicts."""
    ax_m, ax_p = axes[0], axes[1]
    curves = bode_curves(loop)
    extra = loop.get("compare")
    if isinstance(extra, dict):
        prefix = str(extra.get("label", "compared"))
        span = np.concatenate([c[1] for c in curves]) if curves else None
        grid = np.logspace(math.log10(span.min()), math.log10(span.max()), 600) \
            if span is not None and len(span) and span.min() > 0 else None
        curves += [(f"{prefix} {c[0]}", *c[1:]) for c in bode_curves(extra, grid)]
    if not curves:
        raise NoData("no bode arrays and no open-loop num/den")
    for i, (label, w, db, ph, verdict) in enumerate(curves):
        c, ls = _style(label, i)
        ax_m.semilogx(w, db, color=c, ls=ls, label=text(label))
        ax_p.semilogx(w, ph, color=c, ls=ls)
        _mark_margins(ax_m, ax_p, verdict, c, curve=(w, ph), slot=i, label=label)
    ax_m.axhline(0, color="0.4", lw=0.7)
    lim = ax_p.get_ylim()
    for k in range(-8, 4):
        if lim[0] <= -180 + 360 * k <= lim[1]:
            ax_p.axhline(-180 + 360 * k, color="0.4", lw=0.7)
    ax_m.set_ylabel("|L| [dB]")
    ax_p.set_ylabel("∠L [deg]")
    ax_p.set_xlabel("ω [rad/s]")
    ax_m.legend(loc="lower left", frameon=False, fontsize=7)


def _on_curve(phase, w, curve) -> float:
    """``phase`` shifted by a multiple of 360° to the curve's branch at ``w`` (verdicts may
    report a discrete loop's phase on another branch, e.g. +237° for −123°)."""
    if curve is None or not len(curve[0]):
        return phase
    ref = float(np.interp(math.log(w), np.log(curve[0]), curve[1]))
    return phase - 360.0 * round((phase - ref) / 360.0)


def _corner_text(ax, text_: str, colour) -> None:
    """Stack a margin label in the axes' upper-right corner (several curves' margins would
    overlap at their nearly equal crossover frequencies)."""
    n = getattr(ax, "_jl_labels", 0)
    ax.text(0.99, 0.96 - 0.085 * n, text_, transform=ax.transAxes, ha="right", va="top",
            fontsize=7, color=colour,
            bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.7, "pad": 0.6})
    ax._jl_labels = n + 1


def _mark_margins(ax_m, ax_p, verdict, colour, *, curve=None, slot: int = 0,
                  label: str = "") -> None:
    """Crossovers as dashed verticals, φ_M as a bar from the curve to −180° (on the curve's
    branch), phase crossovers as dotted verticals; the values stacked in the corners."""
    if not isinstance(verdict, dict):
        return
    tag = f" ({label})" if label else ""
    for gc in verdict.get("gain_crossovers") or []:
        w, pm = num(gc.get("omega_rad_s")), num(gc.get("phase_margin_deg"))
        if w is None or w <= 0 or not math.isfinite(w):
            continue
        for ax in (ax_m, ax_p):
            ax.axvline(w, color=colour, ls="--", lw=0.8)
        ph = num(gc.get("phase_deg"))
        if pm is not None and ph is not None:
            ph = _on_curve(ph, w, curve)
            ax_p.plot([w, w], [ph - pm, ph], color=colour, lw=2.2, solid_capstyle="butt")
            _corner_text(ax_p, f"φ_M = {pm:.1f}° at {w:.3g} rad/s{tag}", colour)
    for pc in verdict.get("phase_crossovers") or []:
        w, gm = num(pc.get("omega_rad_s")), num(pc.get("margin_db"))
        if w is None or w <= 0 or not math.isfinite(w) or pc.get("kind") == "none":
            continue
        ax_m.axvline(w, color=colour, ls=":", lw=0.8)
        if gm is not None and math.isfinite(gm):
            _corner_text(ax_m, f"{pc.get('kind', '')} GM {gm:.1f} dB at {w:.3g} rad/s{tag}",
                         colour)


# ---- root locus (Fig. 5.13 right) ----------------------------------------------------------


def locus_points(sys: dict, gains: np.ndarray | None = None) -> np.ndarray:
    """Roots of ``den + k·num`` for a logarithmic range of the loop-gain factor ``k``."""
    n, d = np.asarray(sys["num"], float), np.asarray(sys["den"], float)
    gains = np.logspace(-2, 2, 400) if gains is None else gains
    pts = []
    for k in gains:
        m = max(len(n), len(d))
        poly = np.pad(d, (m - len(d), 0)) + k * np.pad(n, (m - len(n), 0))
        pts.extend(np.roots(np.trim_zeros(poly, "f")))
    return np.asarray(pts)


def draw_root_locus(ax, loop: dict) -> None:
    """Locus branches, open-loop poles (×) and zeros (○), the closed-loop poles of the
    design (■) and the forbidden region shaded (right half plane, or outside the unit circle
    for a discrete loop, plus ``forbidden_region`` = ``{min_damping, min_decay_rate}``)."""
    rl = loop.get("root_locus") if isinstance(loop.get("root_locus"), dict) else {}
    systems = [s for s in open_loops(loop)]
    dt = num(rl.get("dt"))
    branches = []
    for b in rl.get("branches") or []:
        c = complex_list(b)
        if c:
            branches.append(np.asarray(c))
    br_re, br_im = rl.get("branches_real"), rl.get("branches_imag")
    if not branches and isinstance(br_re, list) and isinstance(br_im, list):
        for re_, im_ in zip(br_re, br_im, strict=False):  # design.loops: one list per branch
            re_, im_ = array(re_), array(im_)
            if re_ and im_ and len(re_) == len(im_):
                branches.append(np.asarray(re_) + 1j * np.asarray(im_))
    cont = next((s for s in systems if not s.get("dt") and not s.get("case")), None)
    if branches:
        for b in branches:
            ax.plot(b.real, b.imag, "-", color="#1f4e79", lw=1.0)
    elif cont is not None or systems:
        sys = cont or systems[0]
        dt = sys.get("dt")
        p = locus_points(sys)
        ax.plot(p.real, p.imag, ".", color="#1f4e79", ms=1.2, label="locus (k·L)",
                rasterized=True)
    else:
        raise NoData("no root-locus branches and no open-loop num/den")
    sys = cont or (systems[0] if systems else None)
    ol_p = complex_list(rl.get("open_loop_poles")) or \
        (list(np.roots(sys["den"])) if sys else [])
    ol_z = complex_list(rl.get("open_loop_zeros")) or \
        (list(np.roots(sys["num"])) if sys and len(sys["num"]) > 1 else [])
    verdict = loop.get("verdict") if isinstance(loop.get("verdict"), dict) else {}
    cl = complex_list(first(loop, "closed_loop_poles")) or \
        complex_list(verdict.get("closed_loop_poles")) or []
    if ol_p:
        ax.plot([z.real for z in ol_p], [z.imag for z in ol_p], "x", color="black", ms=7,
                mew=1.5, label="open-loop poles")
    if ol_z:
        ax.plot([z.real for z in ol_z], [z.imag for z in ol_z], "o", mfc="none",
                color="black", ms=7, label="open-loop zeros")
    if cl:
        ax.plot([z.real for z in cl], [z.imag for z in cl], "s", color="#c0392b", ms=5,
                label="closed-loop poles")
    for i, case in enumerate(loop.get("cases") or []):
        pc = complex_list((case or {}).get("closed_loop_poles")) if isinstance(case, dict) \
            else None
        if pc:
            ax.plot([z.real for z in pc], [z.imag for z in pc], "D", ms=5, mfc="none",
                    color="0.45", label=text(case.get("label", f"case {i + 1}")))
    marked = [z for z in list(ol_p) + list(ol_z) + list(cl) if np.isfinite(z)]
    if marked and (not branches or loop.get("zoom")) and not dt:
        # zoom on the marked poles and zeros: far locus branches would flatten the picture;
        # with a known crossover, on the poles within 5·ω_C (the ones that shape the response)
        r = 1.6 * max(max(abs(z) for z in marked), 1e-9)
        wc = num(verdict.get("crossover_frequency_rad_s"))
        near = [abs(z) for z in marked if wc and abs(z) <= 5 * wc]
        if near:
            r = 1.6 * max(max(near), wc)
        ax.set_xlim(-r, 0.25 * r)
        ax.set_ylim(-r, r)
    _forbidden(ax, first(loop, "forbidden_region") or rl.get("forbidden_region"), dt)
    ax.set_xlabel("Re")
    ax.set_ylabel("Im")
    ax.legend(loc="upper left", frameon=False, fontsize=7)


def draw_root_locus_pair(axes, loop: dict) -> None:
    """Fig. 5.13 (right) with stored branches: the whole locus (left) and the dominant region,
    the poles within 5·ω_C (right)."""
    draw_root_locus(axes[0], loop)
    draw_root_locus(axes[1], dict(loop, zoom=True))
    axes[0].set_title("whole locus", fontsize=8.5)
    axes[1].set_title("dominant poles (|s| ≤ 5·ω_C)", fontsize=8.5)
    if axes[1].get_legend() is not None:
        axes[1].get_legend().remove()


def _forbidden(ax, spec, dt) -> None:
    xl, yl = ax.get_xlim(), ax.get_ylim()
    if dt:
        th = np.linspace(0, 2 * np.pi, 400)
        ax.plot(np.cos(th), np.sin(th), color="0.3", lw=0.8)
        ax.set_aspect("equal", adjustable="datalim")
        return
    right = max(xl[1], abs(xl[0]) * 0.05)
    ax.axvspan(0, right, color="#c0392b", alpha=0.10, lw=0, label="forbidden region")
    if isinstance(spec, dict):
        sigma = num(first(spec, "min_decay_rate", "min_decay_rate_1_s"))
        zeta = num(first(spec, "min_damping", "damping_min"))
        if sigma and sigma > 0:
            ax.axvspan(-sigma, 0, color="#c0392b", alpha=0.06, lw=0)
        if zeta and 0 < zeta < 1:
            r = max(abs(xl[0]), abs(yl[0]), abs(yl[1]))
            slope = math.sqrt(1 - zeta ** 2) / zeta
            xs = np.array([0, -r])
            ax.fill_between(xs, xs * -slope, xs * slope, color="#c0392b", alpha=0.06, lw=0)
            ax.plot(xs, xs * slope, ":", color="#c0392b", lw=0.8)
            ax.plot(xs, -xs * slope, ":", color="#c0392b", lw=0.8)
    ax.set_xlim(xl[0], right)
    ax.set_ylim(*yl)
    ax.axvline(0, color="0.3", lw=0.8)


# ---- step response against the spec box (Fig. 5.12(b)) -----------------------------------


def step_series(loop: dict) -> list[tuple[str, list, list, bool]]:
    """``(label, t, y, discrete)`` for ``step`` / ``step_discrete`` / ``step.cases``."""
    out = []
    pieces = []
    st = loop.get("step")
    if isinstance(st, dict) and (st.get("continuous") or st.get("discrete")):
        pieces += [("continuous", st.get("continuous"), False),
                   ("discrete", st.get("discrete"), True)]
    else:
        pieces.append(("continuous", st, False))
    pieces.append(("discrete", loop.get("step_discrete"), True))
    for label, p, disc in pieces:
        if isinstance(p, dict):
            t, y = array(p.get("t")), array(first(p, "y", "response"))
            if t and y and len(t) == len(y):
                out.append((str(p.get("label", label)), t, y, disc or bool(num(p.get("dt")))))
    return out


def spec_limits(specs) -> dict[str, float]:
    """Overshoot (fraction), settling time (s) and band from a spec list, matched by name."""
    out = {}
    for s in specs or []:
        if not isinstance(s, dict):
            continue
        name, req = str(s.get("name", "")).lower(), num(s.get("required"))
        if req is None:
            continue
        if "overshoot" in name:
            out["overshoot"] = req / 100 if s.get("unit") == "%" else req
        elif "settling" in name:
            out["settling_time_s"] = req / 1000 if s.get("unit") == "ms" else req
        elif "rise" in name:
            out["rise_time_s"] = req
    return out


def draw_step(ax, loop: dict, *, specs=None) -> None:
    """Closed-loop unit step(s), continuous and discrete (and those of ``loop["compare"]``,
    e.g. the firmware gains, dashed), inside the spec box: the forbidden area above
    ``1 + overshoot_max`` and outside the settling band after ``settling_time_max_s`` is
    shaded. The box is ``loop["step_box"]`` (``{overshoot_max, settling_time_max_s, band}``)
    when stored, else read from the specs."""
    series = step_series(loop)
    extra = loop.get("compare")
    if isinstance(extra, dict):
        prefix = str(extra.get("label", "compared"))
        series += [(f"{prefix} {s[0]}", *s[1:]) for s in step_series(extra)]
    if not series:
        raise NoData("no step arrays (step.t/step.y)")
    tmax = 0.0
    for i, (label, t, y, disc) in enumerate(series):
        c, ls = _style(label, i)
        if disc:
            ax.step(t, y, where="post", lw=1.1, color=c, ls=ls, label=text(label))
        else:
            ax.plot(t, y, lw=1.4, color=c, ls=ls, label=text(label))
        tmax = max(tmax, t[-1])
    verdict = loop.get("verdict") if isinstance(loop.get("verdict"), dict) else {}
    sm = verdict.get("step") if isinstance(verdict.get("step"), dict) else {}
    yss = num(sm.get("steady_state")) or 1.0
    band = num(sm.get("settling_band")) or 0.05
    lim = spec_limits(specs if specs is not None else loop.get("specs"))
    box = loop.get("step_box") if isinstance(loop.get("step_box"), dict) else {}
    if num(box.get("overshoot_max")) is not None:
        lim["overshoot"] = num(box["overshoot_max"])
    if num(box.get("settling_time_max_s")) is not None:
        lim["settling_time_s"] = num(box["settling_time_max_s"])
    band = num(box.get("band")) or band
    ax.axhline(yss, color="0.3", lw=0.7, ls="-")
    if "overshoot" in lim:
        top = yss * (1 + lim["overshoot"])
        ax.axhspan(top, max(top, ax.get_ylim()[1]) + 0.05 * abs(yss), color="#c0392b",
                   alpha=0.10, lw=0)
        ax.axhline(top, color="#c0392b", lw=0.8, ls="--", label="overshoot limit")
    if "settling_time_s" in lim:
        ts = lim["settling_time_s"]
        lo, hi = yss * (1 - band), yss * (1 + band)
        y0, y1 = ax.get_ylim()
        ax.fill_between([ts, max(tmax, ts)], [y0, y0], [lo, lo], color="#c0392b", alpha=0.10,
                        lw=0)
        ax.fill_between([ts, max(tmax, ts)], [hi, hi], [y1, y1], color="#c0392b", alpha=0.10,
                        lw=0)
        ax.axvline(ts, color="#c0392b", lw=0.8, ls=":", label=f"settling limit {ts:g} s")
        ax.set_ylim(y0, y1)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("output / reference")
    ax.legend(loc="lower right", frameon=False, fontsize=7)


# ---- (k_τ, i_τ) stability region (Section 5.3.2) -------------------------------------------


def draw_stability_region(ax, data: dict) -> None:
    """Stable set of PI gains from the Routh–Hurwitz conditions: for each ``k`` the stable
    ``i`` interval ``[i_min, i_max]``; the design's gains and any compared points marked."""
    k = array(first(data, "k", "k_tau", "kp"))
    # design.routh.StabilityRegion: i_upper per k (None where no stable i), i_min/i_max the
    # scan bounds (scalars); older shapes: i_max per k
    imax = array(first(data, "i_upper", "i_tau_max", "ki_max"))
    if imax is None and isinstance(data.get("i_max"), list):
        imax = array(data["i_max"])
    if not k or not imax or len(k) != len(imax):
        raise NoData("no k / i_upper arrays")
    lo = data.get("i_min")
    imin = array(lo) if isinstance(lo, list) else [num(lo) or 0.0] * len(k)
    if len(imin) != len(k):
        imin = [0.0] * len(k)
    ivs = data.get("intervals")
    if isinstance(ivs, list) and len(ivs) == len(k) and any(
            isinstance(row, list) and len(row) > 1 for row in ivs):
        # several stable i-intervals at some k (design.routh.StabilityRegion.intervals)
        def edge(row, m, e):
            v = num(row[m][e]) if isinstance(row, list) and len(row) > m \
                and isinstance(row[m], list) and len(row[m]) == 2 else None
            return math.nan if v is None else v

        # separate intervals are drawn per k (bars), not joined across k
        unlabelled = True
        for kk, row in zip(k, ivs, strict=True):
            for m in range(len(row) if isinstance(row, list) else 0):
                lo_m, hi_m = edge(row, m, 0), edge(row, m, 1)
                if math.isfinite(lo_m) and math.isfinite(hi_m):
                    ax.vlines(kk, lo_m, hi_m, color="#2e8b57", alpha=0.45, lw=5,
                              label="stable" if unlabelled else None)
                    unlabelled = False
    else:
        ax.fill_between(k, imin, imax, color="#2e8b57", alpha=0.25, lw=0, label="stable")
    ax.plot(k, imax, color="#2e8b57", lw=1.2)
    top = max((v for v in imax if math.isfinite(v)), default=None)
    if num(data.get("i_max")) is not None and (top is None or num(data["i_max"]) < 3 * top):
        ax.axhline(num(data["i_max"]), color="0.5", ls=":", lw=0.8, label="scan limit")
    points = data.get("points") or []
    if isinstance(data.get("design"), dict):
        points = [dict(data["design"], label=data["design"].get("label", "design"))] + \
            list(points)
    for p in points:
        if isinstance(p, dict) and num(first(p, "k", "k_tau")) is not None:
            stable = p.get("stable")
            ax.plot(num(first(p, "k", "k_tau")), num(first(p, "i", "i_tau")),
                    "o" if stable is not False else "X", ms=7,
                    color="black" if stable is not False else "#c0392b",
                    label=text(p.get("label", "gains")))
    ax.set_xlabel(text(data.get("xlabel", "k_τ")))
    ax.set_ylabel(text(data.get("ylabel", "i_τ [1/s]")))
    ax.legend(loc="upper left", frameon=False)


# ---- impedance (Fig. 5.14) -----------------------------------------------------------------


def draw_impedance(ax, data: dict) -> None:
    """|Z_L(jω)| envelopes (eq. (5.14)) as filled areas between ``lower`` and ``upper``, extra
    lines (e.g. the output inertia) and the passivity bound."""
    w = array(first(data, "omega", "omega_rad_s"))
    if not w:
        raise NoData("no omega array")
    drawn = False
    colours = ["#1f4e79", "0.6", "#2e8b57", "#d68910"]
    for i, env in enumerate(data.get("envelopes") or []):
        if not isinstance(env, dict):
            continue
        lo, hi = array(env.get("lower")), array(env.get("upper"))
        ew = array(env.get("omega")) or w
        if lo and hi and len(lo) == len(hi) == len(ew):
            ax.fill_between(ew, lo, hi, color=colours[i % 4], alpha=0.35, lw=0,
                            label=text(env.get("label", "")))
            drawn = True
    for resp in data.get("responses") or []:  # design.passivity.ImpedanceResponse dicts
        if isinstance(resp, dict) and array(resp.get("magnitude")):
            rw = array(resp.get("omega")) or w
            if len(rw) == len(resp["magnitude"]):
                ax.plot(rw, resp["magnitude"], "-", label=text(resp.get("label", "|Z|")))
                drawn = True
    if array(data.get("magnitude")) and len(data["magnitude"]) == len(w):
        ax.plot(w, data["magnitude"], "-", color="black", label=text(data.get("label", "|Z|")))
        drawn = True
    for line in data.get("lines") or []:
        if isinstance(line, dict) and array(line.get("y")):
            lw = array(line.get("omega")) or w
            if len(lw) == len(line["y"]):
                ax.plot(lw, line["y"], "--", color="0.3", label=text(line.get("label", "")))
                drawn = True
    pb = data.get("passivity_bound")
    if isinstance(pb, dict):
        y = array(first(pb, "y", "value", "magnitude"))
        pw = array(pb.get("omega")) or w
        if y and len(y) == len(pw):
            ax.plot(pw, y, "-", color="#c0392b", lw=1.2,
                    label=text(pb.get("label", "passivity bound")))
            drawn = True
        elif num(first(pb, "value", "y")) is not None:
            ax.axhline(num(first(pb, "value", "y")), color="#c0392b", lw=1.2,
                       label=text(pb.get("label", "passivity bound")))
            drawn = True
    if not drawn:
        raise NoData("no envelopes, lines or passivity bound")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("ω [rad/s]")
    ax.set_ylabel(text(data.get("ylabel", "|Z_L(jω)| [N·m·s/rad]")))
    ax.legend(loc="upper left", frameon=False)


# ---- position PD loop over its gain grid (Section 5.3.3) ---------------------------------


def draw_gain_grid(ax, data: dict) -> None:
    """The largest real part of the closed-loop poles at every ``(k_p[a], d_p[b])`` of a gain
    grid (``max_real_part[a][b]``, ``stable[a][b]`` as design.loops stores them), as a colour
    map over log axes with every grid point marked stable (✓) or unstable (✗)."""
    kp, dp = array(data.get("k_p")), array(data.get("d_p"))
    mr = data.get("max_real_part")
    if not kp or not dp or not isinstance(mr, list) or len(mr) != len(kp):
        raise NoData("no k_p / d_p / max_real_part grid")
    z = np.array([[np.nan if num(v) is None else num(v) for v in row] for row in mr], float)
    if z.shape != (len(kp), len(dp)):
        raise NoData(f"max_real_part has shape {z.shape}, expected {(len(kp), len(dp))}")
    lk, ld = np.log10(kp), np.log10(dp)
    im = ax.pcolormesh(_edges(ld), _edges(lk), z, cmap="viridis", shading="flat",
                       rasterized=True)
    cb = ax.figure.colorbar(im, ax=ax, shrink=0.9)
    cb.set_label("max Re(pole) [1/s]")
    st = data.get("stable") if isinstance(data.get("stable"), list) else []
    for a, row in enumerate(st):
        for b_, v in enumerate(row if isinstance(row, list) else []):
            if a < len(lk) and b_ < len(ld):
                ax.text(ld[b_], lk[a], "✓" if v is True else "✗", ha="center", va="center",
                        fontsize=7, color="white" if v is True else "#c0392b")
    ax.set_xlabel("log₁₀ d_p [N·m·s/rad]")
    ax.set_ylabel("log₁₀ k_p [N·m/rad]")
    ax.grid(False)


def _edges(c: np.ndarray) -> np.ndarray:
    """Cell edges around centres ``c`` (midpoints, extrapolated at the ends)."""
    if len(c) == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = (c[1:] + c[:-1]) / 2
    return np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])
