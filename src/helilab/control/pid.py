"""Discrete PID control with output saturation and back-calculation anti-windup.

Per channel, at each tick of period ``Ts`` [s], with error ``e = r - y``::

    D_k = (T_f D_{k-1} - k_d (y_k - y_{k-1})) / (T_f + Ts)   derivative on the measurement,
                                                           filtered (backward Euler of
                                                           -k_d s / (T_f s + 1))
    v   = u_0 + k_p e + I_k + D_k                          unsaturated command
    u   = clip(v, u_lo, u_hi)                              applied command
    I_{k+1} = I_k + Ts (k_i e + k_aw (u - v))              integral with back-calculation

Back-calculation (Astrom and Hagglund) bleeds the integrator while the output saturates, so
it does not wind up; ``k_aw = 0`` turns anti-windup off. The derivative acts on the
measurement, not the error, so set-point steps give no derivative kick. The update lives in
one compiled function, :func:`pid_step`, shared by the simulator part :func:`pid_controller`
and the Python class :class:`DiscretePID`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from helilab.errors import ConfigurationError

#: Per-channel layout in the parameter vector.
CHANNEL_FIELDS = ("kp", "ki", "kd", "tf", "u_lo", "u_hi", "kaw", "u0", "y_index", "r_index")
_NF = len(CHANNEL_FIELDS)
#: Per-channel controller state: integral, filtered derivative, previous measurement, started.
_NS = 4


@njit(cache=True)
def pid_step(pc, s, r, y, ts):
    """One PID tick of one channel; returns ``(u_sat, v_unsat)`` and updates state ``s``.

    ``pc`` holds the channel fields :data:`CHANNEL_FIELDS`, ``s = [I, D, y_prev, started]``.
    """
    kp, ki, kd, tf = pc[0], pc[1], pc[2], pc[3]
    u_lo, u_hi, kaw, u0 = pc[4], pc[5], pc[6], pc[7]
    if s[3] == 0.0:  # first tick: no derivative from an unknown past
        s[2] = y
        s[3] = 1.0
    s[1] = (tf * s[1] - kd * (y - s[2])) / (tf + ts)
    s[2] = y
    e = r - y
    v = u0 + kp * e + s[0] + s[1]
    u = v
    if u > u_hi:
        u = u_hi
    elif u < u_lo:
        u = u_lo
    s[0] += ts * (ki * e + kaw * (u - v))
    return u, v


@njit(cache=True)
def pid_controller(t, xh, r, cs, p, u, aux):
    """Independent PID channels (a :mod:`helilab.sim` controller part).

    Layout: ``p = [n, Ts, channel_0 (10 fields) .. channel_{n-1}]`` with
    :data:`CHANNEL_FIELDS`; channel ``i`` drives ``u[i]`` from ``xh[y_index]`` and
    ``r[r_index]``. ``cs`` holds 4 values per channel. ``aux[i]`` logs the unsaturated
    command of channel ``i`` (``naux = n``).
    """
    n = int(p[0])
    ts = p[1]
    for i in range(n):
        pc = p[2 + i * _NF: 2 + (i + 1) * _NF]
        s = cs[i * _NS: (i + 1) * _NS]
        ui, vi = pid_step(pc, s, r[int(pc[9])], xh[int(pc[8])], ts)
        u[i] = ui
        if aux.size > i:
            aux[i] = vi


@dataclass(frozen=True)
class PIDGains:
    """Gains and limits of one channel.

    Attributes
    ----------
    kp : float
        Proportional gain [u/y].
    ki : float
        Integral gain [u/(y s)].
    kd : float
        Derivative gain [u s/y].
    tf : float
        Derivative filter time constant [s] (> 0).
    u_lo, u_hi : float
        Output limits [u].
    kaw : float or None
        Back-calculation gain [1/s]; ``None`` means ``ki / kp`` (tracking time ``T_i``), or
        ``1 / tf`` without proportional action; 0 disables anti-windup.
    u0 : float
        Constant output offset (e.g. a trim voltage) [u].
    """

    kp: float
    ki: float = 0.0
    kd: float = 0.0
    tf: float = 0.01
    u_lo: float = -np.inf
    u_hi: float = np.inf
    kaw: float | None = None
    u0: float = 0.0

    def __post_init__(self) -> None:
        vals = (self.kp, self.ki, self.kd, self.tf, self.u0)
        if not all(np.isfinite(v) for v in vals):
            raise ConfigurationError(f"PID gains must be finite, got {self}")
        if not self.tf > 0:
            raise ConfigurationError(f"PID derivative filter tf must be > 0 s, got {self.tf}")
        if not self.u_lo < self.u_hi:
            raise ConfigurationError(f"PID limits need u_lo < u_hi, got {self.u_lo}, {self.u_hi}")
        if self.kaw is not None and not (np.isfinite(self.kaw) and self.kaw >= 0):
            raise ConfigurationError(f"anti-windup gain kaw must be >= 0, got {self.kaw}")

    @property
    def back_calculation(self) -> float:
        """Effective anti-windup gain [1/s]."""
        if self.kaw is not None:
            return self.kaw
        return self.ki / self.kp if self.kp != 0 and self.ki != 0 else 1.0 / self.tf


def pack_pid(channels: list[PIDGains], ts: float, y_index: list[int],
             r_index: list[int] | None = None) -> np.ndarray:
    """Parameter vector of :func:`pid_controller` (channel ``i`` drives ``u[i]``).

    Parameters
    ----------
    channels : list of PIDGains
        One per command.
    ts : float
        Controller period [s].
    y_index : list of int
        Entry of the measurement read by each channel.
    r_index : list of int, optional
        Entry of the reference of each channel (default ``0, 1, ...``).
    """
    if not ts > 0:
        raise ConfigurationError(f"PID period must be > 0 s, got {ts}")
    r_index = list(range(len(channels))) if r_index is None else list(r_index)
    if not (len(channels) == len(y_index) == len(r_index)) or not channels:
        raise ConfigurationError("one y_index and r_index per PID channel are needed")
    rows = []
    for g, yi, ri in zip(channels, y_index, r_index, strict=True):
        lo = -1e300 if not np.isfinite(g.u_lo) else g.u_lo  # finite for the kernel
        hi = 1e300 if not np.isfinite(g.u_hi) else g.u_hi
        rows.append([g.kp, g.ki, g.kd, g.tf, lo, hi, g.back_calculation, g.u0, yi, ri])
    return np.concatenate([[len(channels), ts], np.ravel(rows)]).astype(np.float64)


def pid_state_size(n_channels: int) -> int:
    """Length of the controller state vector ``cs`` for ``n_channels``."""
    return _NS * n_channels


class DiscretePID:
    """One PID channel stepped from Python (same update as the compiled part).

    >>> pid = DiscretePID(PIDGains(kp=2.0), ts=0.01)
    >>> pid.step(1.0, 0.25)
    1.5
    """

    def __init__(self, gains: PIDGains, ts: float) -> None:
        self.gains = gains
        self.ts = float(ts)
        self._p = pack_pid([gains], ts, [0])[2:]
        self.state = np.zeros(_NS)
        self.last_unsaturated = 0.0

    def reset(self) -> None:
        """Forget the integral, derivative and previous measurement."""
        self.state[:] = 0.0

    def step(self, r: float, y: float) -> float:
        """Command [u] for reference ``r`` and measurement ``y`` at this tick."""
        if not (np.isfinite(r) and np.isfinite(y)):
            raise ConfigurationError(f"PID reference and measurement must be finite, got {r}, {y}")
        u, v = pid_step(self._p, self.state, float(r), float(y), self.ts)
        self.last_unsaturated = float(v)
        return float(u)


def design_axis_pid(a: float, b: float, omega: float) -> tuple[float, float, float]:
    """PID gains placing a triple closed-loop pole at ``-omega`` for ``b / (s (s + a))``.

    With ``C = k_p + k_i / s + k_d s`` the characteristic polynomial is
    ``s^3 + (a + b k_d) s^2 + b k_p s + b k_i = (s + omega)^3``, so ``k_p = 3 omega^2 / b``,
    ``k_i = omega^3 / b``, ``k_d = (3 omega - a) / b`` (derivative filter neglected).

    Parameters
    ----------
    a : float
        Damping pole of the axis [1/s] (``B / J``).
    b : float
        Input gain [rad/(V s^2)] (``K / J``), non-zero, either sign.
    omega : float
        Desired closed-loop pole magnitude [rad/s] (> 0).

    Returns
    -------
    (kp, ki, kd) : tuple of float
        [V/rad, V/(rad s), V s/rad].
    """
    if not (np.isfinite(a) and np.isfinite(b) and b != 0):
        raise ConfigurationError(f"axis input gain b must be finite and non-zero, got {b}")
    if not omega > 0:
        raise ConfigurationError(f"closed-loop pole magnitude must be > 0 rad/s, got {omega}")
    return 3.0 * omega ** 2 / b, omega ** 3 / b, (3.0 * omega - a) / b
