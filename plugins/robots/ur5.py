"""The UR5 arm from the ``example-robot-data`` package, with capsules on its links."""

from __future__ import annotations

from sephyr.hookspecs import hookimpl
from sephyr.options import Option

from .example_robot_data import example_robot_urdf
from .urdf import UrdfRobot

URDF_NAME = "ur_description/urdf/ur5_robot.urdf"


class UR5(UrdfRobot):
    name = "ur5"
    summary = "UR5 (example-robot-data URDF), end effector tool0, skeleton capsules on every link"
    requires = ("pinocchio",)
    install_hint = "pip install pin example-robot-data"
    options = {k: v for k, v in UrdfRobot.options.items() if k not in ("urdf", "end_effector")}
    options["urdf"] = Option(
        "", "str", "URDF path; empty: the UR5 of example-robot-data (the result's config holds the resolved path)"
    )
    options["end_effector"] = Option("tool0", "str", "end-effector frame")
    options["geometry"] = Option(
        "skeleton",
        "str",
        "collision primitives: 'skeleton' (capsules along the links: the URDF's collision meshes are not read) "
        "or 'urdf'",
        choices=UrdfRobot.options["geometry"].choices,
    )
    options["skeleton_radius"] = Option(
        0.05, "float", "radius of the default link capsules", UrdfRobot.options["skeleton_radius"].check
    )

    def __init__(self, **options):
        super().__init__(**{**options, "urdf": options.get("urdf") or example_robot_urdf(URDF_NAME, "ur5")})


@hookimpl
def sephyr_register_robots(register):
    register.add(UR5)
