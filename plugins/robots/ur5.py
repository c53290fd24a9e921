"""The UR5 arm from the ``example-robot-data`` package, with capsules on its links."""

from __future__ import annotations

from importlib import metadata

from sephyr.errors import ConfigError
from sephyr.hookspecs import hookimpl
from sephyr.options import Option

from .urdf import UrdfRobot

URDF_NAME = "ur_description/urdf/ur5_robot.urdf"


def ur5_urdf() -> str:
    """The installed UR5 URDF, found through the distribution's file list (the wheel has no Python module)."""
    try:
        files = metadata.files("example-robot-data") or []
    except metadata.PackageNotFoundError:
        raise ConfigError(
            "robot.name",
            "'ur5' needs the example-robot-data package",
            accepted="pip install example-robot-data, or robot 'urdf' with your own file",
        ) from None
    for f in files:
        if str(f).endswith(URDF_NAME):
            return str(f.locate())
    raise ConfigError(
        "robot.name",
        f"example-robot-data has no {URDF_NAME}",
        accepted="an example-robot-data release that ships the UR5",
    )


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
        super().__init__(**{**options, "urdf": options.get("urdf") or ur5_urdf()})


@hookimpl
def sephyr_register_robots(register):
    register.add(UR5)
