"""Robot labels: unicycle kinematics, wheel mapping, tracking controllers and labelling.

A trial's handle path becomes a reference (``reference_from_path``) that a differential-drive
robot tracks under a kinematic controller (``track_reference``); the commands it can execute
are the learning labels (``label_trial``).
"""

from hhi_ml.robot.controllers import (
    CONTROLLERS,
    Gains,
    fierro_lewis,
    get_controller,
    kanayama,
    lyapunov,
    tracking_errors,
    wrap_angle,
)
from hhi_ml.robot.labelling import label_trial, track_reference
from hhi_ml.robot.reference import reference_from_path
from hhi_ml.robot.unicycle import (
    DiffDriveRobot,
    limit_wheel_accel,
    saturate_wheels,
    step,
    twist_to_wheels,
    wheels_to_twist,
)

__all__ = [
    "CONTROLLERS",
    "DiffDriveRobot",
    "Gains",
    "fierro_lewis",
    "get_controller",
    "kanayama",
    "label_trial",
    "limit_wheel_accel",
    "lyapunov",
    "reference_from_path",
    "saturate_wheels",
    "step",
    "track_reference",
    "tracking_errors",
    "twist_to_wheels",
    "wheels_to_twist",
    "wrap_angle",
]
