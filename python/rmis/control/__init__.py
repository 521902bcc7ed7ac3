"""Control of the UR5e through the trocar: the RCM impedance controller (C++, KDL), the 500 Hz
loop that joins it to a plant, and models of the surgeon at the master device. See
docs/control.md.
"""

from rmis.control.controller import (
    FAULTS,
    MODES,
    ControllerParams,
    ControllerState,
    RcmImpedanceController,
)
from rmis.control.loop import RunLog, check_trocar, controller_for, run
from rmis.control.operator import TOUCH_WORKSPACE, TouchOperator
from rmis.control.trajectory import Resampled, Trajectory, resample

__all__ = [
    "FAULTS",
    "MODES",
    "TOUCH_WORKSPACE",
    "ControllerParams",
    "ControllerState",
    "RcmImpedanceController",
    "Resampled",
    "RunLog",
    "TouchOperator",
    "Trajectory",
    "check_trocar",
    "controller_for",
    "resample",
    "run",
]
