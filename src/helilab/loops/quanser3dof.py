"""The 3-DOF helicopter closed loop: plant, encoders, observer, FL controller, references.

:class:`Setup` gathers every choice (plant model and parameters, controller model and
variant, observer, encoder step, noise, saturation, rates, integrator, initial state,
reference). :func:`build_loop` turns it into a :class:`helilab.sim.simulate.Loop`;
:func:`run` simulates it and returns a :class:`Run` with the trajectory table and metrics.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Literal

import numpy as np
import pandas as pd

from helilab import metrics as mt
from helilab.control.feedback_linearising import FLGains, fl_variant, pack_fl
from helilab.control.observers import HighGainObserver
from helilab.errors import ConfigurationError, ParameterError
from helilab.params import load_params_json
from helilab.plants.quanser3dof import (
    F_TILDE_MAX,
    F_TILDE_MIN,
    STATE_NAMES,
    ControlModelParams,
    MechanicalParams,
    ThrustMap,
    control_params,
    mechanical_params,
)
from helilab.sim import blocks
from helilab.sim.kernel import LoopSpec
from helilab.sim.simulate import Loop, SimOptions, SimResult, simulate

#: Encoder steps [rad]: the reference code's 0.0015 and the 4096/8192-count encoders.
ENCODER_STEPS = {"0.0015": 0.0015, "4096": 2 * math.pi / 4096, "8192": 2 * math.pi / 8192}

_MECH = "helilab.plants.quanser3dof.mechanical:rhs"
_CTRL = "helilab.plants.quanser3dof.control_model:rhs"


@dataclasses.dataclass(frozen=True)
class Reference:
    """Piecewise-constant travel/elevation references: values hold from each time on."""

    times: tuple[float, ...] = (0.0, 10.0, 20.0, 30.0, 40.0)
    lambda_deg: tuple[float, ...] = (0.0, 90.0, 0.0, -90.0, 0.0)
    epsilon_deg: tuple[float, ...] = (10.0,) * 5

    def __post_init__(self) -> None:
        if not (len(self.times) == len(self.lambda_deg) == len(self.epsilon_deg) >= 1):
            raise ConfigurationError("reference times and values must have the same length")

    def pack(self) -> np.ndarray:
        """Parameter vector of the staircase reference block (rad)."""
        vals = np.radians(np.column_stack([self.lambda_deg, self.epsilon_deg]))
        return blocks.pack_staircase(self.times, vals)


@dataclasses.dataclass(frozen=True)
class Setup:
    """Everything that defines one closed-loop run of the 3-DOF helicopter."""

    plant: MechanicalParams | ControlModelParams = dataclasses.field(
        default_factory=lambda: mechanical_params("reference-code"))
    controller_model: ControlModelParams = dataclasses.field(
        default_factory=lambda: control_params("reference-code"))
    gains: FLGains = dataclasses.field(default_factory=lambda: fl_variant("reference-code"))
    thrust: ThrustMap = dataclasses.field(default_factory=ThrustMap)
    observer: HighGainObserver = dataclasses.field(default_factory=HighGainObserver)
    observer_mode: Literal["continuous", "tustin"] = "continuous"
    encoder_step: float = 0.0015
    noise_std: float = 0.0
    f_tilde_limits: tuple[float, float] = (F_TILDE_MIN, F_TILDE_MAX)
    force_scale: float | None = None
    dt: float = 1e-3
    method: Literal["rk4", "rk3"] = "rk4"
    control_period: float = 0.01
    first_control: float | None = None
    x0: tuple[float, ...] = (0.0, math.radians(10.0), math.radians(-6.0), 0.0, 0.0, 0.0)
    reference: Reference = dataclasses.field(default_factory=Reference)
    duration: float = 45.0

    def __post_init__(self) -> None:
        if self.observer_mode not in ("continuous", "tustin"):
            raise ConfigurationError(f"observer_mode must be 'continuous' or 'tustin', got "
                                     f"{self.observer_mode!r}")
        if self.encoder_step < 0 or self.noise_std < 0:
            raise ConfigurationError("encoder_step and noise_std must be >= 0")
        if len(self.x0) != 6 or not all(math.isfinite(v) for v in self.x0):
            raise ConfigurationError(f"x0 must be 6 finite numbers, got {self.x0}")
        if not self.duration > 0:
            raise ConfigurationError(f"duration must be > 0, got {self.duration}")

    @property
    def c(self) -> float:
        """Force scale [N per unit scaled force] used to report forces in newtons."""
        if self.force_scale is not None:
            return self.force_scale
        if isinstance(self.plant, MechanicalParams):
            return self.plant.c
        return mechanical_params("reference-code").c

    def options(self) -> SimOptions:
        """Simulator options of this set-up."""
        return SimOptions(dt=self.dt, method=self.method, control_period=self.control_period,
                          first_control=self.first_control)


def build_loop(setup: Setup) -> Loop:
    """Assemble the compiled loop of a :class:`Setup`."""
    mech = isinstance(setup.plant, MechanicalParams)
    continuous = setup.observer_mode == "continuous"
    spec = LoopSpec(
        plant=_MECH if mech else _CTRL,
        sensor="helilab.sim.blocks:quantising_sensor",
        controller="helilab.control.feedback_linearising:fl_controller",
        reference="helilab.sim.blocks:staircase_reference",
        actuator="helilab.sim.blocks:saturating_gain",
        estimator="continuous" if continuous else "discrete",
        estimator_rhs="helilab.sim.blocks:high_gain_observer_rhs" if continuous
        else "helilab.sim.blocks:no_estimator_rhs",
        estimator_update="helilab.sim.blocks:discrete_lti_estimator" if not continuous
        else "helilab.sim.blocks:no_estimator_update",
    )
    lo, hi = setup.f_tilde_limits
    gain = setup.plant.c if mech else 1.0  # the control model is driven by scaled forces
    return Loop(
        spec=spec,
        plant_params=setup.plant.to_kernel() if mech else setup.plant.to_array(),
        sensor_params=blocks.pack_quantising_sensor([0, 1, 2], [setup.encoder_step] * 3),
        controller_params=pack_fl(setup.controller_model, setup.gains),
        reference_params=setup.reference.pack(),
        actuator_params=blocks.pack_saturating_gain(lo, hi, gain, n=2),
        estimator_params=setup.observer.continuous_params() if continuous
        else setup.observer.tustin_params(setup.control_period),
        nu=2, ny=3, nr=2, naux=1, estimate_size=6, state_names=STATE_NAMES,
    )


@dataclasses.dataclass
class Run:
    """Result of :func:`run`: the trajectory table, the metrics and the raw arrays."""

    trajectory: pd.DataFrame
    metrics: dict
    sim: SimResult
    setup: Setup


def run(setup: Setup = Setup(), *, seed: int | None = None, duration: float | None = None,
        python_controller=None) -> Run:
    """Simulate the closed loop of ``setup``.

    Parameters
    ----------
    setup : Setup
        The closed loop.
    seed : int, optional
        Seed of the measurement noise (required when ``setup.noise_std > 0``).
    duration : float, optional
        Override of ``setup.duration`` [s].
    python_controller : callable, optional
        ``(t, xh, r, cs) -> (u, aux)`` replacing the compiled FL controller.
    """
    duration = setup.duration if duration is None else duration
    if setup.noise_std > 0 and seed is None:
        raise ConfigurationError("measurement noise needs a seed")
    loop = build_loop(setup)
    loop.python_controller = python_controller
    x0 = np.array(setup.x0, dtype=float)
    xh0 = x0.copy()  # the observer starts at the true state (reference benchmark)
    n = int(round(duration / setup.dt))
    noise = None
    if setup.noise_std > 0:
        noise = np.random.default_rng(seed).normal(0.0, setup.noise_std, size=(n + 1, 3))
    if setup.observer_mode == "tustin":
        loop.estimator_state = setup.observer.tustin_initial_state(setup.control_period, xh0,
                                                                   x0[:3])
    res = simulate(loop, duration, x0, xh0, options=setup.options(), noise=noise)
    table = trajectory_table(res, setup)
    return Run(trajectory=table, metrics=compute_metrics(table, setup, res.wall_time_s),
               sim=res, setup=setup)


def trajectory_table(res: SimResult, setup: Setup) -> pd.DataFrame:
    """The documented trajectory columns (SI units) from a raw simulation result."""
    cols = {"t": res.t}
    for i, n in enumerate(STATE_NAMES):
        cols[n] = res.x[:, i]
    for i, n in enumerate(STATE_NAMES):
        cols[n.replace("_dot", "") + "_hat" if "_dot" not in n else
             n.replace("_dot", "_dot_hat")] = res.xh[:, i]
    cols["lambda_ref"] = res.r[:, 0]
    cols["epsilon_ref"] = res.r[:, 1]
    cols["theta_ref"] = res.aux[:, 0]
    f_sat = res.u_sat
    cols["f1_tilde"] = f_sat[:, 0]
    cols["f2_tilde"] = f_sat[:, 1]
    cols["f1"] = setup.c * f_sat[:, 0]
    cols["f2"] = setup.c * f_sat[:, 1]
    volts = setup.thrust.voltage(f_sat)
    cols["v1"] = volts[:, 0]
    cols["v2"] = volts[:, 1]
    cols["f1_tilde_cmd"] = res.u_cmd[:, 0]
    cols["f2_tilde_cmd"] = res.u_cmd[:, 1]
    return pd.DataFrame(cols)


def compute_metrics(df: pd.DataFrame, setup: Setup, wall_time_s: float) -> dict:
    """Tracking, saturation and effort metrics of a trajectory table."""
    t = df["t"].to_numpy()
    err = {"lambda": df["lambda"] - df["lambda_ref"], "epsilon": df["epsilon"] - df["epsilon_ref"],
           "theta": df["theta"] - df["theta_ref"]}
    lo, hi = setup.f_tilde_limits
    dt = float(np.mean(np.diff(t))) if t.size > 1 else setup.dt
    sim_time = float(t[-1] - t[0]) if t.size > 1 else 0.0
    effort = {k: float(np.sum(df[f"{k}_tilde"].to_numpy() ** 2) * dt) for k in ("f1", "f2")}
    return {
        "rms_error_deg": {k: math.degrees(mt.rms(v)) for k, v in err.items()},
        "max_abs_error_deg": {k: math.degrees(float(np.max(np.abs(v)))) for k, v in err.items()},
        "saturation_fraction": {k: mt.saturation_fraction(df[f"{k}_tilde_cmd"], lo, hi)
                                for k in ("f1", "f2")},
        "lambda_steps": mt.step_metrics(t, df["lambda"].to_numpy(), df["lambda_ref"].to_numpy()),
        "control_effort": {
            "integral_f_tilde_sq": effort,
            "rms_f_tilde": {k: math.sqrt(v / max(sim_time, dt)) for k, v in effort.items()},
            "rms_voltage_V": {k: mt.rms(df[k]) for k in ("v1", "v2")},
        },
        "simulated_time_s": sim_time,
        "wall_time_s": wall_time_s,
        "realtime_factor": sim_time / wall_time_s if wall_time_s > 0 else None,
    }


def plant_from_json(path: str | Path, base: MechanicalParams | None = None
                    ) -> MechanicalParams | ControlModelParams:
    """A plant from ``params.json``: multibody names give the mechanical model, the nine
    control-model names give the control model as a plant."""
    values = load_params_json(path)
    mech_names, ctrl_names = set(MechanicalParams.names()), set(ControlModelParams.names())
    keys = set(values)
    if keys and keys <= ctrl_names:
        return ControlModelParams.from_dict(values, base=control_params("reference-code"))
    if keys and keys <= mech_names:
        return MechanicalParams.from_dict(values, base=base or mechanical_params("reference-code"))
    raise ParameterError(
        f"{path}: parameters {sorted(keys)} are neither mechanical-model names "
        f"({', '.join(sorted(mech_names))}) nor control-model names "
        f"({', '.join(sorted(ctrl_names))})")


def controller_model_from_json(path: str | Path) -> ControlModelParams:
    """The controller's internal model from a control-model ``params.json``."""
    return ControlModelParams.from_dict(load_params_json(path),
                                        base=control_params("reference-code"))
