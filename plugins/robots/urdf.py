"""Any URDF arm through Pinocchio: states [q, q̇], control q̈ (paper Table II, right).

Collision primitives are capsules and spheres on links, given in the link
frame in the TOML, else (``geometry = "urdf"``) the URDF's collision
geometry: cylinders and capsules as capsules, spheres, boxes as their
corners, meshes as their convex hull kept to ``mesh_vertices`` of its
vertices and grown by the largest distance of a dropped one
(:mod:`sephyr.shapes.simplify`: it covers the mesh); any other geometry is
refused, naming the link, never dropped.  ``geometry = "skeleton"`` lays
capsules along the kinematic skeleton (from each link's origin to each child
joint, or to the end-effector frame).  Joints named in ``locked_joints`` are
fixed at a value (Pinocchio's reduced model), such as a gripper's fingers.
"""

from __future__ import annotations

import re
from functools import cached_property, lru_cache
from pathlib import Path

import casadi as ca
import numpy as np
from sephyr.errors import ConfigError
from sephyr.hookspecs import hookimpl
from sephyr.interfaces import PathSpace, Robot
from sephyr.options import Option, in_range, non_negative, positive
from sephyr.scene import Scene
from sephyr.shapes import Capsule, Polytope, Primitives, Sphere
from sephyr.shapes.distance import pairwise
from sephyr.shapes.simplify import simplified_hull

from .kinematics import forward_kinematics, joint_specs, to_pinocchio_q


def _limit(value, n: int, key: str) -> np.ndarray | None:
    if value is None or (isinstance(value, (list, tuple)) and len(value) == 0):
        return None
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.size == 1:
        arr = np.full(n, float(arr[0]))
    if arr.shape != (n,) or np.any(arr <= 0):
        raise ConfigError(key, f"got {value!r}", accepted=f"one positive number or {n} of them")
    return arr


_BOX_CORNERS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)


def _covering_hull(points: np.ndarray, max_vertices: int) -> tuple[np.ndarray, float]:
    """(vertices, inflation) of a hull of at most ``max_vertices`` vertices that covers ``points``; memoised,
    as every case of a study builds the same robot."""
    vertices, inflation = _cached_hull(np.ascontiguousarray(points, dtype=float).tobytes(), max_vertices)
    return vertices.copy(), inflation


@lru_cache(maxsize=256)
def _cached_hull(points: bytes, max_vertices: int) -> tuple[np.ndarray, float]:
    return simplified_hull(np.frombuffer(points).reshape(-1, 3), max_vertices)


class UrdfRobot(Robot):
    name = "urdf"
    summary = "any URDF arm (Pinocchio): double integrator in joint space, capsules on links, IK for the goal"
    requires = ("pinocchio",)
    install_hint = "pip install pin"
    dim = 3
    options = {
        "urdf": Option(type="str", doc="path to the URDF file (relative to the working directory)"),
        "end_effector": Option(type="str", doc="frame of the URDF whose origin must reach scenario.goal"),
        "capsules": Option(
            [],
            "list",
            "collision primitives: {link, a = [x,y,z], b = [x,y,z], radius} (capsule) or {link, center, radius} "
            "(sphere), link frame",
        ),
        "collision_links": Option("all", "any", "'all' or a list of link names that get collision primitives"),
        "geometry": Option(
            "urdf",
            "str",
            "collision primitives when robot.capsules is empty: 'urdf' (the URDF's collision geometry: cylinders, "
            "capsules, spheres, boxes, and meshes as simplified convex hulls that cover them; other geometry, or "
            "geometry Pinocchio cannot load, is refused, naming the link) or 'skeleton' (capsules of "
            "skeleton_radius along the kinematic chain)",
            choices=("urdf", "skeleton"),
        ),
        "mesh_vertices": Option(
            12,
            "int",
            "most vertices kept of a collision mesh's convex hull; the hull is grown by the largest distance of a "
            "dropped vertex, so it still covers the mesh (more: tighter, and more NLP rows)",
            in_range(4, 256),
        ),
        "package_dirs": Option(
            [],
            "list",
            "folders that hold the packages of the URDF's package:// mesh paths; the URDF's own ancestors and "
            "ROS_PACKAGE_PATH are searched as well",
        ),
        "locked_joints": Option(
            {},
            "table",
            "joints fixed at a value and left out of the plan, {name = value} (radians or metres), e.g. a gripper's "
            "fingers",
        ),
        "skeleton_radius": Option(0.05, "float", "radius of the capsules of geometry = 'skeleton'", positive),
        "position_lower": Option([], "list", "lower joint limits overriding the URDF's (one value per joint)"),
        "position_upper": Option([], "list", "upper joint limits overriding the URDF's (one value per joint)"),
        "velocity_limit": Option([], "any", "|q̇| bound per joint (number or list); default: the URDF's"),
        "acceleration_limit": Option(10.0, "any", "|q̈| bound per joint (number or list)"),
        "acceleration_weight": Option(0.01, "float", "τ₁ of the objective T + τ₁ Σ‖q̈_k‖²", non_negative),
        "ik_tolerance": Option(1e-9, "float", "end-effector position error accepted by the IK", positive),
    }

    def __init__(self, **options):
        import pinocchio as pin

        super().__init__(**options)
        path = Path(self.urdf).expanduser()
        if not path.is_file():
            raise ConfigError("urdf", f"no file {str(path)!r}", accepted="the path of a URDF file")
        self.urdf = self.config["urdf"] = str(path.resolve())  # results record the file actually used
        end_effector = self.config["end_effector"]  # not bound: end_effector() is the FK method
        self.pin = pin
        try:
            self.full_model = pin.buildModelFromUrdf(str(path))
        except (ValueError, RuntimeError) as exc:
            raise ConfigError("urdf", f"Pinocchio cannot read {path}: {exc}", accepted="a valid URDF") from None
        self.urdf_path = path.resolve()
        self._locked = self._locked_configuration(self.locked_joints)
        self.model = self._reduced(self.full_model)
        self.specs = joint_specs(self.model)
        self.nv = self.model.nv
        self.nx, self.nu = 2 * self.nv, self.nv
        if not self.model.existFrame(end_effector):
            raise ConfigError(
                "end_effector",
                f"no frame {end_effector!r} in {path.name}",
                accepted=", ".join(f.name for f in self.model.frames if str(f.type) == "BODY"),
            )
        self.ee_frame = self.model.getFrameId(end_effector)
        self.qmin, self.qmax = self._position_limits()
        for name, value, target in (
            ("position_lower", self.position_lower, "qmin"),
            ("position_upper", self.position_upper, "qmax"),
        ):
            if len(value):
                arr = (
                    np.asarray(value, dtype=float)
                    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
                    else None
                )
                if arr is None or arr.shape != (self.nv,) or not np.all(np.isfinite(arr)):
                    raise ConfigError(
                        name, f"got {list(value)!r}", accepted=f"{self.nv} finite numbers (radians or metres)"
                    )
                setattr(self, target, arr)
        if np.any(self.qmin > self.qmax):
            raise ConfigError(
                "position_lower",
                f"{self.qmin.tolist()} exceeds position_upper {self.qmax.tolist()}",
                accepted="lower <= upper for every joint",
            )
        self.vmax = _limit(self.velocity_limit, self.nv, "velocity_limit")
        if self.vmax is None:
            self.vmax = np.where(np.array(self.model.velocityLimit) > 0, np.array(self.model.velocityLimit), np.inf)
        self.amax = _limit(self.acceleration_limit, self.nv, "acceleration_limit")
        self.primitives = self._collision_primitives(list(self.capsules), self.collision_links, self.skeleton_radius)
        self._layout = Primitives.from_shapes([shape for _, _, shape in self.primitives]).pad_to(2)
        self._chains = self._revolute_chains()

    # -- model -------------------------------------------------------------------
    def _locked_configuration(self, locked) -> tuple[list[int], np.ndarray] | None:
        """(joint ids, full configuration) of ``locked_joints``; None when nothing is locked."""
        model = self.full_model
        if not locked:
            return None
        q = self.pin.neutral(model)
        ids = []
        movable = [name for name in list(model.names)[1:] if model.joints[model.getJointId(name)].nq == 1]
        for name, value in locked.items():
            key = f"robot.locked_joints.{name}"
            if name not in movable:
                raise ConfigError(
                    key,
                    f"no one-degree-of-freedom joint {name!r} in {self.urdf_path.name}",
                    accepted=", ".join(movable),
                )
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
                raise ConfigError(key, f"got {value!r}", accepted="a finite number (radians or metres)")
            joint = model.getJointId(name)
            lo, hi = model.lowerPositionLimit[model.idx_qs[joint]], model.upperPositionLimit[model.idx_qs[joint]]
            if not lo - 1e-12 <= value <= hi + 1e-12:
                raise ConfigError(key, f"{value} is outside the joint's limits", accepted=f"{lo} .. {hi}")
            q[model.idx_qs[joint]] = value
            ids.append(joint)
        if len(ids) == model.njoints - 1:
            raise ConfigError("robot.locked_joints", "every joint is locked", accepted="at least one joint left free")
        return ids, q

    def _reduced(self, model, geometry=None):
        """``model`` (and ``geometry``) with the locked joints fixed; unchanged when none is locked."""
        if self._locked is None:
            return model if geometry is None else (model, geometry)
        ids, q = self._locked
        if geometry is None:
            return self.pin.buildReducedModel(model, ids, q)
        return self.pin.buildReducedModel(model, geometry, ids, q)

    def _position_limits(self):
        lo = np.full(self.nv, -np.inf)
        hi = np.full(self.nv, np.inf)
        for spec in self.specs:
            if spec.nq == 1:
                lo[spec.idx_v] = self.model.lowerPositionLimit[spec.idx_q]
                hi[spec.idx_v] = self.model.upperPositionLimit[spec.idx_q]
        lo[~np.isfinite(lo) | (lo < -1e10)] = -np.inf
        hi[~np.isfinite(hi) | (hi > 1e10)] = np.inf
        return lo, hi

    def _frame(self, link: str, key: str) -> int:
        if not self.model.existFrame(link):
            bodies = [f.name for f in self.model.frames if str(f.type) == "BODY"]
            raise ConfigError(key, f"no link {link!r} in {self.urdf_path.name}", accepted=", ".join(bodies))
        return self.model.getFrameId(link)

    def _collision_primitives(self, capsules: list, collision_links, radius: float) -> list[tuple[int, str, object]]:
        """(parent joint, link, shape in the parent joint's frame) for every collision primitive."""
        out = []
        for i, spec in enumerate(capsules):
            key = f"robot.capsules[{i}]"
            if not isinstance(spec, dict) or "link" not in spec or "radius" not in spec:
                raise ConfigError(key, f"got {spec!r}", accepted="{link, a, b, radius} or {link, center, radius}")
            frame = self.model.frames[self._frame(spec["link"], f"{key}.link")]
            R, t = np.array(frame.placement.rotation), np.array(frame.placement.translation)

            def to_joint(p, R=R, t=t):  # the link frame's point in its joint's frame
                return R @ np.asarray(p, float) + t

            if "center" in spec:
                shape = Sphere(to_joint(spec["center"]), spec["radius"], key=key)
            else:
                shape = Capsule(
                    to_joint(spec.get("a", [0, 0, 0])), to_joint(spec.get("b", [0, 0, 0])), spec["radius"], key=key
                )
            out.append((int(frame.parentJoint), spec["link"], shape))
        if not out:
            out = self._urdf_primitives() if self.geometry == "urdf" else self._skeleton(radius)
        if collision_links != "all":
            if not isinstance(collision_links, list) or not all(isinstance(n, str) for n in collision_links):
                raise ConfigError(
                    "robot.collision_links", f"got {collision_links!r}", accepted="'all' or a list of link names"
                )
            for name in collision_links:
                self._frame(name, "robot.collision_links")
            out = [p for p in out if p[1] in collision_links]
        if not out:
            raise ConfigError(
                "robot.collision_links",
                f"no collision primitive on {collision_links!r}",
                accepted="links that carry primitives",
            )
        return out

    def _urdf_primitives(self) -> list:
        """The URDF's collision geometry as robot primitives; what has no convex cover is refused, never dropped."""
        import coal

        way_out = "robot.capsules = [{link, a, b, radius}, ...] for these links, or robot.geometry = 'skeleton'"
        try:
            geometry = self.pin.buildGeomFromUrdf(
                self.full_model, str(self.urdf_path), self.pin.COLLISION, package_dirs=self._package_dirs()
            )
        except (ValueError, RuntimeError) as exc:
            raise ConfigError(
                "robot.geometry",
                f"Pinocchio cannot load the collision geometry of {self.urdf_path.name}: {exc}",
                accepted=f"robot.package_dirs = [the folder holding the URDF's packages], or {way_out}",
            ) from None
        _, geometry = self._reduced(self.full_model, geometry)
        out = []
        for obj in geometry.geometryObjects:
            g, M = obj.geometry, obj.placement
            R, t = np.array(M.rotation), np.array(M.translation)
            link = self.model.frames[obj.parentFrame].name
            key = f"robot.geometry ({link}: {obj.name})"
            if isinstance(g, (coal.Capsule, coal.Cylinder)):  # a cylinder's capsule covers it
                half = float(g.halfLength)
                a, b = R @ [0, 0, -half] + t, R @ [0, 0, half] + t
                shape = Capsule(a, b, float(g.radius), key=key)
            elif isinstance(g, coal.Sphere):
                shape = Sphere(t, float(g.radius), key=key)
            elif isinstance(g, coal.Box):
                shape = Polytope(_BOX_CORNERS * np.asarray(g.halfSide) @ R.T + t, key=key)
            elif isinstance(g, (coal.BVHModelBase, coal.ConvexBase)):
                points = np.asarray(g.vertices() if isinstance(g, coal.BVHModelBase) else g.points()) @ R.T + t
                vertices, inflation = _covering_hull(points, self.mesh_vertices)
                shape = Polytope(vertices, inflation=inflation, key=key)
            else:  # a silent drop would certify motions through the real link
                raise ConfigError(
                    "robot.geometry",
                    f"link {link!r} of {self.urdf_path.name} has a {type(g).__name__} as collision geometry "
                    f"({obj.name}), which sephyr has no convex cover for",
                    accepted="cylinders, capsules, spheres, boxes and meshes; or " + way_out,
                )
            out.append((int(obj.parentJoint), link, shape))
        if not out:
            raise ConfigError("robot.geometry", f"{self.urdf_path.name} has no collision geometry", accepted=way_out)
        return out

    def _package_dirs(self) -> list[str]:
        """``package_dirs``, then for every ``package://NAME/`` of the URDF the parent of an ancestor named NAME."""
        given = self.package_dirs
        if not all(isinstance(d, str) for d in given):
            raise ConfigError("robot.package_dirs", f"got {given!r}", accepted="a list of folder paths")
        for i, folder in enumerate(given):
            if not Path(folder).expanduser().is_dir():
                raise ConfigError(f"robot.package_dirs[{i}]", f"no folder {folder!r}", accepted="existing folders")
        found = [str(Path(d).expanduser().resolve()) for d in given]
        names = set(re.findall(r"package://([^/\"']+)/", self.urdf_path.read_text(errors="replace")))
        for ancestor in self.urdf_path.parents:
            if ancestor.name in names and str(ancestor.parent) not in found:
                found.append(str(ancestor.parent))
        return found

    def _skeleton(self, radius: float) -> list:
        out = []
        children: dict[int, list[np.ndarray]] = {}
        for spec in self.specs:
            children.setdefault(spec.parent, []).append(spec.placement_p)
        ee = self.model.frames[self.ee_frame]
        children.setdefault(int(ee.parentJoint), []).append(np.array(ee.placement.translation))
        for spec in self.specs:
            link = next(
                (f.name for f in self.model.frames if int(f.parentJoint) == spec.index and str(f.type) == "BODY"),
                spec.name,
            )
            for end in children.get(spec.index, []):
                if np.linalg.norm(end) > 1e-6:
                    out.append((spec.index, link, Capsule([0, 0, 0], end, radius)))
        return out

    def _revolute_chains(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]] | None:
        """Per primitive: the velocity indices and the joint indices of the joints that move it (base first)
        and, for each, a bound on the distance from that joint's origin to any of the primitive's vertices in
        any configuration (its reach).

        The bound is the triangle inequality along the chain: the vertex's distance from its own joint plus
        the lengths of the joint placements between.  None when a prismatic joint moves a primitive (its
        motion bound is not derived here: the certificate between samples then samples).
        """
        by_index = {spec.index: spec for spec in self.specs}
        chains = []
        for joint, _, shape in self.primitives:
            reach = float(np.sqrt((np.asarray(shape.vertices) ** 2).sum(axis=1)).max())
            indices, joints, radii = [], [], []
            while joint != 0:
                spec = by_index[joint]
                if spec.kind != "revolute":
                    return None
                indices.append(spec.idx_v)
                joints.append(spec.index)
                radii.append(reach)
                reach += float(np.linalg.norm(spec.placement_p))
                joint = spec.parent
            chains.append(
                (np.array(indices[::-1], dtype=int), np.array(joints[::-1], dtype=int), np.array(radii[::-1]))
            )
        return chains

    @cached_property
    def _joint_origins(self) -> ca.Function:
        """q -> the world origin of every joint frame (3, joints + 1), the universe first."""
        q = ca.SX.sym("q", self.nv)
        return ca.Function(
            "joint_origins", [q], [ca.horzcat(*[p for _, p in forward_kinematics(self.model, self.specs, q)])]
        )

    def chord_deviation(self, states, controls, durations):
        """``durations**2 / 8 * max |p''|`` per primitive, with |p''| bounded along its revolute chain.

        For a point p moved by revolute joints with unit world axes z_j through origins o_j,
        ``ṗ = Σ_j q̇_j z_j × (p − o_j)``; differentiating, with ``|ż_j| ≤ Σ_{i<j} |q̇_i|`` and
        ``|p − o_j| ≤ ρ_j``, ``|p''| ≤ Σ_j [ρ_j |q̈_j| + 2 ρ_j |q̇_j| Σ_{i<j} |q̇_i| + |q̇_j| Σ_{i≥j} |q̇_i| ρ_i]``
        (docs/between_samples.md).  The control q̈ is held over a motion, so |q̇_j| is largest at one of its
        ends.  ρ_j is the smaller of the chain's reach and what the motion allows: |p − o_j| changes at most
        at ``V_j = Σ_{i<j} |q̇_i| ρ_j + Σ_{i≥j} |q̇_i| ρ_i`` (reaches), so over a motion of duration h from
        distances d_a to d_b it stays below ``(d_a + d_b + V_j h) / 2``.  None if a prismatic joint moves a
        primitive.
        """
        if self._chains is None:
            return None
        nv, S = self.nv, states.shape[1] - 1
        h = np.asarray(durations, dtype=float)
        speed = np.maximum(np.abs(states[nv:, :-1]), np.abs(states[nv:, 1:])).T  # (S, nv): max |q̇| over each motion
        accel = np.abs(np.asarray(controls, dtype=float)).T
        origins = np.asarray(self._joint_origins.map(S + 1)(states[:nv])).reshape(3, S + 1, -1)  # (3, S + 1, joints)
        layout = self._layout
        vertices = np.asarray(self.vertex_function.map(S + 1)(states)).T.reshape(S + 1, layout.n, -1, 3)
        out = np.empty((S, len(self._chains)))
        for j, (indices, joints, reach) in enumerate(self._chains):
            qd, qdd = speed[:, indices], accel[:, indices]
            before = np.cumsum(qd, axis=1) - qd  # Σ_{i<j} |q̇_i|
            rate = before * reach + np.cumsum((qd * reach)[:, ::-1], axis=1)[:, ::-1]  # V_j, with the reaches
            own = vertices[:, j][:, layout.mask[j]]  # (S + 1, real vertices, 3)
            gap = own[:, :, None, :] - origins[:, :, joints].transpose(1, 2, 0)[:, None]  # (S + 1, v, chain, 3)
            d = np.sqrt((gap * gap).sum(axis=-1)).max(axis=1)  # (S + 1, chain): farthest vertex from each origin
            rho = np.minimum(reach, (d[:-1] + d[1:] + rate * h[:, None]) / 2.0)
            after = np.cumsum((qd * rho)[:, ::-1], axis=1)[:, ::-1]  # Σ_{i≥j} |q̇_i| ρ_i
            out[:, j] = (rho * qdd + 2.0 * rho * qd * before + qd * after).sum(axis=1)
        return h[:, None] ** 2 / 8.0 * out

    # -- Robot interface -----------------------------------------------------------
    def dynamics(self, x, u):
        return ca.vertcat(x[self.nv :], u)

    def stage_cost(self, x, u):
        return self.acceleration_weight * ca.sumsqr(u)

    def primitive_layout(self) -> Primitives:
        return self._layout

    def vertices(self, x):
        q = x[: self.nv]
        poses = forward_kinematics(self.model, self.specs, q)
        rows = []
        width = self._layout.vertices.shape[1]
        for joint, _, shape in self.primitives:
            R, p = poses[joint]
            # padded as the layout is: the last vertex repeated (the rows' mask leaves the copies out)
            padded = np.vstack([shape.vertices, np.repeat(shape.vertices[-1:], width - len(shape.vertices), axis=0)])
            for vertex in padded:
                rows.append((p + R @ ca.DM(vertex)).T)
        return ca.vertcat(*rows)

    def end_effector_position(self, q):
        poses = forward_kinematics(self.model, self.specs, q)
        frame = self.model.frames[self.ee_frame]
        R, p = poses[int(frame.parentJoint)]
        return p + R @ ca.DM(np.array(frame.placement.translation))

    def initial_state(self, scene: Scene) -> np.ndarray:
        return np.concatenate([np.asarray(scene.start, float), np.zeros(self.nv)])

    def terminal_constraint(self, x, goal):
        return ca.vertcat(self.end_effector_position(x[: self.nv]) - goal, x[self.nv :])

    def initial_guess(self, scene: Scene, fractions: np.ndarray) -> np.ndarray:
        q0 = np.asarray(scene.start, float)
        qf = self.inverse_kinematics(scene.goal, q0, accept=self._clear_of(scene))
        q = q0[:, None] + (qf - q0)[:, None] * fractions[None, :]
        return np.vstack([q, np.zeros_like(q)])

    def state_bounds(self):
        return np.concatenate([self.qmin, -self.vmax]), np.concatenate([self.qmax, self.vmax])

    def control_bounds(self):
        return -self.amax, self.amax

    def path_space(self) -> PathSpace:
        """Its joints, within their limits; the goal configuration is its own guess's (inverse kinematics)."""
        return PathSpace("configuration", size=self.nv)

    def clearance_radius(self) -> float:
        return float(max(s.inflation for _, _, s in self.primitives))

    def check_scene(self, scene: Scene) -> None:
        start = np.asarray(scene.start, dtype=float)
        if start.shape != (self.nv,):
            raise ConfigError(
                "scenario.start", f"got {start.tolist()}", accepted=f"{self.nv} joint values for {self.urdf_path.name}"
            )
        if np.any(start < self.qmin - 1e-9) or np.any(start > self.qmax + 1e-9):
            raise ConfigError(
                "scenario.start",
                f"{start.tolist()} violates the joint limits",
                accepted=f"within {self.qmin.tolist()} .. {self.qmax.tolist()}",
            )
        if np.asarray(scene.goal, dtype=float).shape != (3,):
            raise ConfigError(
                "scenario.goal",
                f"got {np.asarray(scene.goal).tolist()}",
                accepted="[x, y, z] of the end effector in the URDF's base frame (metres)",
            )
        if scene.dim != 3:
            raise ConfigError(
                "scenario.obstacles",
                f"got {scene.dim}D obstacles",
                accepted="3D shapes (box, sphere, capsule, polytope) for an arm",
            )

    # -- numeric kinematics (Pinocchio) ------------------------------------------------
    def pinocchio_q(self, q: np.ndarray) -> np.ndarray:
        return to_pinocchio_q(self.model, self.specs, q)

    def tool_point(self, state: np.ndarray) -> np.ndarray:
        return self.end_effector(np.asarray(state)[: self.nv])

    def end_effector(self, q: np.ndarray) -> np.ndarray:
        """Pinocchio's end-effector position (the reference for the symbolic FK)."""
        data = self.model.createData()
        self.pin.framesForwardKinematics(self.model, data, self.pinocchio_q(q))
        return np.array(data.oMf[self.ee_frame].translation)

    def _solve_position(self, goal: np.ndarray, q: np.ndarray, lo, hi, data) -> np.ndarray | None:
        """Damped least squares from ``q`` to a configuration whose end effector is at ``goal``; None if it stalls."""
        pin = self.pin
        for _ in range(200):
            pq = self.pinocchio_q(q)
            pin.framesForwardKinematics(self.model, data, pq)
            err = goal - np.array(data.oMf[self.ee_frame].translation)
            if np.linalg.norm(err) < self.ik_tolerance:
                return q
            J = pin.computeFrameJacobian(self.model, data, pq, self.ee_frame, pin.LOCAL_WORLD_ALIGNED)[:3]
            dq = J.T @ np.linalg.solve(J @ J.T + 1e-8 * np.eye(3), err)
            q = np.clip(q + dq, lo, hi)
        return None

    def _nearest_turns(self, q: np.ndarray, seed: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """``q`` with each revolute angle moved by whole turns to the one nearest ``seed``'s within [lo, hi]."""
        q = np.array(q, dtype=float)
        for spec in self.specs:
            if spec.kind != "revolute":
                continue
            i = spec.idx_v
            turned = q[i] + 2.0 * np.pi * np.round((seed[i] - q[i]) / (2.0 * np.pi))
            for candidate in (turned, turned - 2.0 * np.pi, turned + 2.0 * np.pi):  # the nearest that fits
                if lo[i] <= candidate <= hi[i]:
                    q[i] = candidate
                    break
        return q

    def _clear_of(self, scene: Scene):
        """q -> whether the arm at q clears the scene's static obstacles (exact distances); None if they move."""
        if scene.moving or scene.obstacle_primitives.n == 0:
            return None
        layout, obstacles = self._layout, scene.obstacle_primitives

        def clear(q: np.ndarray) -> bool:
            posed = np.asarray(self.vertex_function(np.concatenate([q, np.zeros(self.nv)]))).reshape(layout.n, -1, 3)
            return bool(pairwise(layout.with_vertices(posed), obstacles).min() > 0.0)

        return clear

    def inverse_kinematics(
        self, goal, seed: np.ndarray, *, restarts: int = 20, rng_seed: int = 0, accept=None
    ) -> np.ndarray:
        """Damped least squares on the end-effector position, from ``seed`` then random restarts.

        A revolute joint whose range spans more than a turn ends at the angle, of those a whole turn apart, nearest
        ``seed``'s: the same pose, without the turns a random restart adds (a UR5's base then turned 6.6 rad
        where 0.3 rad reached the same configuration, and the motion cut an obstacle between samples).

        ``accept(q)``: whether a solution will do (e.g. clear of the obstacles).  The solution from ``seed`` is the
        answer when it will; else every restart runs, and the answer is the accepted solution nearest ``seed``
        (the straight-line guess then swings the arm least: the first accepted restart swung the Panda's base
        5.2 rad on seed 2, pair 9 of its boxes); the first solution found when none is accepted (the endpoint
        check then says why).
        """
        goal = np.asarray(goal, float)
        data = self.model.createData()
        rng = np.random.default_rng(rng_seed)
        lo = np.where(np.isfinite(self.qmin), self.qmin, -np.pi)
        hi = np.where(np.isfinite(self.qmax), self.qmax, np.pi)
        seed = np.clip(np.asarray(seed, float), lo, hi)
        starts = [seed] + [rng.uniform(lo, hi) for _ in range(restarts)]
        first, accepted = None, []
        for start in starts:
            q = self._solve_position(goal, start, lo, hi, data)
            if q is None:
                continue
            q = self._nearest_turns(q, seed, lo, hi)
            if accept is None or accept(q):
                if start is seed:
                    return q
                accepted.append(q)
            first = q if first is None else first
        if accepted:
            return min(accepted, key=lambda q: float(np.linalg.norm(q - seed)))
        if first is not None:
            return first
        raise ConfigError(
            "scenario.goal",
            f"{goal.tolist()} is out of reach of {self.urdf_path.name} (IK did not converge from {restarts + 1} "
            "starts)",
            accepted="a point in the arm's workspace",
        )


@hookimpl
def sephyr_register_robots(register):
    register.add(UrdfRobot)
