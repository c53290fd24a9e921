"""Any URDF arm through Pinocchio: states [q, q̇], control q̈ (paper Table II, right).

Collision primitives are capsules and spheres on links, given in the link
frame in the TOML, else (``geometry = "urdf"``) the URDF's collision
cylinders, capsules and spheres (boxes and meshes are refused, naming the
link: never dropped), or (``geometry = "skeleton"``) capsules laid along the
kinematic skeleton (from each link's origin to each child joint, or to the
end-effector frame).
"""

from __future__ import annotations

from functools import cached_property
from pathlib import Path

import casadi as ca
import numpy as np
from sephyr.errors import ConfigError
from sephyr.hookspecs import hookimpl
from sephyr.interfaces import Robot
from sephyr.options import Option, non_negative, positive
from sephyr.scene import Scene
from sephyr.shapes import Capsule, Primitives, Sphere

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
            "collision primitives when robot.capsules is empty: 'urdf' (the URDF's collision cylinders, capsules and "
            "spheres; a box, a mesh or geometry Pinocchio cannot load is refused, naming the link) or 'skeleton' "
            "(capsules of skeleton_radius along the kinematic chain)",
            choices=("urdf", "skeleton"),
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
            self.model = pin.buildModelFromUrdf(str(path))
        except (ValueError, RuntimeError) as exc:
            raise ConfigError("urdf", f"Pinocchio cannot read {path}: {exc}", accepted="a valid URDF") from None
        self.urdf_path = path.resolve()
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
        """The URDF's collision geometry as capsules and spheres; anything else is refused, never dropped."""
        import coal

        way_out = "robot.capsules = [{link, a, b, radius}, ...] for these links, or robot.geometry = 'skeleton'"
        try:
            geometry = self.pin.buildGeomFromUrdf(self.model, str(self.urdf_path), self.pin.COLLISION)
        except (ValueError, RuntimeError) as exc:
            raise ConfigError(
                "robot.geometry",
                f"Pinocchio cannot load the collision geometry of {self.urdf_path.name}: {exc}",
                accepted=way_out,
            ) from None
        out = []
        for obj in geometry.geometryObjects:
            g, M = obj.geometry, obj.placement
            R, t = np.array(M.rotation), np.array(M.translation)
            link = self.model.frames[obj.parentFrame].name
            if isinstance(g, (coal.Capsule, coal.Cylinder)):
                half = float(g.halfLength)
                a, b = R @ [0, 0, -half] + t, R @ [0, 0, half] + t
                out.append((int(obj.parentJoint), link, Capsule(a, b, float(g.radius))))
            elif isinstance(g, coal.Sphere):
                out.append((int(obj.parentJoint), link, Sphere(t, float(g.radius))))
            else:  # a box or a mesh: a silent drop would certify motions through the real link
                name = type(g).__name__
                kind = "a mesh" if name.startswith(("BVHModel", "Convex")) else f"a {name}"
                raise ConfigError(
                    "robot.geometry",
                    f"link {link!r} of {self.urdf_path.name} has {kind} as collision geometry ({obj.name}), which "
                    "sephyr does not turn into robot primitives yet",
                    accepted=way_out,
                )
        if not out:
            raise ConfigError("robot.geometry", f"{self.urdf_path.name} has no collision geometry", accepted=way_out)
        return out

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
        for joint, _, shape in self.primitives:
            R, p = poses[joint]
            v = shape.vertices if len(shape.vertices) == 2 else np.vstack([shape.vertices, shape.vertices])
            for vertex in v:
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
        qf = self.inverse_kinematics(scene.goal, q0)
        q = q0[:, None] + (qf - q0)[:, None] * fractions[None, :]
        return np.vstack([q, np.zeros_like(q)])

    def state_bounds(self):
        return np.concatenate([self.qmin, -self.vmax]), np.concatenate([self.qmax, self.vmax])

    def control_bounds(self):
        return -self.amax, self.amax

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

    def inverse_kinematics(self, goal, seed: np.ndarray, *, restarts: int = 20, rng_seed: int = 0) -> np.ndarray:
        """Damped least squares on the end-effector position, from ``seed`` then random restarts."""
        pin = self.pin
        goal = np.asarray(goal, float)
        data = self.model.createData()
        rng = np.random.default_rng(rng_seed)
        lo = np.where(np.isfinite(self.qmin), self.qmin, -np.pi)
        hi = np.where(np.isfinite(self.qmax), self.qmax, np.pi)
        starts = [np.clip(np.asarray(seed, float), lo, hi)] + [rng.uniform(lo, hi) for _ in range(restarts)]
        for q in starts:
            for _ in range(200):
                pq = self.pinocchio_q(q)
                pin.framesForwardKinematics(self.model, data, pq)
                err = goal - np.array(data.oMf[self.ee_frame].translation)
                if np.linalg.norm(err) < self.ik_tolerance:
                    return q
                J = pin.computeFrameJacobian(self.model, data, pq, self.ee_frame, pin.LOCAL_WORLD_ALIGNED)[:3]
                dq = J.T @ np.linalg.solve(J @ J.T + 1e-8 * np.eye(3), err)
                q = np.clip(q + dq, lo, hi)
        raise ConfigError(
            "scenario.goal",
            f"{goal.tolist()} is out of reach of {self.urdf_path.name} (IK did not converge from {restarts + 1} "
            "starts)",
            accepted="a point in the arm's workspace",
        )


@hookimpl
def sephyr_register_robots(register):
    register.add(UrdfRobot)
