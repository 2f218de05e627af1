"""Fixed-point scaling of the exported controllers (``q31``, ``q15``) and the error bound it
implies (docs/firmware.md, "Fixed point").

Every signal and state ``x`` is a signed word of ``W`` bits (32 or 16) holding
``x = raw 2^-f``; its binary point ``f = W - 1 - m`` is chosen from its range ``R`` with
``R < 2^m`` (the smallest such ``m``), so ``|x| <= R`` cannot overflow. The ranges
(:func:`signal_ranges`) come from the saturation limits wherever the code bounds a signal by
construction (the PI outputs, the clamped integrals: ``|I| <= u_max + max|ff|`` under the
clamping anti-windup, the PD output) and from the drive twin's worst-case steps otherwise (a
speed step to ``omega_ref_max``, a torque step to ``tau_des_max`` with a free and a clamped
output: the largest motor speed, torsion and load speed seen, times a headroom of 2); the ECM
states and estimate from the l1 norms of the Tustin ECM's impulse responses times the torsion's
range (a bound for any input). Each coefficient has its own binary point, chosen alike from its
value. Every product is rounded to nearest (half up) once, into the format of the signal it
feeds; every store saturates and counts (``n_overflow``), which by construction never fires.

:func:`error_bound` propagates the roundings: each rounding into a signal of LSB ``q`` adds at
most ``q/2``, each coefficient its quantisation ``q_c/2`` times its input's range, the inputs
their conversion; the integrals add their increments' error every tick (the bound grows
linearly with the sample count ``n``) and the ECM's state errors pass its l1 gain. It holds
while C and reference take the same branch at the limits and at the feed-forward's sign (a
sample within the bound of a branch point may differ by that branch's jump).

May import numpy, scipy, :mod:`sysid` (the twin, the ECM) and :mod:`design.firmware_c.spec`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from design.firmware_c.spec import LOOPS, FirmwareSpec
from sysid.serial import Record

__all__ = ["SignalScale", "Scaling", "WORD_BITS", "scaling_for", "error_bound",
           "signal_ranges", "frac_bits", "ecm_discrete", "HEADROOM", "section_name",
           "filter_input", "SectionNorms", "section_norms", "FILTER_MARGIN"]

#: bits of one stored word per fixed-point type
WORD_BITS = {"q31": 32, "q15": 16}
#: factor on the twin's worst-case values (one bit)
HEADROOM = 2.0


@dataclass(frozen=True)
class SignalScale(Record):
    """One signal, state or coefficient: ``value = raw * 2**-frac_bits``; ``range`` the
    largest magnitude it takes, ``unit`` its SI unit, ``source`` where the range comes from."""

    name: str
    range: float
    frac_bits: int
    unit: str
    source: str

    @property
    def lsb(self) -> float:
        return 2.0 ** -self.frac_bits


@dataclass(frozen=True)
class Scaling(Record):
    """The scaling table of a fixed-point export (``numeric`` q31 or q15): the signals and
    states (``signals``) and the coefficients (``coefficients``)."""

    numeric: str
    signals: tuple[SignalScale, ...]
    coefficients: tuple[SignalScale, ...]

    @property
    def word_bits(self) -> int:
        return WORD_BITS[self.numeric]

    def get(self, name: str) -> SignalScale:
        for s in self.signals + self.coefficients:
            if s.name == name:
                return s
        raise KeyError(name)

    def f(self, name: str) -> int:
        return self.get(name).frac_bits

    def to_fixed(self, name: str, value: float) -> int:
        """The raw word of ``value`` (rounded to nearest, saturated): the firmware's I/O."""
        hi = 2 ** (self.word_bits - 1) - 1
        raw = math.floor(value * 2.0 ** self.f(name) + 0.5)
        return max(-hi - 1, min(hi, raw))

    def from_fixed(self, name: str, raw: int) -> float:
        return float(raw) * self.get(name).lsb


def frac_bits(magnitude: float, word_bits: int) -> int:
    """The binary point for values up to ``magnitude``: ``W - 1 - m`` with ``magnitude < 2^m``
    (``m`` the smallest such integer; a magnitude of 0 gets ``m = 0``)."""
    if magnitude <= 0:
        return word_bits - 1
    m = math.floor(math.log2(magnitude)) + 1
    return word_bits - 1 - m


def ecm_discrete(spec: FirmwareSpec):
    """The controller's Tustin ECM (:class:`sysid.firmware.DiscreteECM`) of ``spec``."""
    from sysid.firmware import DiscreteECM
    from sysid.models import ECM

    return DiscreteECM(ECM(k1=spec.ecm_k1, k2=spec.ecm_k2, k3=spec.ecm_k3, d1=spec.ecm_d1,
                           d2=spec.ecm_d2), dt=spec.torque_dt)


def _ecm_l1(spec: FirmwareSpec) -> tuple[float, float, float, float]:
    """l1 norms of the Tustin ECM: theta_s -> x1, theta_s -> x2, theta_s -> tau_hat (the
    largest magnitude each takes for any |theta_s| <= 1), and the l1 gain from an error
    injected into the state (each component <= 1 every tick) to tau_hat, sum_k ||C A^k||_1;
    summed until the tail is below 1e-12 of the sum."""
    e = ecm_discrete(spec)
    Ad, Bd, Cd, Dd = e.Ad, e.Bd, e.Cd, e.Dd
    rho = float(np.max(np.abs(np.linalg.eigvals(Ad))))
    n = int(min(2_000_000, max(1000, math.ceil(math.log(1e-12) / math.log(rho)))))
    x = Bd.copy()
    r = Cd.copy()
    s = np.zeros(2)
    sy, sc = abs(Dd), 0.0
    for _ in range(n):
        s += np.abs(x)
        sy += abs(float(Cd @ x))
        sc += float(np.sum(np.abs(r)))
        x = Ad @ x
        r = r @ Ad
    return float(s[0]), float(s[1]), float(sy), sc


def _twin_worst_case(spec: FirmwareSpec, model) -> dict[str, float]:
    """The largest |omega_m|, |theta_s| and |omega_l| of the twin under the cascade's
    worst-case steps (speed step to omega_ref_max; torque step to tau_des_max, free and
    clamped output), with the export's gains and limits."""
    from sysid.firmware import Cascade
    from sysid.friction_models import CoulombViscousFriction
    from sysid.simulate import Environment, Sensors, simulate_cascade

    cascade = Cascade(k_omega=spec.speed_k, i_omega=spec.speed_i, k_tau=spec.torque_k,
                      i_tau=spec.torque_i, k_p=spec.position_k_p, d_p=spec.position_d_p,
                      dt_speed=spec.speed_dt, dt_torque=spec.torque_dt,
                      dt_position=spec.position_dt, tau_des_max=spec.tau_des_max,
                      omega_ref_max=spec.omega_ref_max,
                      friction_ff=CoulombViscousFriction(F_vd=spec.ff_pos_slope,
                                                         F_vs=spec.ff_pos_offset),
                      speed_output=spec.speed_output)
    runs = [simulate_cascade(model, duration=0.3, omega_ref=spec.omega_ref_max,
                             cascade=cascade, sensors=Sensors(encoder_bits=0)),
            simulate_cascade(model, duration=1.0, tau_des=spec.tau_des_max, cascade=cascade,
                             sensors=Sensors(encoder_bits=0)),
            simulate_cascade(model, duration=1.0, tau_des=spec.tau_des_max, cascade=cascade,
                             environment=Environment.clamped(), sensors=Sensors(encoder_bits=0))]

    def peak(name: str) -> float:
        vals = [np.nanmax(np.abs(getattr(r, name))) for r in runs
                if np.any(np.isfinite(getattr(r, name)))]
        return float(max(vals)) if vals else 0.0

    return {"omega_m": peak("omega_m"), "theta_s": peak("theta_s"),
            "omega_l": peak("omega_l")}


def section_name(loop: str, j: int) -> str:
    """The scaling names' stem of biquad ``j`` of ``loop``: ``f_<loop><j>`` (its signals
    ``_y``, ``_z1``, ``_z2``; its coefficients ``c_f_<loop><j>_b0`` ... ``_a2``)."""
    return f"f_{loop}{j}"


def filter_input(loop: str, j: int) -> str:
    """The signal biquad ``j`` of ``loop`` reads: the controller's output before its limit
    (``v_<loop>``) for the first, the previous section's output for the others."""
    return f"v_{loop}" if j == 0 else section_name(loop, j - 1) + "_y"


@dataclass(frozen=True)
class SectionNorms:
    """l1 norms (sums of the impulse responses' magnitudes) of one DF2T biquad: ``h`` from its
    input to its output, and ``g0``, ``g1``, ``g2`` from an error injected into ``y``, ``z1``,
    ``z2`` (each tick) to its output."""

    h: float
    g0: float
    g1: float
    g2: float


def _l1_length(a: tuple[float, ...]) -> int:
    rho = float(np.max(np.abs(np.roots([1.0, a[1], a[2]])))) if a[2] or a[1] else 0.0
    if rho >= 1.0:
        from sysid.errors import ProjectError

        raise ProjectError(f"a firmware filter section with a = {a} is not stable (a pole "
                           f"of modulus {rho:.6g}); a fixed-point export needs stable sections")
    return int(min(1_000_000, max(64, math.ceil(math.log(1e-14) / math.log(max(rho, 1e-3))))))


def section_norms(bq) -> SectionNorms:
    """:class:`SectionNorms` of the biquad ``bq`` (:class:`design.drive.filters.Biquad`), by its
    impulse responses until they have decayed below 1e-14."""
    (b0, b1, b2), (_, a1, a2) = bq.b, bq.a
    n = _l1_length(bq.a)
    out = []
    for inject in ("x", "y", "z1", "z2"):
        z1 = z2 = 0.0
        total = 0.0
        for k in range(n):
            x = 1.0 if (k == 0 and inject == "x") else 0.0
            y = b0 * x + z1 + (1.0 if (k == 0 and inject == "y") else 0.0)
            z1, z2 = (b1 * x - a1 * y + z2 + (1.0 if (k == 0 and inject == "z1") else 0.0),
                      b2 * x - a2 * y + (1.0 if (k == 0 and inject == "z2") else 0.0))
            total += abs(y)
        out.append(total)
    return SectionNorms(*out)


def _cascade_l1(sections, n_first: int) -> list[tuple[float, float, float]]:
    """For each section of the cascade: the l1 norms from the cascade's input to the section's
    output ``y``, ``z1`` and ``z2`` (the largest magnitude each takes for any input of
    magnitude <= 1)."""
    n = max([_l1_length(bq.a) for bq in sections] + [n_first]) * max(1, len(sections))
    zs = [[0.0, 0.0] for _ in sections]
    sums = [[0.0, 0.0, 0.0] for _ in sections]
    for k in range(n):
        x = 1.0 if k == 0 else 0.0
        for j, bq in enumerate(sections):
            (b0, b1, b2), (_, a1, a2) = bq.b, bq.a
            z = zs[j]
            y = b0 * x + z[0]
            z[0], z[1] = b1 * x - a1 * y + z[1], b2 * x - a2 * y
            sums[j][0] += abs(y)
            sums[j][1] += abs(z[0])
            sums[j][2] += abs(z[1])
            x = y
    return [tuple(t) for t in sums]


#: margin on a filter signal's l1 range: the fixed-point filter runs a little off the exact one
#: (by its error bound, orders below 1 %), and its range must hold that too
FILTER_MARGIN = 1.01


def _filter_ranges(spec: FirmwareSpec, inputs: dict[str, float]
                   ) -> list[tuple[str, float, str, str]]:
    """(name, range, unit, source) of every biquad's output and states: the l1 norm of the
    cascade from the loop's filter input (range ``inputs[loop]``: the clipped PI output, the
    PD's output) to each signal, times that range (a bound for any input sequence)."""
    units = {"speed": "1", "torque": "rad/s", "position": "N m"}
    out = []
    for loop in LOOPS:
        sections = spec.filters(loop)
        if not sections:
            continue
        R = inputs[loop]
        for j, (ly, lz1, lz2) in enumerate(_cascade_l1(sections, 64)):
            stem = section_name(loop, j)
            src = f"l1 norm of the {loop} filters to it x the input range {R:.6g}"
            out += [(f"{stem}_y", FILTER_MARGIN * ly * R, units[loop], src),
                    (f"{stem}_z1", FILTER_MARGIN * lz1 * R, units[loop], src),
                    (f"{stem}_z2", FILTER_MARGIN * lz2 * R, units[loop], src)]
    return out


#: the output angle range a fixed-point export represents (rad): one turn either way
THETA_RANGE = 2 * math.pi


def signal_ranges(spec: FirmwareSpec, model) -> list[tuple[str, float, str, str]]:
    """(name, range, unit, source) of every signal and state of the fixed-point code."""
    twin = _twin_worst_case(spec, model)
    scale = (spec.motor_R / (spec.motor_k_t * spec.motor_V)
             if spec.speed_output == "duty" else 1.0)
    R_w = max(spec.omega_ref_max, HEADROOM * twin["omega_m"])
    R_ff = scale * max(spec.ff_pos_slope * R_w + abs(spec.ff_pos_offset),
                       spec.ff_neg_slope * R_w + abs(spec.ff_neg_offset))
    R_e = spec.omega_ref_max + R_w
    R_I = spec.speed_u_max + R_ff
    R_ts = HEADROOM * max(twin["theta_s"], spec.tau_des_max * (1 / spec.ecm_k1 + 1 /
                                                                spec.ecm_k2 + 1 / spec.ecm_k3))
    l1x1, l1x2, l1y, _ = _ecm_l1(spec)
    R_tau = l1y * R_ts
    R_et = spec.tau_des_max + R_tau
    R_oml = HEADROOM * twin["omega_l"]
    R_ep = 2 * THETA_RANGE
    twin_src = "the twin's worst-case steps x 2"
    return [
        ("omega_ref", spec.omega_ref_max, "rad/s", "limit JL_OMEGA_REF_MAX"),
        ("omega_hat", R_w, "rad/s", f"max(JL_OMEGA_REF_MAX, {twin_src})"),
        ("dtheta_m", R_w * spec.speed_dt, "rad", "omega_hat range x JL_SPEED_DT"),
        ("e_speed", R_e, "rad/s", "omega_ref + omega_hat ranges"),
        ("ff", R_ff, "1", "feed-forward at the omega_hat range"),
        ("i_speed", R_I, "1", "clamping: |I| <= u_max + max|ff|"),
        ("v_speed", spec.speed_k * R_e + R_I + R_ff, "1", "kp e + I + ff before the limit"),
        ("u", spec.speed_u_max, "1", "limit JL_SPEED_U_MAX"),
        ("tau_des", spec.tau_des_max, "N m", "limit JL_TAU_DES_MAX"),
        ("theta_s", R_ts, "rad", f"max(tau_des_max/ECM(0), {twin_src})"),
        ("x_ecm", max(l1x1, l1x2) * R_ts, "rad", "l1 norm of theta_s -> x times its range"),
        ("tau_hat", R_tau, "N m", "l1 norm of the Tustin ECM times the theta_s range"),
        ("e_torque", R_et, "N m", "tau_des + tau_hat ranges"),
        ("i_torque", spec.omega_ref_max, "rad/s", "clamping: |I| <= omega_ref_max"),
        ("v_torque", spec.torque_k * R_et + spec.omega_ref_max, "rad/s",
         "kp e + I before the limit"),
        ("theta", THETA_RANGE, "rad", "the output angle range represented (one turn)"),
        ("e_position", R_ep, "rad", "theta_ref - theta_l"),
        ("omega_l", R_oml, "rad/s", twin_src),
        ("v_position", spec.position_k_p * R_ep + spec.position_d_p * R_oml, "N m",
         "k_p e - d_p omega_l before the limit"),
    ] + _filter_ranges(spec, {"speed": spec.speed_u_max, "torque": spec.omega_ref_max,
                              "position": spec.position_k_p * R_ep
                              + spec.position_d_p * R_oml})


def coefficient_values(spec: FirmwareSpec) -> list[tuple[str, float, str]]:
    """(name, value, unit) of every coefficient the fixed-point code multiplies by."""
    e = ecm_discrete(spec)
    scale = (spec.motor_R / (spec.motor_k_t * spec.motor_V)
             if spec.speed_output == "duty" else 1.0)
    x0 = np.linalg.solve(np.eye(2) - e.Ad, e.Bd)
    return [
        ("c_speed_inv_dt", 1.0 / spec.speed_dt, "1/s"),
        ("c_speed_kp", spec.speed_k, ""), ("c_speed_ki_t", spec.speed_i * spec.speed_dt, ""),
        ("c_ffp_slope", scale * spec.ff_pos_slope, ""),
        ("c_ffn_slope", scale * spec.ff_neg_slope, ""),
        ("c_ecm_a00", e.Ad[0, 0], ""), ("c_ecm_a01", e.Ad[0, 1], ""),
        ("c_ecm_a10", e.Ad[1, 0], ""), ("c_ecm_a11", e.Ad[1, 1], ""),
        ("c_ecm_b0", e.Bd[0], ""), ("c_ecm_b1", e.Bd[1], ""),
        ("c_ecm_c0", e.Cd[0], ""), ("c_ecm_c1", e.Cd[1], ""), ("c_ecm_d", e.Dd, ""),
        ("c_ecm_x00", x0[0], ""), ("c_ecm_x01", x0[1], ""),
        ("c_torque_kp", spec.torque_k, ""),
        ("c_torque_ki_t", spec.torque_i * spec.torque_dt, ""),
        ("c_position_inv_dt", 1.0 / spec.position_dt, "1/s"),
        ("c_position_k_p", spec.position_k_p, ""), ("c_position_d_p", spec.position_d_p, ""),
    ] + [(f"c_{section_name(loop, j)}_{c}", v, "")
         for loop in LOOPS for j, bq in enumerate(spec.filters(loop))
         for c, v in zip(("b0", "b1", "b2", "a1", "a2"), bq.b + bq.a[1:], strict=True)]


def scaling_for(spec: FirmwareSpec, model) -> Scaling:
    """The scaling table of ``spec`` (q31 or q15) for the drive ``model`` (its twin)."""
    if spec.numeric not in WORD_BITS:
        raise ValueError(f"no fixed-point scaling for {spec.numeric!r}")
    W = WORD_BITS[spec.numeric]
    signals = tuple(SignalScale(name=n, range=float(r), frac_bits=frac_bits(r, W), unit=u,
                                source=src) for n, r, u, src in signal_ranges(spec, model))
    coefs = tuple(SignalScale(name=n, range=abs(float(v)), frac_bits=frac_bits(abs(v), W),
                              unit=u, source="value")
                  for n, v, u in coefficient_values(spec))
    return Scaling(numeric=spec.numeric, signals=signals, coefficients=coefs)


def error_bound(scaling: Scaling, loop: str, *, n: int, spec: FirmwareSpec) -> float:
    """The largest ``|C - reference|`` of ``loop``'s output over ``n`` samples (absolute, SI
    units): roundings, coefficient quantisation and input conversion, propagated."""
    S = scaling
    q = {s.name: s.lsb for s in S.signals + S.coefficients}
    R = {s.name: s.range for s in S.signals + S.coefficients}

    def term(c: str, x: str, eps_x: float, y: str) -> float:
        """|error| of the rounded product c*x into y."""
        return R[c] * eps_x + q[c] / 2 * R[x] + q[y] / 2

    base = loop.split()[0]

    def filters(eps: float, R_in: float) -> float:
        """The error after the loop's biquads (then clipped: the clip does not grow it), from
        the error ``eps`` of their input of range ``R_in``: each section passes its input's
        error through its l1 gain and adds, every tick, the roundings and coefficient
        quantisation injected into y (2 roundings), z1 (3) and z2 (2), each through its own
        l1 gain to the output (:func:`section_norms`)."""
        for j, bq in enumerate(spec.filters(base)):
            st = section_name(base, j)
            Rx = R_in if j == 0 else R[section_name(base, j - 1) + "_y"]
            Ry = R[st + "_y"]
            cq = {k: q[f"c_{st}_{k}"] / 2 for k in ("b0", "b1", "b2", "a1", "a2")}
            e0 = 2 * q[st + "_y"] / 2 + cq["b0"] * Rx
            e1 = 3 * q[st + "_z1"] / 2 + cq["b1"] * Rx + cq["a1"] * Ry
            e2 = 2 * q[st + "_z2"] / 2 + cq["b2"] * Rx + cq["a2"] * Ry
            n = section_norms(bq)
            eps = n.h * eps + n.g0 * e0 + n.g1 * e1 + n.g2 * e2
        return eps

    if loop in ("speed", "speed closed"):
        eps_r, eps_d = q["omega_ref"] / 2, q["dtheta_m"] / 2
        eps_w = term("c_speed_inv_dt", "dtheta_m", eps_d, "omega_hat")
        eps_ff = term("c_ffp_slope", "omega_hat", eps_w, "ff") + q["ff"] / 2
        eps_e = eps_r + eps_w + q["e_speed"]
        eps_i = n * (term("c_speed_ki_t", "e_speed", eps_e, "i_speed"))
        eps_v = (term("c_speed_kp", "e_speed", eps_e, "v_speed") + eps_i + q["v_speed"]
                 + eps_ff + q["v_speed"])
        return filters(eps_v, spec.speed_u_max) + q["u"] / 2
    if loop == "torque":
        eps_t, eps_s = q["tau_des"] / 2, q["theta_s"] / 2
        _, _, l1y, l1c = _ecm_l1(spec)
        # every tick each state takes three rounded products (LSB/2 each) and the error of its
        # quantised coefficients on the state's and the torsion's ranges; an error injected
        # into the state reaches tau_hat through the l1 gain sum_k ||C A^k||_1 (the start
        # x = x0 theta_s is one such error, bounded alike)
        per_tick = (3 * q["x_ecm"] / 2
                    + max(q["c_ecm_a00"] + q["c_ecm_a01"],
                          q["c_ecm_a10"] + q["c_ecm_a11"]) / 2 * R["x_ecm"]
                    + max(q["c_ecm_b0"], q["c_ecm_b1"]) / 2 * R["theta_s"])
        start = (q["x_ecm"] / 2 + max(q["c_ecm_x00"], q["c_ecm_x01"]) / 2 * R["theta_s"])
        eps_tau = (l1c * (per_tick + start) + l1y * eps_s
                   + term("c_ecm_d", "theta_s", eps_s, "tau_hat") + 2 * q["tau_hat"] / 2
                   + (q["c_ecm_c0"] + q["c_ecm_c1"]) / 2 * R["x_ecm"])
        eps_e = eps_t + eps_tau + q["e_torque"]
        eps_i = n * term("c_torque_ki_t", "e_torque", eps_e, "i_torque")
        eps_v = term("c_torque_kp", "e_torque", eps_e, "v_torque") + eps_i + q["v_torque"]
        return filters(eps_v, spec.omega_ref_max) + q["omega_ref"] / 2
    if loop == "position":
        eps_th = q["theta"] / 2
        eps_e = 2 * eps_th
        # the increment theta_l - theta_prev is exact (one format); its range is omega_l's
        eps_om = (R["c_position_inv_dt"] * 2 * eps_th
                  + q["c_position_inv_dt"] / 2 * R["omega_l"] * spec.position_dt
                  + q["omega_l"] / 2)
        eps_v = (term("c_position_k_p", "e_position", eps_e, "v_position")
                 + term("c_position_d_p", "omega_l", eps_om, "v_position"))
        return filters(eps_v, R["v_position"]) + q["tau_des"] / 2
    raise KeyError(loop)
