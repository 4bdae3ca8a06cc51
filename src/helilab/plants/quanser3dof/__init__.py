"""Quanser 3-DOF helicopter (seed 000): mechanical model, control model, thrust map."""

from helilab.plants.quanser3dof.control_model import ControlModelParams, control_params
from helilab.plants.quanser3dof.mechanical import (
    STATE_NAMES,
    MechanicalParams,
    mechanical_params,
)
from helilab.plants.quanser3dof.thrust import F_TILDE_MAX, F_TILDE_MIN, ThrustMap, thrust_map

__all__ = [
    "F_TILDE_MAX",
    "F_TILDE_MIN",
    "STATE_NAMES",
    "ControlModelParams",
    "MechanicalParams",
    "ThrustMap",
    "control_params",
    "mechanical_params",
    "thrust_map",
]
