"""The sampled cascade with its position loop: speed, torque and position at their own rates.

The firmware runs the speed PI every ``T_omega`` (1 ms), the torque PI every ``T_tau`` (4 ms)
and the position PD (eq. 5.12) every ``T_p`` (6 ms, Section 5.3.3). With integer rate ratios
``n_tau = T_tau/T_omega`` and ``n_p = T_p/T_omega`` the sampled cascade is *periodic* with the
hyper-period ``H = lcm(n_tau, n_p) T_omega`` (12 ms): one base period is a linear map of the
whole state, different at the ticks where the torque and/or the position controller run.
Their product over ``H`` (the monodromy matrix) is exact at the sample instants for the linear
plant, and the sampled loop is stable iff its spectral radius is below 1 (Floquet).

Per base tick (the order of :func:`sysid.simulate.simulate_cascade`): the position law reads
the sampled load angle and updates the held torque demand; the torque law reads the sampled
torsion (the Tustin ECM of the firmware) and updates the held speed reference; the speed loop
(ZOH plant, backward-difference speed estimate, backward-Euler PI, its computation delay)
advances one period. Each controller's output passes its computation delay of
``delay_samples`` of its own period (``z^-d``), as in the speed and torque loop verdicts. The
position law is the PD of eq. (5.12) on the backward-difference load speed
``(theta_k - theta_{k-1})/T_p``, as in the twin. The speed and torque loops' firmware filters
(``speed_filters``, ``torque_filters``) sit on their PI's output, before the delay, as in the
loop verdicts (:func:`design.drive.filters.firmware_controller`); the position loop's
(``position_filters``) on the PD's output, before its delay, at the position rate.

May import: control, numpy, :mod:`design.drive.plant`, :mod:`design.drive.sampled`,
:mod:`design.drive.filters`,
:mod:`sysid.errors`, :mod:`sysid.models` and the standard library.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import control as ct
import numpy as np

from design.drive.filters import FirmwareFilter, filter_system, firmware_controller
from design.drive.plant import DEFAULT_OPTIONS, PDGains, PIGains, PlantOptions, drive_block
from design.drive.sampled import (
    close_discrete_speed_loop,
    delay,
    discrete_ecm,
    zoh_with_speed_estimate,
)
from sysid.errors import ProjectError
from sysid.models import DriveModel

__all__ = ["SampledCascade", "sampled_cascade"]


def _ratio(T: float, base: float, what: str) -> int:
    n = int(round(T / base))
    if n < 1 or abs(n * base - T) > 1e-9 * T:
        raise ProjectError(f"{what} = {T:g} s must be a whole multiple of the speed loop's "
                           f"{base:g} s")
    return n


def _law_with_delay(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, d: int, T: float,
                    filters: tuple[FirmwareFilter, ...] = ()) -> tuple[np.ndarray, ...]:
    """The law ``(A, B, C, D)`` at ``T``, then its firmware ``filters``, then ``z^-d``."""
    s = ct.ss(A, B, C, D, T)
    if filters:
        s = ct.series(s, filter_system(filters, dt=T))
    s = ct.series(s, delay(d, T))
    return tuple(np.atleast_2d(np.asarray(M, float)) for M in (s.A, s.B, s.C, s.D))


@dataclass(frozen=True)
class SampledCascade:
    """The periodic sampled cascade: ``monodromy`` over ``period_s`` (the hyper-period),
    its eigenvalues and the spectral radius (stable iff ``< 1``)."""

    monodromy: np.ndarray
    period_s: float
    eigenvalues: np.ndarray
    #: per base tick of the hyper-period: the map of the whole state, the column by which a
    #: position reference theta_ref enters (zeros without an outer loop), and the row of the
    #: sampled load angle theta_l (free load; zeros otherwise) -- for :meth:`position_step`
    ticks: tuple[np.ndarray, ...] = ()
    reference: tuple[np.ndarray, ...] = ()
    theta_l_row: np.ndarray | None = None

    def position_step(self, n: int, theta_ref: float = 1.0) -> np.ndarray:
        """The sampled load angle at the first ``n`` base ticks after a step of the position
        reference at tick 0, from rest (the same tick maps as the monodromy)."""
        x = np.zeros(self.monodromy.shape[0])
        y = np.empty(n)
        for k in range(n):
            y[k] = float(self.theta_l_row @ x)
            j = k % len(self.ticks)
            x = self.ticks[j] @ x + self.reference[j] * theta_ref
        return y

    @property
    def spectral_radius(self) -> float:
        return float(np.max(np.abs(self.eigenvalues))) if self.eigenvalues.size else 0.0

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1.0 - 1e-9

    @property
    def decay_rate_1_s(self) -> float:
        r = self.spectral_radius
        return -math.log(r) / self.period_s if r > 0 else math.inf


@functools.lru_cache(maxsize=8)
def _inner_parts(model: DriveModel, speed: PIGains, torque: PIGains, speed_dt: float,
                 torque_dt: float, speed_delay: int, torque_delay: int, load: str,
                 options: PlantOptions, speed_filters: tuple[FirmwareFilter, ...] = (),
                 torque_filters: tuple[FirmwareFilter, ...] = ()) -> tuple[np.ndarray, ...]:
    """The parts that do not depend on the position gains (cached: the range scan evaluates
    81 PD gains on them): the closed 1 ms speed loop, the Tustin ECM and the torque PI with
    its delay, as read-only matrices."""
    outs = ("omega_m", "theta_s") + (("theta_l",) if load == "free" else ())
    blk = drive_block(model, load=load, options=options, outputs=outs)
    Hd = zoh_with_speed_estimate(blk, speed_dt, sampled_rows=tuple(range(1, len(outs))))
    W = close_discrete_speed_loop(Hd, speed, delay_samples=speed_delay, filters=speed_filters)
    E = discrete_ecm(model.ecm, torque_dt)
    pi = firmware_controller(torque, torque_filters, dt=torque_dt)
    mats = tuple(np.atleast_2d(np.array(M, dtype=float)) for M in (
        W.A, W.B, W.C, W.D, E.A, E.B, E.C, E.D,
        *_law_with_delay(pi.A, pi.B, pi.C, pi.D, torque_delay, torque_dt)))
    for M in mats:
        M.setflags(write=False)
    return mats


def sampled_cascade(model: DriveModel, speed: PIGains, torque: PIGains, outer: PDGains | None,
                    *, speed_dt: float = 1e-3, torque_dt: float = 4e-3,
                    position_dt: float = 6e-3, speed_delay: int = 1, torque_delay: int = 1,
                    position_delay: int = 1, load: str = "free",
                    options: PlantOptions = DEFAULT_OPTIONS,
                    speed_filters: tuple[FirmwareFilter, ...] = (),
                    torque_filters: tuple[FirmwareFilter, ...] = (),
                    position_filters: tuple[FirmwareFilter, ...] = ()) -> SampledCascade:
    """The sampled speed/torque/position cascade (``outer`` None: the torque loop alone);
    ``position_filters``: the PD's firmware filters, their states sampled at ``position_dt``
    (updated at the position ticks only)."""
    n_t = _ratio(torque_dt, speed_dt, "the torque loop's sample time")
    n_p = _ratio(position_dt, speed_dt, "[design.position].sample_time_s") if outer else 1
    H = math.lcm(n_t, n_p)
    key = (model, speed, torque, float(speed_dt), float(torque_dt), int(speed_delay),
           int(torque_delay), load, options, tuple(speed_filters), tuple(torque_filters))
    try:
        Aw, Bw, Cw, Dw, Ae, Be, Ce, De, At, Bt, Ct, Dt = _inner_parts(*key)
    except TypeError:  # pragma: no cover - unhashable model: build without the cache
        Aw, Bw, Cw, Dw, Ae, Be, Ce, De, At, Bt, Ct, Dt = _inner_parts.__wrapped__(*key)
    if outer is not None:
        # PD on the backward difference: x = theta_{k-1}; tau = -(k_p + d_p/T) theta + d_p/T x
        g = outer.d_p / position_dt
        Ap, Bp, Cp, Dp = _law_with_delay(np.zeros((1, 1)), np.ones((1, 1)), np.array([[g]]),
                                         np.array([[-(outer.k_p + g)]]), position_delay,
                                         position_dt, tuple(position_filters))
        # the reference input of the same law, k_p theta_ref (eq. 5.12: not differentiated)
        _, Bp2, _, Dp2 = _law_with_delay(np.zeros((1, 1)), np.array([[1.0, 0.0]]),
                                         np.array([[g]]),
                                         np.array([[-(outer.k_p + g), outer.k_p]]),
                                         position_delay, position_dt, tuple(position_filters))
    else:
        Ap = Bp = Cp = Dp = np.zeros((0, 0))
    # state blocks: speed loop s, ECM e, torque law f, held omega_ref uw, position law p,
    # held torque demand ut
    sizes = [Aw.shape[0], Ae.shape[0], At.shape[0], 1, Ap.shape[0], 1 if outer else 0]
    off = np.cumsum([0] + sizes)
    N = int(off[-1])
    S, Ei, F, UW, P, UT = (slice(int(off[i]), int(off[i + 1])) for i in range(6))

    def rows(j: int) -> np.ndarray:
        """Sampled output j of the speed loop as a row on the full state."""
        r = np.zeros(N)
        r[S] = Cw[j]
        r[UW] = Dw[j, 0]
        return r

    # speed tick: s <- Aw s + Bw uw
    Ms = np.eye(N)
    Ms[S, S] = Aw
    Ms[S, UW] = Bw
    # torque tick: tau_hat = Ce e + De theta_s; err = ut - tau_hat (reference 0 without an
    # outer loop); e <- Ae e + Be theta_s; omega_ref = Ct f + Dt err; f <- At f + Bt err
    th_s = rows(1)
    tau_hat = np.zeros((1, N))
    tau_hat[0, Ei] = Ce[0]
    tau_hat += De[0, 0] * th_s
    err = -tau_hat.copy()
    if outer is not None:
        err[0, UT] += 1.0
    Mt = np.eye(N)
    Mt[Ei, :] = 0.0
    Mt[Ei, Ei] = Ae
    Mt[Ei, :] += Be @ th_s[None, :]
    Mt[F, :] = Bt @ err
    Mt[F, F] += At
    Mt[UW, :] = Dt @ err
    Mt[UW, F] += Ct
    # position tick: theta_l sampled; tau_des = Cp p + Dp theta; p <- Ap p + Bp theta
    Mp = np.eye(N)
    if outer is not None:
        th_l = rows(2)[None, :]
        Mp[P, :] = Bp @ th_l
        Mp[P, P] += Ap
        Mp[UT, :] = Dp @ th_l
        Mp[UT, P] += Cp
    Rp = np.zeros(N)
    if outer is not None:
        Rp[P] = Bp2[:, 1]
        Rp[UT] = Dp2[:, 1]
    Phi = np.eye(N)
    ticks, refs = [], []
    for k in range(H):
        M, R = Ms, np.zeros(N)
        if k % n_t == 0:
            M = M @ Mt
        if outer is not None and k % n_p == 0:
            M, R = M @ Mp, M @ Rp
        Phi = M @ Phi
        ticks.append(M)
        refs.append(R)
    return SampledCascade(monodromy=Phi, period_s=H * speed_dt,
                          eigenvalues=np.linalg.eigvals(Phi), ticks=tuple(ticks),
                          reference=tuple(refs),
                          theta_l_row=rows(2) if load == "free" else np.zeros(N))
