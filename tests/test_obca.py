"""OBCA, the third formulation: its facets against exact geometry, its optima against the coupled formulation's."""

from __future__ import annotations

import numpy as np
import pytest
import sephyr
from conftest import ROOT
from hypothesis import given, settings
from hypothesis import strategies as st
from sephyr.errors import ConfigError
from sephyr.shapes import Box, Capsule, Circle, Polygon, Primitives
from sephyr.shapes.distance import pairwise
from sephyr.shapes.facets import halfspaces


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_the_facets_hold_each_obstacle_and_no_point_outside_it(seed):
    """A point is inside an obstacle's hull exactly when it satisfies every facet (exact signed distances decide),
    and the most violated facet never exceeds the point's distance (it is a lower bound on it)."""
    rng = np.random.default_rng(seed)
    angles = np.sort(rng.uniform(0, 2 * np.pi, rng.integers(3, 9)))
    angles = angles + np.linspace(0, 0.5, len(angles))  # no two alike
    corners = rng.uniform(-0.5, 0.5, 2) + rng.uniform(0.3, 1.0) * np.column_stack(  # on a circle: convex
        [np.cos(angles), np.sin(angles)]
    )
    shapes = [
        Polygon(corners),
        Box(rng.uniform(-1, 1, 2), rng.uniform(0.1, 1.0, 2), float(rng.uniform(0, 90))),
        Capsule(rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2), 0.0),
        Circle(rng.uniform(-1, 1, 2), 0.0),
    ]
    obstacles = Primitives.from_shapes(shapes)
    A, b = halfspaces(obstacles)
    points = rng.uniform(-2, 2, (200, 2))
    robot = Primitives.from_shapes([Circle(p, 0.0) for p in points])
    exact = pairwise(robot, obstacles)  # (points, obstacles)
    for l in range(obstacles.n):
        real = np.linalg.norm(A[l], axis=1) > 0
        violation = (points @ A[l][real].T - b[l][real]).max(axis=1)
        assert np.all(violation <= exact[:, l] + 1e-9)
        if obstacles.cores[l] in ("box", "polygon"):
            assert np.array_equal(violation <= 1e-9, exact[:, l] <= 1e-9)
        vertices = obstacles.vertices[l][obstacles.mask[l]]
        assert np.all(vertices @ A[l].T <= b[l] + 1e-9)


@pytest.mark.parametrize("example, pair", [("holonomic.toml", 0), ("holonomic.toml", 3), ("holonomic.toml", 5)])
def test_obca_reaches_the_coupled_optimum(example, pair):
    """Both are exact reformulations of the same distance constraint: from the same guess they reach the same
    local optimum on the paper's scenes (measured on 20 held-out scenes: the same to 4 digits)."""
    overrides = ["scenario.seed=11", f"scenario.pair={pair}"]
    results = {
        name: sephyr.solve(sephyr.load_config(ROOT / "examples" / example, [*overrides, f'formulation.name="{name}"']))
        for name in ("coupled", "obca")
    }
    assert all(r.success for r in results.values()), {k: r.status for k, r in results.items()}
    assert results["obca"].objective == pytest.approx(results["coupled"].objective, rel=1e-4)
    assert results["obca"].between_samples == "bound" and results["obca"].proven_clearance >= -1e-6


def test_obca_keeps_a_turning_body_clear_between_samples():
    result = sephyr.solve(sephyr.load_config(ROOT / "examples" / "unicycle.toml", ['formulation.name="obca"']))
    assert result.success and result.between_samples == "bound", result.summary()


def test_obca_refuses_moving_obstacles_with_the_key():
    with pytest.raises(ConfigError) as error:
        sephyr.Planner(sephyr.load_config(ROOT / "examples" / "moving.toml", ['formulation.name="obca"']))
    assert error.value.key == "formulation.name" and "moving" in str(error.value)
