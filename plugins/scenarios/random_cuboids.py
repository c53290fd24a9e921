"""The paper's manipulator environments (Section VI-B): random boxes around an arm.

``obstacles`` boxes of random size and yaw in a band around the base's z axis
(``inner_radius`` to ``outer_radius``, ``z_min`` to ``z_max``), seeded.
``pairs`` start configurations and end points per environment: each start a
random configuration in [q_low, q_high] where the arm's collision primitives
clear every box by ``margin``, each end point the end-effector position of
another such configuration (so it is reachable). The straight joint-space line
between start and the IK solution of the end point may collide, as in the
paper (9 of its 20 initial trajectories did).
"""

from __future__ import annotations

import math

import numpy as np
from sephyr.errors import ConfigError
from sephyr.hookspecs import hookimpl
from sephyr.interfaces import Robot, Scenario
from sephyr.options import Option, at_least, in_range, non_negative, positive
from sephyr.scene import Scene
from sephyr.shapes import Box, Primitives
from sephyr.shapes.distance import pairwise


class RandomCuboids(Scenario):
    name = "random_cuboids"
    summary = (
        "the paper's 6-DOF experiment: random boxes around an arm, seeded start configurations and reachable end points"
    )
    options = {
        "obstacles": Option(5, "int", "number of boxes", in_range(0, 1000)),
        "seed": Option(0, "int", "environment seed", in_range(0, 2**63 - 1)),
        "pair": Option(0, "int", "start/end pair of this environment, 0 .. pairs-1", non_negative),
        "pairs": Option(20, "int", "start/end pairs per environment", in_range(1, 1000)),
        "size_min": Option(0.15, "float", "smallest box side (m)", positive),
        "size_max": Option(0.4, "float", "largest box side (m)", positive),
        "inner_radius": Option(
            0.3, "float", "boxes' centres at least this far from the base's z axis (m)", non_negative
        ),
        "outer_radius": Option(0.75, "float", "and at most this far (m)", positive),
        "z_min": Option(0.0, "float", "lowest box centre (m)"),
        "z_max": Option(0.8, "float", "highest box centre (m)"),
        "q_low": Option(
            [], "list", "lower corner of the configurations sampled for starts and ends (default: limits within ±π)"
        ),
        "q_high": Option([], "list", "upper corner (default: limits within ±π)"),
        "margin": Option(0.02, "float", "clearance of the sampled start and end configurations (m)", non_negative),
        "max_tries": Option(20000, "int", "rejection-sampling budget per configuration", at_least(1)),
    }

    def __init__(self, **options):
        super().__init__(**options)
        if self.pair >= self.pairs:
            raise ConfigError("pair", f"got {self.pair}", accepted=f"0 .. {self.pairs - 1} (pairs = {self.pairs})")
        if self.size_max < self.size_min or self.outer_radius < self.inner_radius or self.z_max < self.z_min:
            raise ConfigError(
                "size_max", "a range is empty (size, radius or z)", accepted="max >= min for size, radius and z"
            )

    def boxes(self) -> list[Box]:
        rng = np.random.default_rng([self.seed, 0])
        out = []
        for _ in range(self.obstacles):
            r = rng.uniform(self.inner_radius, self.outer_radius)
            theta = rng.uniform(0, 2 * math.pi)
            centre = [r * math.cos(theta), r * math.sin(theta), rng.uniform(self.z_min, self.z_max)]
            out.append(
                Box(
                    centre,
                    rng.uniform(self.size_min, self.size_max, 3),
                    [0.0, 0.0, math.degrees(rng.uniform(0, 2 * math.pi))],
                )
            )
        return out

    def _sampler(self, robot: Robot):
        lo, hi = np.asarray(self.q_low, float), np.asarray(self.q_high, float)
        n = robot.nu
        qmin, qmax = robot.state_bounds()[0][:n], robot.state_bounds()[1][:n]
        if lo.size == 0:
            lo = np.maximum(qmin, -math.pi)
        if hi.size == 0:
            hi = np.minimum(qmax, math.pi)
        if lo.shape != (n,) or hi.shape != (n,) or np.any(hi < lo):
            raise ConfigError(
                "scenario.q_low",
                f"got q_low={self.q_low}, q_high={self.q_high}",
                accepted=f"{n} values each, q_low <= q_high",
            )
        return lo, hi

    def build(self, robot: Robot) -> Scene:
        if not hasattr(robot, "end_effector") or robot.dim != 3:
            raise ConfigError(
                "scenario.name",
                f"'random_cuboids' needs an arm, got robot {robot.name!r}",
                accepted="robot 'urdf' or 'ur5'",
            )
        boxes = self.boxes()
        obstacles = Primitives.from_shapes(boxes)
        layout = robot.primitive_layout()
        vertex_fn = robot.vertex_function
        lo, hi = self._sampler(robot)
        rng = np.random.default_rng([self.seed, 1])

        def free_configuration(what: str) -> np.ndarray:
            for _ in range(self.max_tries):
                q = rng.uniform(lo, hi)
                v = np.asarray(vertex_fn(np.concatenate([q, np.zeros(robot.nu)]))).reshape(
                    layout.n, layout.vertices.shape[-2], 3
                )
                if obstacles.n == 0 or pairwise(layout.with_vertices(v), obstacles).min() >= self.margin:
                    return q
            raise ConfigError(
                "scenario.obstacles",
                f"found no collision-free {what} configuration in {self.max_tries} tries",
                accepted="fewer or smaller boxes",
            )

        pairs = []
        for _ in range(self.pair + 1):  # generated in order so a pair never depends on how many follow
            pairs.append((free_configuration("start"), robot.end_effector(free_configuration("end"))))
        start, goal = pairs[self.pair]
        info = {"seed": self.seed, "pair": self.pair, "n_obstacles": self.obstacles}
        return Scene(start, goal, boxes, 3, info)


@hookimpl
def sephyr_register_scenarios(register):
    register.add(RandomCuboids)
