"""The paper's 2D benchmark environments (Section VI-A).

``obstacles`` axis-aligned rectangles with side lengths uniform in
[size_min, size_max], fully inside the square workspace, seeded.  Ten
start/goal pairs per environment: start at fraction ``pair/9`` along the path
(0,0)→(0,W)→(W,W), goal = (W,W) − start, so the pairs cross the map in every
direction.  The environment depends on (seed, obstacles) only and keeps all
twenty start/goal points clear of the robot, so every pair is solvable at
its end points.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache

import numpy as np
from sephyr.errors import ConfigError
from sephyr.hookspecs import hookimpl
from sephyr.interfaces import Robot, Scenario
from sephyr.options import Option, in_range, non_negative, positive
from sephyr.scene import MAX_OBSTACLES, Scene
from sephyr.shapes import Box, Circle, Primitives
from sephyr.shapes.distance import pairwise
from sephyr.shapes.shapes import CORNER_SIGNS

N_PAIRS = 10


def place_clear(
    count: int, propose: Callable[[int], Box], keep_out: Primitives, max_tries: int, clear_of: str
) -> list[Box]:
    """``count`` boxes from ``propose(number placed so far)``, each clear of ``keep_out``, in ``max_tries`` tries."""
    boxes: list[Box] = []
    for _ in range(max_tries):
        if len(boxes) == count:
            break
        box = propose(len(boxes))
        if pairwise(keep_out, Primitives.from_shapes([box])).min() > 0:
            boxes.append(box)
    if len(boxes) < count:
        raise not_placed(count, clear_of, max_tries)
    return boxes


def not_placed(count: int, clear_of: str, max_tries: int) -> ConfigError:
    return ConfigError(
        "scenario.obstacles",
        f"could not place {count} rectangles clear of {clear_of} in {max_tries} tries",
        accepted="fewer or smaller obstacles",
    )


def start_goal(pair: int, size: float) -> tuple[np.ndarray, np.ndarray]:
    s = 2.0 * size * pair / (N_PAIRS - 1)
    start = np.array([0.0, s]) if s <= size else np.array([s - size, size])
    return start, np.array([size, size]) - start


@lru_cache(maxsize=8)  # 8 environments: 20 MB each at m = 10 000
def placed_rectangles(
    obstacles: int,
    seed: int,
    size_min: float,
    size_max: float,
    workspace: float,
    margin: float,
    max_tries: int,
    clearance: float,
) -> tuple[Box, ...]:
    """The environment's rectangles, placed once per process: the ten pairs of a seed share them, so a study of
    seeds x pairs samples each seed once.

    Rejection sampling as :func:`place_clear` does it, proposal by proposal
    (sides, then centre, from one generator), but drawn and checked in
    batches: the same random numbers (``uniform`` is ``low + (high - low) *
    random()``), the same corners and the same distance kernel, so the same
    rectangles (tested against :func:`place_clear`); 2 000 rectangles took
    0.7 s one by one.
    """
    rng = np.random.default_rng(seed)
    points = np.array([p for i in range(N_PAIRS) for p in start_goal(i, workspace)])
    keep_out = Primitives.from_shapes([Circle(p, clearance + margin) for p in points])
    boxes: list[Box] = []
    tries = 0
    while len(boxes) < obstacles and tries < max_tries:
        batch = min(max_tries - tries, 2 * (obstacles - len(boxes)) + 8)
        tries += batch
        u = rng.random((batch, 4))  # per proposal: the two sides, then the centre
        side = size_min + (size_max - size_min) * u[:, :2]
        low, high = side / 2, workspace - side / 2
        centre = low + (high - low) * u[:, 2:]
        corners = (CORNER_SIGNS[2] * (side / 2)[:, None, :]) @ np.eye(2) + centre[:, None, :]  # as Box builds them
        proposed = Primitives(corners, np.ones((batch, 4), bool), np.zeros(batch), ("box",) * batch)
        clear = pairwise(keep_out, proposed).min(axis=0) > 0
        boxes += [Box(centre[i], side[i]) for i in np.flatnonzero(clear)[: obstacles - len(boxes)]]
    if len(boxes) < obstacles:
        raise not_placed(obstacles, "the start/goal points", max_tries)
    for box in boxes:  # shared by every scene of the seed: a write to one would move them all
        box.vertices.flags.writeable = False
    return tuple(boxes)


class RandomRectangles(Scenario):
    name = "random_rectangles"
    summary = "the paper's random 2D environments: m rectangles, 10 start/goal pairs, seeded"
    options = {
        "obstacles": Option(4, "int", "number of rectangles m", in_range(0, MAX_OBSTACLES)),
        "seed": Option(0, "int", "environment seed (same seed and m: same rectangles)", in_range(0, 2**63 - 1)),
        "pair": Option(0, "int", "start/goal pair 0..9", in_range(0, N_PAIRS - 1)),
        "size_min": Option(0.3, "float", "smallest side length", positive),
        "size_max": Option(0.8, "float", "largest side length", positive),
        "workspace": Option(10.0, "float", "side of the square workspace [0, W]²", positive),
        "margin": Option(0.05, "float", "extra clearance kept around every start/goal point", non_negative),
        "max_tries": Option(100000, "int", "rejection-sampling budget", in_range(1, 10**7)),
    }

    def __init__(self, **options):
        super().__init__(**options)
        if self.size_max < self.size_min:
            raise ConfigError(
                "size_max", f"got {self.size_max} < size_min = {self.size_min}", accepted="size_max >= size_min"
            )
        if self.size_max >= self.workspace:
            raise ConfigError(
                "size_max",
                f"got {self.size_max} >= workspace = {self.workspace}",
                accepted="sides smaller than the workspace",
            )

    def rectangles(self, clearance: float) -> list[Box]:
        settings = (self.size_min, self.size_max, self.workspace, self.margin, self.max_tries)
        return list(placed_rectangles(self.obstacles, self.seed, *settings, float(clearance)))

    def build(self, robot: Robot) -> Scene:
        start, goal = start_goal(self.pair, self.workspace)
        info = {"seed": self.seed, "pair": self.pair, "n_obstacles": self.obstacles}
        return Scene(start, goal, self.rectangles(robot.clearance_radius()), 2, info)


@hookimpl
def sephyr_register_scenarios(register):
    register.add(RandomRectangles)
