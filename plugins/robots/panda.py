"""The Franka Emika Panda from the ``example-robot-data`` package, with its real collision geometry.

Its links are collision meshes (simplified convex hulls that cover them, see
:mod:`sephyr.shapes.simplify`), its fingers boxes; the two prismatic finger
joints are locked open by default, so the plan is over the seven arm joints.
"""

from __future__ import annotations

from sephyr.hookspecs import hookimpl
from sephyr.options import Option

from .example_robot_data import example_robot_urdf
from .urdf import UrdfRobot

URDF_NAME = "panda_description/urdf/panda.urdf"
FINGERS_OPEN = {"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04}


class Panda(UrdfRobot):
    name = "panda"
    summary = "Franka Panda (example-robot-data URDF), its link meshes and hand, fingers locked open, tool frame TCP"
    requires = ("pinocchio", "coal")
    install_hint = "pip install pin example-robot-data coal"
    options = {k: v for k, v in UrdfRobot.options.items() if k not in ("urdf", "end_effector", "locked_joints")}
    options["urdf"] = Option(
        "", "str", "URDF path; empty: the Panda of example-robot-data (the result's config holds the resolved path)"
    )
    options["end_effector"] = Option("panda_hand_tcp", "str", "end-effector frame (between the fingertips)")
    options["locked_joints"] = Option(
        FINGERS_OPEN, "table", "joints fixed at a value, {name = value}; default: both fingers open (0.04 m)"
    )

    def __init__(self, **options):
        super().__init__(**{**options, "urdf": options.get("urdf") or example_robot_urdf(URDF_NAME, "panda")})


@hookimpl
def sephyr_register_robots(register):
    register.add(Panda)
