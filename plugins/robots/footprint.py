"""What the planar vehicles share: a rectangular footprint that turns with the heading θ = x[2] about the
reference point (x[0], x[1]), start and goal as poses, and the checks of a 2D scene."""

from __future__ import annotations

import casadi as ca
import numpy as np
from sephyr.errors import ConfigError
from sephyr.interfaces import PathSpace, Robot
from sephyr.options import Option, positive_length
from sephyr.scene import Scene
from sephyr.shapes import Polygon, Primitives

FOOTPRINT_OPTIONS = {
    "length": Option(0.6, "float", "footprint length along the heading (m)", positive_length),
    "width": Option(0.4, "float", "footprint width across the heading (m)", positive_length),
    "offset": Option(
        0.0,
        "float",
        "how far the footprint's centre lies ahead of the reference point (x, y), e.g. the wheel axle (m)",
    ),
}


class RectangleFootprint(Robot):
    """A planar robot whose state starts with the pose (x, y, θ) and whose body is one rectangle turning with θ.

    Subclasses give the dynamics, costs and bounds; states after the pose (a steering angle, a speed) start at
    zero.  The rectangle is a zonotope (:meth:`zonotopes`): one decoupled row per plane, not one per corner.
    """

    dim = 2

    def __init__(self, **options):
        super().__init__(**options)
        if abs(self.offset) > 1e3:
            raise ConfigError("robot.offset", f"got {self.offset}", accepted="a distance within ±1000 m")
        hl, hw = self.length / 2, self.width / 2
        corners = np.array([[-hl, -hw], [hl, -hw], [hl, hw], [-hl, hw]]) + [self.offset, 0.0]
        self._layout = Primitives.from_shapes([Polygon(corners, key="robot")])
        self._local = self._layout.vertices[0]  # the hull's order, which the posed vertices keep
        #: the farthest corner from the reference point
        self._reach = float(np.sqrt((self._local**2).sum(axis=1)).max())

    def primitive_layout(self) -> Primitives:
        return self._layout

    def vertices(self, x):
        c, s = ca.cos(x[2]), ca.sin(x[2])
        rows = [ca.horzcat(x[0] + c * a - s * b, x[1] + s * a + c * b) for a, b in self._local]
        return ca.vertcat(*rows)

    def zonotopes(self, x):
        """The footprint as its centre and half-side vectors (a rectangle is a zonotope): one plane row, not four."""
        c, s = ca.cos(x[2]), ca.sin(x[2])
        hl, hw = self.length / 2, self.width / 2
        centre = ca.horzcat(x[0] + c * self.offset, x[1] + s * self.offset)
        return [(centre, ca.vertcat(ca.horzcat(c * hl, s * hl), ca.horzcat(-s * hw, c * hw)))]

    def start_pose(self, scene: Scene) -> np.ndarray:
        """``scenario.start`` as a pose; a position [x, y] faces the goal (so that 2D scenarios serve as they are)."""
        start = np.asarray(scene.start, dtype=float)
        if start.size >= 3:
            return start[:3]
        to_goal = np.asarray(scene.goal, dtype=float)[:2] - start
        return np.append(start, np.arctan2(to_goal[1], to_goal[0]))

    def initial_state(self, scene: Scene) -> np.ndarray:
        """The start pose, the states after it at zero; a start that is the whole state, as it is (a re-plan's)."""
        start = np.asarray(scene.start, dtype=float)
        if start.size == self.nx:
            return start
        return np.concatenate([self.start_pose(scene), np.zeros(self.nx - 3)])

    def terminal_constraint(self, x, goal):
        return x[: goal.numel()] - goal  # a position, or a pose (x, y, θ) without wrapping θ

    def initial_guess(self, scene: Scene, fractions: np.ndarray) -> np.ndarray:
        """The straight line from the start pose to the goal, θ interpolated; the states after the pose at zero."""
        start, goal = self.start_pose(scene), np.asarray(scene.goal, float)
        end = np.concatenate([goal[:2], goal[2:] if goal.size == 3 else start[2:]])
        pose = start[:, None] + (end - start)[:, None] * fractions[None, :]
        return np.vstack([pose, np.zeros((self.nx - 3, len(fractions)))])

    def clearance_radius(self) -> float:
        return self._reach

    def path_space(self) -> PathSpace:
        return PathSpace("pose", self.turning_radius(), self.reverses())

    def turning_radius(self) -> float:
        """The tightest turn of the reference point a global path may take (m)."""
        return 0.0

    def reverses(self) -> bool:
        """Whether the robot may back up."""
        return True

    def tool_point(self, state: np.ndarray) -> np.ndarray:
        return np.asarray(state, dtype=float)[:2]

    def check_scene(self, scene: Scene) -> None:
        start, goal = np.asarray(scene.start, dtype=float), np.asarray(scene.goal, dtype=float)
        if start.shape not in {(2,), (3,), (self.nx,)}:
            accepted = "[x, y] (facing the goal) or [x, y, θ]"
            if self.nx > 3:
                accepted += f", or the whole state ({self.nx} entries)"
            raise ConfigError("scenario.start", f"got {start.tolist()}", accepted=accepted)
        if goal.shape not in ((2,), (3,)):
            raise ConfigError(
                "scenario.goal", f"got {goal.tolist()}", accepted=f"[x, y] or a pose [x, y, θ] for robot {self.name!r}"
            )
        if scene.dim != 2:
            raise ConfigError(
                "scenario.obstacles",
                f"got {scene.dim}D obstacles",
                accepted=f"2D shapes (circle, box, polygon, capsule) for robot {self.name!r}",
            )
