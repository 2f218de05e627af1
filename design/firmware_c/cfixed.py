"""The fixed-point (q31, q15) body of the generated C: words, binary points, ``init``, ``step``.

A q31 export stores every signal, state and coefficient in an ``int32_t`` and multiplies in
``int64_t``; q15 in ``int16_t`` and ``int32_t``. ``JL_QF_<NAME>`` is the binary point of each
(value = raw 2^-QF; the table with ranges and their sources is in the header's comments,
:mod:`design.firmware_c.scaling`). Every product is rounded to nearest into the format of the
signal it feeds, every store saturates and counts (``n_overflow``; zero by construction).
Right shifts of negative values are arithmetic (implementation-defined in C99; gcc, clang,
armcc and IAR shift arithmetically), left shifts are written as multiplications. The
coefficients are computed in double in ``init`` from the header's constants. May import the
standard library, :mod:`design.firmware_c.scaling` and :mod:`design.firmware_c.cshared`.
"""

from __future__ import annotations

from design.firmware_c.cshared import ECM_TUSTIN_C, PROTOTYPES_C, TELEMETRY_C
from design.firmware_c.scaling import Scaling, filter_input, section_name

__all__ = ["header_body", "source_body"]


def _sh(c: str, x: str, y: str) -> str:
    """The shift of the product coefficient c times signal x into signal y."""
    return f"(JL_QF_{c.upper()} + JL_QF_{x.upper()} - JL_QF_{y.upper()})"


def _al(x: str, y: str) -> str:
    return f"(JL_QF_{x.upper()} - JL_QF_{y.upper()})"


def _table(scaling: Scaling) -> str:
    lines = [f"/* Fixed point {scaling.numeric}: value = raw * 2^-QF. Signals and states "
             "(range: the largest magnitude; by construction or from the twin):",
             f" *   {'name':<12} {'range':>12} {'unit':<6} {'QF':>4}  {'LSB':>10}  source"]
    for s in scaling.signals:
        lines.append(f" *   {s.name:<12} {s.range:>12.6g} {s.unit:<6} {s.frac_bits:>4}  "
                     f"{s.lsb:>10.3g}  {s.source}")
    lines.append(" * Coefficients (computed in init from the constants above):")
    for c in scaling.coefficients:
        lines.append(f" *   {c.name:<18} {c.range:>12.6g} {c.frac_bits:>4}")
    lines.append(" */")
    for s in scaling.signals + scaling.coefficients:
        lines.append(f"#define JL_QF_{s.name.upper()} {s.frac_bits}")
    return "\n".join(lines)


def _filt_fields(n: int) -> str:
    """The state struct's biquads (words in their own formats) and the limit in the last
    section's format; nothing without filters."""
    return (f"\n    jl_biquad filt[{n}];\n    jl_acc f_limit;   /* the output limit in the last "
            "section's format */") if n else ""


def header_body(spec, n_filt: dict[str, int], scaling: Scaling) -> str:
    del spec
    w = scaling.word_bits
    word, acc = ("int32_t", "int64_t") if w == 32 else ("int16_t", "int32_t")
    wmax = "INT32_MAX" if w == 32 else "INT16_MAX"
    wmin = "INT32_MIN" if w == 32 else "INT16_MIN"
    return f"""{_table(scaling)}

typedef {word} jl_value;   /* one stored value */
typedef {acc} jl_acc;    /* products and sums */
#define JL_WORD_MAX ((jl_acc){wmax})
#define JL_WORD_MIN ((jl_acc){wmin})

/* backward-Euler PI with clamping anti-windup (as the float export); the output is clipped to
 * +-limit and the integral keeps its value when the error would drive it further */
typedef struct {{ jl_value c_kp, c_ki_t, integral; jl_acc limit; uint32_t n_saturated; }} jl_pi;

/* one biquad, direct form II transposed: y = b0 x + z1; z1 = b1 x - a1 y + z2; z2 = b2 x - a2 y;
 * every coefficient and state in its own format (JL_QF_C_F_<LOOP><j>_*, JL_QF_F_<LOOP><j>_*) */
typedef struct {{ jl_value b0, b1, b2, a1, a2, z1, z2; }} jl_biquad;

typedef struct {{
    jl_pi pi;
    jl_value c_inv_dt, c_ffp_slope, c_ffn_slope, ffp_offset, ffn_offset, omega_hat;
    uint32_t n_overflow;{_filt_fields(n_filt["speed"])}
}} jl_speed_state;

typedef struct {{
    jl_pi pi;
    jl_value c_ad[2][2], c_bd[2], c_cd[2], c_dd, c_x0[2], x[2], tau_hat, tau_des_max;
    uint32_t n_overflow;
    int started;{_filt_fields(n_filt["torque"])}
}} jl_torque_state;

typedef struct {{
    jl_value c_k_p, c_d_p, c_inv_dt, theta_prev;
    jl_acc limit;
    uint32_t n_saturated, n_overflow;
    int started;{_filt_fields(n_filt["position"])}
}} jl_position_state;

{PROTOTYPES_C}"""


def _filters_c(loop: str, n: int) -> str:
    """``jl_<loop>_filters``: the loop's biquads unrolled (each section's shifts are its own
    formats' macros); from the input's format (``v_<loop>``) to the last section's."""
    if not n:
        return ""
    lines = [f"/* the {loop} loop's biquads (DF2T), each product rounded into the format it feeds",
             " * (JL_QF_F_* in the table above) */",
             f"static jl_acc jl_{loop}_filters(jl_biquad *f, jl_acc v, uint32_t *n)", "{",
             "    jl_value x = jl_sat(v, n), y, z1;"]
    for j in range(n):
        st, xin = section_name(loop, j), filter_input(loop, j)
        y, z1, z2 = st + "_y", st + "_z1", st + "_z2"
        c = {k: f"c_{st}_{k}" for k in ("b0", "b1", "b2", "a1", "a2")}
        lines += [
            f"    /* section {j}: {xin} -> {y} */",
            f"    y = jl_sat(jl_mul(f[{j}].b0, x, {_sh(c['b0'], xin, y)})"
            f" + jl_rshift(f[{j}].z1, {_al(z1, y)}), n);",
            f"    z1 = jl_sat(jl_mul(f[{j}].b1, x, {_sh(c['b1'], xin, z1)})",
            f"                - jl_mul(f[{j}].a1, y, {_sh(c['a1'], y, z1)})"
            f" + jl_rshift(f[{j}].z2, {_al(z2, z1)}), n);",
            f"    f[{j}].z2 = jl_sat(jl_mul(f[{j}].b2, x, {_sh(c['b2'], xin, z2)})",
            f"                     - jl_mul(f[{j}].a2, y, {_sh(c['a2'], y, z2)}), n);",
            f"    f[{j}].z1 = z1;",
            "    x = y;"]
    lines += ["    return (jl_acc)x;", "}", "", ""]
    return "\n".join(lines)


def _filters_init(loop: str, n: int, limit: str) -> str:
    if not n:
        return ""
    L = loop.upper()
    lines = []
    for j in range(n):
        st = section_name(loop, j).upper()
        for k in ("b0", "b1", "b2", "a1", "a2"):
            lines.append(f"    s->filt[{j}].{k} = jl_q(JL_{L}_F{j}_{k.upper()}, "
                         f"JL_QF_C_{st}_{k.upper()});")
        lines.append(f"    s->filt[{j}].z1 = 0;")
        lines.append(f"    s->filt[{j}].z2 = 0;")
    last = section_name(loop, n - 1).upper()
    lines.append(f"    s->f_limit = (jl_acc)jl_q({limit}, JL_QF_{last}_Y);")
    return "\n" + "\n".join(lines)


def _filtered_out(loop: str, n: int, counter: str, out: str, v_fmt: str) -> str:
    """The loop's output: without filters ``v`` (format ``v_fmt``) into ``out``; with filters
    the biquads, the limit again (counted once a tick with the PI's, as the reference), then
    into ``out``."""
    if not n:
        return f"    return jl_sat(jl_rshift(v, {_al(v_fmt, out)}), n);"
    last = section_name(loop, n - 1) + "_y"
    return f"""    v = jl_{loop}_filters(s->filt, v, n);
    if (v > s->f_limit) {{
        v = s->f_limit;
        hit = 1;
    }} else if (v < -s->f_limit) {{
        v = -s->f_limit;
        hit = 1;
    }}
    if (hit && {counter} == n_before) {{
        ++{counter};
    }}
    return jl_sat(jl_rshift(v, {_al(last, out)}), n);"""


def source_body(spec, n_filt: dict[str, int], scaling: Scaling) -> str:
    del spec, scaling
    ns, nt, npos = n_filt["speed"], n_filt["torque"], n_filt["position"]
    hit_s = "\n    uint32_t n_before = s->pi.n_saturated;\n    int hit = 0;" if ns else ""
    hit_t = "\n    uint32_t n_before = s->pi.n_saturated;\n    int hit = 0;" if nt else ""
    hit_p = "\n    uint32_t n_before = s->n_saturated;\n    int hit = 0;" if npos else ""
    filters_c = _filters_c("speed", ns) + _filters_c("torque", nt) + _filters_c("position", npos)
    if npos:
        pos_tail = _filtered_out("position", npos, "s->n_saturated", "tau_des", "v_position")
    else:
        pos_tail = f"""    if (v > s->limit) {{
        v = s->limit;
        s->n_saturated++;
    }} else if (v < -s->limit) {{
        v = -s->limit;
        s->n_saturated++;
    }}
    return jl_sat(jl_rshift(v, {_al('v_position', 'tau_des')}), n);"""
    return f"""static double jl_pow2(int f)
{{
    double p = 1.0;
    while (f > 0) {{
        p *= 2.0;
        --f;
    }}
    while (f < 0) {{
        p *= 0.5;
        ++f;
    }}
    return p;
}}

/* round(v 2^f) to the nearest word, saturated (init only) */
static jl_value jl_q(double v, int f)
{{
    double x = v * jl_pow2(f);
    if (x >= (double)JL_WORD_MAX) {{
        return (jl_value)JL_WORD_MAX;
    }}
    if (x <= (double)JL_WORD_MIN) {{
        return (jl_value)JL_WORD_MIN;
    }}
    return (jl_value)(x >= 0.0 ? (jl_acc)(x + 0.5) : -(jl_acc)(-x + 0.5));
}}

/* a 2^-sh rounded to nearest (half up); sh < 0 scales up */
static jl_acc jl_rshift(jl_acc a, int sh)
{{
    if (sh > 0) {{
        return (a + ((jl_acc)1 << (sh - 1))) >> sh;
    }}
    if (sh < 0) {{
        return a * ((jl_acc)1 << -sh);
    }}
    return a;
}}

static jl_acc jl_mul(jl_value c, jl_value x, int sh)
{{
    return jl_rshift((jl_acc)c * (jl_acc)x, sh);
}}

static jl_value jl_sat(jl_acc a, uint32_t *n_overflow)
{{
    if (a > JL_WORD_MAX) {{
        ++*n_overflow;
        return (jl_value)JL_WORD_MAX;
    }}
    if (a < JL_WORD_MIN) {{
        ++*n_overflow;
        return (jl_value)JL_WORD_MIN;
    }}
    return (jl_value)a;
}}

/* v (the PI's output before the limit) clipped with conditional integration */
static jl_acc jl_pi_limit(jl_pi *pi, jl_acc v, jl_value e, jl_value *i_new)
{{
    if (v > pi->limit) {{
        v = pi->limit;
        pi->n_saturated++;
        if (e > 0) {{
            *i_new = pi->integral;
        }}
    }} else if (v < -pi->limit) {{
        v = -pi->limit;
        pi->n_saturated++;
        if (e < 0) {{
            *i_new = pi->integral;
        }}
    }}
    pi->integral = *i_new;
    return v;
}}

{ECM_TUSTIN_C}
{filters_c}void jl_speed_init(jl_speed_state *s)
{{
    double scale = JL_MOTOR_R / (JL_MOTOR_K_T * JL_MOTOR_V);
    s->pi.c_kp = jl_q(JL_SPEED_K, JL_QF_C_SPEED_KP);
    s->pi.c_ki_t = jl_q(JL_SPEED_I * JL_SPEED_DT, JL_QF_C_SPEED_KI_T);
    s->pi.integral = 0;
    s->pi.limit = (jl_acc)jl_q(JL_SPEED_U_MAX, JL_QF_V_SPEED);
    s->pi.n_saturated = 0u;
    s->c_inv_dt = jl_q(1.0 / JL_SPEED_DT, JL_QF_C_SPEED_INV_DT);
    s->c_ffp_slope = jl_q(scale * JL_FF_POS_SLOPE, JL_QF_C_FFP_SLOPE);
    s->c_ffn_slope = jl_q(scale * JL_FF_NEG_SLOPE, JL_QF_C_FFN_SLOPE);
    s->ffp_offset = jl_q(scale * JL_FF_POS_OFFSET, JL_QF_FF);
    s->ffn_offset = jl_q(scale * JL_FF_NEG_OFFSET, JL_QF_FF);
    s->omega_hat = 0;
    s->n_overflow = 0u;{_filters_init("speed", ns, "JL_SPEED_U_MAX")}
}}

jl_value jl_speed_step(jl_speed_state *s, jl_value omega_ref, jl_value dtheta_m)
{{
    uint32_t *n = &s->n_overflow;
    jl_value w, ff = 0, e, i_new;
    jl_acc v;{hit_s}
    w = jl_sat(jl_mul(s->c_inv_dt, dtheta_m, {_sh('c_speed_inv_dt', 'dtheta_m', 'omega_hat')}),
               n);
    if (w > 0) {{
        ff = jl_sat(jl_mul(s->c_ffp_slope, w, {_sh('c_ffp_slope', 'omega_hat', 'ff')})
                    + s->ffp_offset, n);
    }} else if (w < 0) {{
        ff = jl_sat(jl_mul(s->c_ffn_slope, w, {_sh('c_ffn_slope', 'omega_hat', 'ff')})
                    + s->ffn_offset, n);
    }}
    e = jl_sat(jl_rshift(omega_ref, {_al('omega_ref', 'e_speed')})
               - jl_rshift(w, {_al('omega_hat', 'e_speed')}), n);
    i_new = jl_sat((jl_acc)s->pi.integral
                   + jl_mul(s->pi.c_ki_t, e, {_sh('c_speed_ki_t', 'e_speed', 'i_speed')}), n);
    v = jl_mul(s->pi.c_kp, e, {_sh('c_speed_kp', 'e_speed', 'v_speed')})
        + jl_rshift(i_new, {_al('i_speed', 'v_speed')}) + jl_rshift(ff, {_al('ff', 'v_speed')});
    v = jl_pi_limit(&s->pi, v, e, &i_new);
    s->omega_hat = w;
{_filtered_out("speed", ns, "s->pi.n_saturated", "u", "v_speed")}
}}

void jl_torque_init(jl_torque_state *s)
{{
    double ad[2][2], bd[2], cd[2], dd, x0[2];
    int r, k;
    static const int qf_a[2][2] = {{{{JL_QF_C_ECM_A00, JL_QF_C_ECM_A01}},
                                    {{JL_QF_C_ECM_A10, JL_QF_C_ECM_A11}}}};
    static const int qf_b[2] = {{JL_QF_C_ECM_B0, JL_QF_C_ECM_B1}};
    static const int qf_c[2] = {{JL_QF_C_ECM_C0, JL_QF_C_ECM_C1}};
    jl_ecm_tustin(ad, bd, cd, &dd, x0);
    s->c_x0[0] = jl_q(x0[0], JL_QF_C_ECM_X00);
    s->c_x0[1] = jl_q(x0[1], JL_QF_C_ECM_X01);
    for (r = 0; r < 2; ++r) {{
        for (k = 0; k < 2; ++k) {{
            s->c_ad[r][k] = jl_q(ad[r][k], qf_a[r][k]);
        }}
        s->c_bd[r] = jl_q(bd[r], qf_b[r]);
        s->c_cd[r] = jl_q(cd[r], qf_c[r]);
        s->x[r] = 0;
    }}
    s->c_dd = jl_q(dd, JL_QF_C_ECM_D);
    s->pi.c_kp = jl_q(JL_TORQUE_K, JL_QF_C_TORQUE_KP);
    s->pi.c_ki_t = jl_q(JL_TORQUE_I * JL_TORQUE_DT, JL_QF_C_TORQUE_KI_T);
    s->pi.integral = 0;
    s->pi.limit = (jl_acc)jl_q(JL_OMEGA_REF_MAX, JL_QF_V_TORQUE);
    s->pi.n_saturated = 0u;
    s->tau_des_max = jl_q(JL_TAU_DES_MAX, JL_QF_TAU_DES);
    s->tau_hat = 0;
    s->n_overflow = 0u;
    s->started = 0;{_filters_init("torque", nt, "JL_OMEGA_REF_MAX")}
}}

jl_value jl_torque_step(jl_torque_state *s, jl_value tau_des, jl_value theta_s)
{{
    uint32_t *n = &s->n_overflow;
    jl_value x0, x1, e, i_new;
    jl_acc v;{hit_t}
    if (!s->started) {{  /* start at rest under the first torsion sample */
        s->x[0] = jl_sat(jl_mul(s->c_x0[0], theta_s, {_sh('c_ecm_x00', 'theta_s', 'x_ecm')}), n);
        s->x[1] = jl_sat(jl_mul(s->c_x0[1], theta_s, {_sh('c_ecm_x01', 'theta_s', 'x_ecm')}), n);
        s->started = 1;
    }}
    x0 = s->x[0];
    x1 = s->x[1];
    s->tau_hat = jl_sat(jl_mul(s->c_cd[0], x0, {_sh('c_ecm_c0', 'x_ecm', 'tau_hat')})
                        + jl_mul(s->c_cd[1], x1, {_sh('c_ecm_c1', 'x_ecm', 'tau_hat')})
                        + jl_mul(s->c_dd, theta_s, {_sh('c_ecm_d', 'theta_s', 'tau_hat')}), n);
    s->x[0] = jl_sat(jl_mul(s->c_ad[0][0], x0, {_sh('c_ecm_a00', 'x_ecm', 'x_ecm')})
                     + jl_mul(s->c_ad[0][1], x1, {_sh('c_ecm_a01', 'x_ecm', 'x_ecm')})
                     + jl_mul(s->c_bd[0], theta_s, {_sh('c_ecm_b0', 'theta_s', 'x_ecm')}), n);
    s->x[1] = jl_sat(jl_mul(s->c_ad[1][0], x0, {_sh('c_ecm_a10', 'x_ecm', 'x_ecm')})
                     + jl_mul(s->c_ad[1][1], x1, {_sh('c_ecm_a11', 'x_ecm', 'x_ecm')})
                     + jl_mul(s->c_bd[1], theta_s, {_sh('c_ecm_b1', 'theta_s', 'x_ecm')}), n);
    if (tau_des > s->tau_des_max) {{
        tau_des = s->tau_des_max;
    }} else if (tau_des < -s->tau_des_max) {{
        tau_des = (jl_value)-s->tau_des_max;
    }}
    e = jl_sat(jl_rshift(tau_des, {_al('tau_des', 'e_torque')})
               - jl_rshift(s->tau_hat, {_al('tau_hat', 'e_torque')}), n);
    i_new = jl_sat((jl_acc)s->pi.integral
                   + jl_mul(s->pi.c_ki_t, e, {_sh('c_torque_ki_t', 'e_torque', 'i_torque')}), n);
    v = jl_mul(s->pi.c_kp, e, {_sh('c_torque_kp', 'e_torque', 'v_torque')})
        + jl_rshift(i_new, {_al('i_torque', 'v_torque')});
    v = jl_pi_limit(&s->pi, v, e, &i_new);
{_filtered_out("torque", nt, "s->pi.n_saturated", "omega_ref", "v_torque")}
}}

void jl_position_init(jl_position_state *s)
{{
    s->c_k_p = jl_q(JL_POSITION_K_P, JL_QF_C_POSITION_K_P);
    s->c_d_p = jl_q(JL_POSITION_D_P, JL_QF_C_POSITION_D_P);
    s->c_inv_dt = jl_q(1.0 / JL_POSITION_DT, JL_QF_C_POSITION_INV_DT);
    s->limit = (jl_acc)jl_q(JL_TAU_DES_MAX, JL_QF_V_POSITION);
    s->theta_prev = 0;
    s->n_saturated = 0u;
    s->n_overflow = 0u;
    s->started = 0;{_filters_init("position", npos, "JL_TAU_DES_MAX")}
}}

jl_value jl_position_step(jl_position_state *s, jl_value theta_ref, jl_value theta_l)
{{
    uint32_t *n = &s->n_overflow;
    jl_value om_l = 0, e;
    jl_acc v;{hit_p}
    if (s->started) {{
        jl_value d = jl_sat((jl_acc)theta_l - (jl_acc)s->theta_prev, n);
        om_l = jl_sat(jl_mul(s->c_inv_dt, d, {_sh('c_position_inv_dt', 'theta', 'omega_l')}), n);
    }}
    s->started = 1;
    s->theta_prev = theta_l;
    e = jl_sat(jl_rshift(theta_ref, {_al('theta', 'e_position')})
               - jl_rshift(theta_l, {_al('theta', 'e_position')}), n);
    v = jl_mul(s->c_k_p, e, {_sh('c_position_k_p', 'e_position', 'v_position')})
        - jl_mul(s->c_d_p, om_l, {_sh('c_position_d_p', 'omega_l', 'v_position')});
{pos_tail}
}}

{TELEMETRY_C}"""
