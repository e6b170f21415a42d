r"""The expert of loop training: the dataset's own labeller, asked at the robot's actual pose.

``hhi-ml label`` makes a trial's labels by letting a robot track the handle's path with the
dataset's controller (Kanayama or Fierro–Lewis, its gains) and taking the executed, wheel-
saturated twist. In the closed loop the expert is the same law with the leader's place on its
path as the reference (what :class:`~hhi_ml.playback.followers.OracleFollower` tracks — the path
without the gait's sway, which is what the sway-dominated recorded ω labels lack) and the
robot's pose at that sample as the state:

    e          = tracking_errors(robot pose_k, ref_k)
    (v, ω)     = controller(e, v_r[k], ω_r[k], gains)
    (v, ω)     = wheels_to_twist(saturate_wheels(twist_to_wheels(v, ω)))   as the labeller executes it

So a state the recorded follower never visited (the robot ahead of the leader, or turned away)
gets the answer the labeller would have given there. Nothing else of the simulator is used.
"""

from __future__ import annotations

from dataclasses import dataclass

from hhi_ml.errors import HhiError
from hhi_ml.playback.followers import OracleFollower
from hhi_ml.robot.controllers import Gains, get_controller
from hhi_ml.robot.unicycle import DiffDriveRobot, saturate_wheels, twist_to_wheels, wheels_to_twist


@dataclass(frozen=True)
class ExpertOptions:
    """The labeller's controller, gains, smoothing and robot (as ``dataset.json`` records them)."""

    controller: str = "kanayama"
    gains: Gains = Gains()
    smoothing_s: float = 0.15
    robot: DiffDriveRobot = DiffDriveRobot()


def expert_options(labelling: dict | None, fallback: dict) -> ExpertOptions:
    """The options the dataset was labelled with (``manifest.labelling``, a robot config), else
    ``fallback`` (this command's ``robot`` config): the expert must be the labels' own law."""
    r = dict(labelling or fallback)
    try:
        gains = Gains(**{k: float(v) for k, v in dict(r.get("gains") or {}).items()})
        robot = DiffDriveRobot.from_config(r)
        controller = str(r.get("controller", "kanayama"))
        get_controller(controller)  # an unknown law is named here, not at the first sample
        return ExpertOptions(controller, gains, float(r.get("smoothing_s", 0.15)), robot)
    except (KeyError, TypeError, ValueError) as exc:
        raise HhiError(f"loop-train: the labelling options {r} do not make an expert ({type(exc).__name__}: {exc})") \
            from None


class Expert:
    """The expert's label (v, ω) at sample ``k`` of a leader's track for a robot pose."""

    def __init__(self, track: dict, options: ExpertOptions = ExpertOptions()):
        self.options = options
        self._law = OracleFollower(track, options.gains, options.controller, options.smoothing_s)

    def label(self, pose, k: int) -> tuple[float, float]:
        v, w = self._law.command(None, _Pose(pose), k)
        wl, wr = saturate_wheels(*twist_to_wheels(v, w, self.options.robot), self.options.robot)
        v, w = wheels_to_twist(wl, wr, self.options.robot)
        return float(v), float(w)


@dataclass(frozen=True)
class _Pose:
    """What the oracle reads of a robot state: its pose."""

    pose: tuple[float, float, float]
