"""The 3-DOF rig as a loop of the shared simulator: open-loop playback and FL closed loop.

Used by the virtual lab (the "rig" is a multibody model with its own thrust curve) and
by the identification (the same loop re-simulated with an identified model). The voltage
path is the real rig's: the controller turns its scaled-force command into motor
voltages with *its* thrust map, ``v = 1/2 h~_c^-1(f~)``; the rig turns voltages into
forces with *its* curve, ``f = c h~_r(2 v)``. The composition is tabulated for the
compiled actuator :func:`table_actuator`, so no thrust formula is written twice.

:class:`RigSetup` is the content of a dataset's ``controller.json``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
from numba import njit

from helilab.control.feedback_linearising import fl_controller, fl_variant, pack_fl
from helilab.control.observers import HighGainObserver
from helilab.errors import ConfigurationError
from helilab.loops import quanser3dof as q3
from helilab.plants.quanser3dof import (
    F_TILDE_MAX,
    F_TILDE_MIN,
    STATE_NAMES,
    ControlModelParams,
    MechanicalParams,
    ThrustMap,
    control_params,
)
from helilab.sim import blocks
from helilab.sim.kernel import LoopSpec
from helilab.sim.simulate import Loop, SimOptions, SimResult, simulate

_MECH = "helilab.plants.quanser3dof.mechanical:rhs"
_CTRL = "helilab.plants.quanser3dof.control_model:rhs"
#: Per-motor voltage range [V].
V_MOTOR = 5.0
_TABLE_POINTS = 4001


@njit(cache=True)
def table_actuator(u_cmd, p, u_sat, u_act):
    """Saturate each command to ``[lo, hi]``, then ``u_act = gain * g(u_sat)``.

    ``g`` is tabulated on a uniform grid over ``[lo, hi]`` and interpolated linearly.
    Layout: ``p = [lo, hi, gain, m, g_0 .. g_{m-1}]``.
    """
    lo, hi, gain, m = p[0], p[1], p[2], int(p[3])
    step = (hi - lo) / (m - 1)
    for i in range(u_cmd.size):
        v = u_cmd[i]
        if v < lo:
            v = lo
        elif v > hi:
            v = hi
        u_sat[i] = v
        s = (v - lo) / step
        k = int(s)
        if k > m - 2:
            k = m - 2
        w = s - k
        u_act[i] = gain * ((1.0 - w) * p[4 + k] + w * p[5 + k])


def pack_table(lo: float, hi: float, gain: float, fn) -> np.ndarray:
    """Parameter vector of :func:`table_actuator` for the map ``fn`` on ``[lo, hi]``."""
    if not hi > lo:
        raise ConfigurationError(f"actuator range [{lo}, {hi}] is empty")
    grid = np.linspace(lo, hi, _TABLE_POINTS)
    g = np.asarray(fn(grid), dtype=float)
    if not np.all(np.isfinite(g)):
        raise ConfigurationError("the actuator map is not finite on its range")
    return np.concatenate([[lo, hi, gain, grid.size], g])


@njit(cache=True)
def fl_excited(t, xh, r, cs, p, u, aux):
    """FL controller of seed 000 plus a staircase excitation on f~_s and f~_d.

    Layout: ``p = [n_fl, fl params (n_fl), staircase of (f~_s, f~_d)]``; ``aux`` =
    ``[theta_ref, exc_s, exc_d]``.
    """
    n_fl = int(p[0])
    fl_controller(t, xh, r, cs, p[1:1 + n_fl], u, aux[0:1])
    blocks.staircase_reference(t, p[1 + n_fl:], aux[1:3])
    u[0] += 0.5 * (aux[1] + aux[2])
    u[1] += 0.5 * (aux[1] - aux[2])


@dataclasses.dataclass(frozen=True)
class RigSetup:
    """The closed-loop set-up of the forced experiments (``controller.json``).

    Attributes
    ----------
    controller_model : ControlModelParams
        Model inside the FL controller.
    variant : str
        FL gains (``reference-code`` or ``paper``, see control.feedback_linearising).
    thrust_map : ThrustMap
        The controller's map from scaled force to voltage.
    observer : HighGainObserver
        High-gain observer (continuous).
    encoder_step : float
        Encoder quantum [rad].
    f_tilde_limits : (float, float)
        Saturation of the scaled-force command.
    control_period, dt : float
        Controller period and plant step [s].
    """

    controller_model: ControlModelParams = dataclasses.field(
        default_factory=lambda: control_params("reference-code"))
    variant: str = "reference-code"
    thrust_map: ThrustMap = dataclasses.field(default_factory=ThrustMap)
    observer: HighGainObserver = dataclasses.field(default_factory=HighGainObserver)
    encoder_step: float = 0.0015
    f_tilde_limits: tuple[float, float] = (F_TILDE_MIN, F_TILDE_MAX)
    control_period: float = 0.01
    dt: float = 1e-3

    def __post_init__(self) -> None:
        fl_variant(self.variant)  # raises on an unknown name
        lo, hi = self.f_tilde_limits
        if not lo < 0 < hi:
            raise ConfigurationError(f"f_tilde_limits must bracket 0, got {self.f_tilde_limits}")

    def to_json(self) -> dict[str, Any]:
        """Plain-data form."""
        return {"controller": "feedback-linearising", "variant": self.variant,
                "controller_model": self.controller_model.to_dict(),
                "thrust_map": self.thrust_map.to_dict(),
                "observer": {"k_p": self.observer.k_p, "k_v": self.observer.k_v,
                             "E": list(self.observer.E)},
                "encoder_step": self.encoder_step, "f_tilde_limits": list(self.f_tilde_limits),
                "control_period": self.control_period, "dt": self.dt}

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> RigSetup:
        """Inverse of :meth:`to_json` (missing entries take the defaults)."""
        if d.get("controller", "feedback-linearising") != "feedback-linearising":
            raise ConfigurationError(f"controller {d.get('controller')!r} cannot be "
                                     "re-simulated; only 'feedback-linearising' is known")
        obs = d.get("observer", {})
        return cls(controller_model=ControlModelParams.from_dict(
                       d.get("controller_model", {}), base=control_params("reference-code")),
                   variant=d.get("variant", "reference-code"),
                   thrust_map=ThrustMap.from_dict(d.get("thrust_map", {}), base=ThrustMap()),
                   observer=HighGainObserver(k_p=obs.get("k_p", 5.0), k_v=obs.get("k_v", 6.0),
                                             E=tuple(obs.get("E", (0.1, 0.1, 0.05)))),
                   encoder_step=float(d.get("encoder_step", 0.0015)),
                   f_tilde_limits=tuple(d.get("f_tilde_limits", (F_TILDE_MIN, F_TILDE_MAX))),
                   control_period=float(d.get("control_period", 0.01)),
                   dt=float(d.get("dt", 1e-3)))


def _plant(plant: MechanicalParams | ControlModelParams) -> tuple[str, np.ndarray, float]:
    if isinstance(plant, MechanicalParams):
        return _MECH, plant.to_kernel(), plant.c
    return _CTRL, plant.to_array(), 1.0


def closed_loop(plant: MechanicalParams | ControlModelParams, plant_map: ThrustMap,
                setup: RigSetup, times: np.ndarray, refs_deg: np.ndarray,
                exc_times: np.ndarray, exc: np.ndarray, duration: float,
                x0: np.ndarray, noise: np.ndarray | None = None) -> SimResult:
    """FL closed loop with excitation, through the shared simulator.

    Parameters
    ----------
    plant : MechanicalParams or ControlModelParams
        The rig (or a model of it).
    plant_map : ThrustMap
        The plant's own h~: forces ``c h~(2 v)`` (mechanical) or scaled forces ``h~(2 v)``.
    setup : RigSetup
        Controller, observer, encoders, rates.
    times, refs_deg : arrays
        Reference breakpoints [s] and ``(m, 2)`` values (lambda_r, eps_r) [deg].
    exc_times, exc : arrays
        Excitation breakpoints [s] and ``(k, 2)`` values (f~_s, f~_d).
    duration : float
        [s]. ``x0``: initial state; ``noise``: per-step sensor noise ``(n+1, 3)`` [rad].
    """
    ref = q3.Reference(times=tuple(times), lambda_deg=tuple(refs_deg[:, 0]),
                       epsilon_deg=tuple(refs_deg[:, 1]))
    base = q3.build_loop(q3.Setup(plant=plant, controller_model=setup.controller_model,
                                  gains=fl_variant(setup.variant), thrust=setup.thrust_map,
                                  observer=setup.observer, encoder_step=setup.encoder_step,
                                  f_tilde_limits=setup.f_tilde_limits, dt=setup.dt,
                                  control_period=setup.control_period, reference=ref))
    rhs, _, gain = _plant(plant)
    fl = pack_fl(setup.controller_model, fl_variant(setup.variant))
    lo, hi = setup.f_tilde_limits
    inv = setup.thrust_map.inverse
    loop = dataclasses.replace(
        base,
        spec=dataclasses.replace(base.spec, controller="helilab.lab.rig3dof:fl_excited",
                                 actuator="helilab.lab.rig3dof:table_actuator"),
        controller_params=np.concatenate([[fl.size], fl, blocks.pack_staircase(exc_times, exc)]),
        actuator_params=pack_table(lo, hi, gain, lambda f: plant_map(inv(f))), naux=3)
    opts = SimOptions(dt=setup.dt, method="rk4", control_period=setup.control_period)
    return simulate(loop, duration, x0, np.asarray(x0, float).copy(), options=opts, noise=noise)


def open_loop(plant: MechanicalParams, plant_map: ThrustMap, volts: np.ndarray,
              period: float, duration: float, x0: np.ndarray, dt: float = 1e-3,
              encoder_step: float = 0.0015) -> SimResult:
    """Play back per-motor voltages ``volts`` ``(m, 2)`` [V], held ``period`` s each."""
    spec = LoopSpec(plant=_MECH, sensor="helilab.sim.blocks:quantising_sensor",
                    controller="helilab.sim.blocks:input_playback",
                    reference="helilab.sim.blocks:staircase_reference",
                    actuator="helilab.lab.rig3dof:table_actuator")
    loop = Loop(spec=spec, plant_params=plant.to_kernel(),
                sensor_params=blocks.pack_quantising_sensor([0, 1, 2], [encoder_step] * 3),
                controller_params=blocks.pack_input_playback(0.0, period, volts),
                reference_params=blocks.pack_staircase([0.0], [[0.0]]),
                actuator_params=pack_table(-V_MOTOR, V_MOTOR, plant.c, plant_map.force),
                nu=2, ny=3, nr=1, estimate_size=3, state_names=STATE_NAMES)
    opts = SimOptions(dt=dt, method="rk4", control_period=dt, first_control=0.0)
    return simulate(loop, duration, x0, np.zeros(3), options=opts)


def encoder_readings(x: np.ndarray, step: float, noise: np.ndarray | None = None
                     ) -> np.ndarray:
    """What the encoders report for true angles ``x[:, :3]`` (noise, then quantum)."""
    q = np.asarray(x[:, :3], dtype=float).copy()
    if noise is not None:
        q += noise[: q.shape[0]]
    if step > 0:
        q = step * blocks.round_half_away(q / step)
    return q


def envelope_violation(eps: np.ndarray, limits_deg: tuple[float, float]) -> str | None:
    """A message if the elevation leaves ``limits_deg``, else ``None``."""
    lo, hi = (math.radians(v) for v in limits_deg)
    if eps.min() < lo or eps.max() > hi:
        return (f"elevation spans [{math.degrees(eps.min()):.1f}, "
                f"{math.degrees(eps.max()):.1f}] deg, outside the rig's "
                f"[{limits_deg[0]}, {limits_deg[1]}] deg")
    return None
