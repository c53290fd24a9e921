"""Symbolic forward kinematics (CasADi SX) generated from a Pinocchio model.

The PyPI ``pin`` wheel has no ``pinocchio.casadi``, so the expressions are
built here from the model's joint placements and joint types: revolute
(about x, y, z or an unaligned axis; unbounded "continuous" joints use the
angle, not Pinocchio's (cos, sin) pair) and prismatic joints. Fixed joints are
already folded into frame placements by Pinocchio.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from sephyr.errors import ConfigError

_AXES = {"X": np.array([1.0, 0, 0]), "Y": np.array([0, 1.0, 0]), "Z": np.array([0, 0, 1.0])}


def _rotation(axis: np.ndarray, angle) -> ca.SX:
    """Rodrigues' formula for a unit axis."""
    x, y, z = (float(a) for a in axis)
    c, s = ca.cos(angle), ca.sin(angle)
    C = 1 - c
    return ca.vertcat(
        ca.horzcat(c + x * x * C, x * y * C - z * s, x * z * C + y * s),
        ca.horzcat(y * x * C + z * s, c + y * y * C, y * z * C - x * s),
        ca.horzcat(z * x * C - y * s, z * y * C + x * s, c + z * z * C),
    )


class JointSpec:
    """What the symbolic FK needs of one Pinocchio joint."""

    def __init__(self, model, i: int):
        joint = model.joints[i]
        name = joint.shortname()
        self.index = i
        self.name = model.names[i]
        self.parent = int(model.parents[i])
        self.placement_R = np.array(model.jointPlacements[i].rotation)
        self.placement_p = np.array(model.jointPlacements[i].translation)
        self.idx_v = int(joint.idx_v)
        self.idx_q = int(joint.idx_q)
        self.nq = int(joint.nq)
        if name in ("JointModelRX", "JointModelRY", "JointModelRZ"):
            self.kind, self.axis = "revolute", _AXES[name[-1]]
        elif name in ("JointModelRUBX", "JointModelRUBY", "JointModelRUBZ"):
            self.kind, self.axis = "revolute", _AXES[name[-1]]  # continuous: angle parameterised here
        elif name in ("JointModelRevoluteUnaligned", "JointModelRevoluteUnboundedUnaligned"):
            self.kind, self.axis = "revolute", np.array(joint.extract().axis, dtype=float)
        elif name in ("JointModelPX", "JointModelPY", "JointModelPZ"):
            self.kind, self.axis = "prismatic", _AXES[name[-1]]
        elif name == "JointModelPrismaticUnaligned":
            self.kind, self.axis = "prismatic", np.array(joint.extract().axis, dtype=float)
        else:
            raise ConfigError(
                "robot.urdf",
                f"joint {self.name!r} is a {name}",
                accepted="revolute, continuous, prismatic and fixed joints",
            )


def joint_specs(model) -> list[JointSpec]:
    return [JointSpec(model, i) for i in range(1, model.njoints)]


def forward_kinematics(model, specs: list[JointSpec], q: ca.SX) -> list[tuple[ca.SX, ca.SX]]:
    """World pose (R, p) of every joint frame, index 0 the universe; ``q`` has one angle/offset per velocity."""
    poses: list[tuple] = [(ca.SX.eye(3), ca.SX.zeros(3))]
    for spec in specs:
        R_parent, p_parent = poses[spec.parent]
        R = R_parent @ ca.DM(spec.placement_R)
        p = p_parent + R_parent @ ca.DM(spec.placement_p)
        angle = q[spec.idx_v]
        if spec.kind == "revolute":
            R = R @ _rotation(spec.axis, angle)
        else:
            p = p + R @ ca.DM(spec.axis) * angle
        poses.append((R, p))
    return poses


def to_pinocchio_q(model, specs: list[JointSpec], q: np.ndarray) -> np.ndarray:
    """Our angle-per-velocity vector to Pinocchio's configuration (cos/sin for continuous joints)."""
    out = np.zeros(model.nq)
    for spec in specs:
        if spec.nq == 2:
            out[spec.idx_q : spec.idx_q + 2] = [np.cos(q[spec.idx_v]), np.sin(q[spec.idx_v])]
        else:
            out[spec.idx_q] = q[spec.idx_v]
    return out
