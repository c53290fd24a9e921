"""The URDFs of the ``example-robot-data`` package, found through the distribution's file list.

The wheel has no Python module to import; its files are listed in its
metadata, and the meshes' ``package://example-robot-data/...`` paths resolve
against the folder that holds ``example-robot-data``
(:meth:`~sephyr.plugins.robots.urdf.UrdfRobot` finds it from the URDF's path).
"""

from __future__ import annotations

from importlib import metadata

from sephyr.errors import ConfigError


def example_robot_urdf(relative: str, robot: str) -> str:
    """The installed path of ``relative`` (e.g. ``"ur_description/urdf/ur5_robot.urdf"``) for robot ``robot``."""
    try:
        files = metadata.files("example-robot-data") or []
    except metadata.PackageNotFoundError:
        raise ConfigError(
            "robot.name",
            f"{robot!r} needs the example-robot-data package",
            accepted="pip install example-robot-data, or robot 'urdf' with your own file",
        ) from None
    for f in files:
        if str(f).endswith(relative):
            return str(f.locate())
    raise ConfigError(
        "robot.name",
        f"example-robot-data has no {relative}",
        accepted=f"an example-robot-data release that ships the {robot} URDF",
    )
