"""Reference implementations the tests (and only they) check sephyr's batched hyperplane kernels against."""

from __future__ import annotations

import numpy as np
from sephyr.plugins.hyperplanes.lssvm import _cholesky_solve_last
from sephyr.plugins.hyperplanes.qp import verify_svm_batch


def cholesky_solve(matrices: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Stacked SPD systems ``(P, m, m) x = (P, m)`` by the LS-SVM's batched Cholesky."""
    return _cholesky_solve_last(np.ascontiguousarray(matrices.transpose(1, 2, 0)), np.ascontiguousarray(rhs.T)).T


def lssvm_dense_reference(
    robot_vertices: np.ndarray, obstacle_vertices: np.ndarray, tau: float
) -> tuple[np.ndarray, float]:
    """Eq. 6 as printed in the paper, one pair, solved densely."""
    y = np.vstack([robot_vertices, obstacle_vertices])
    labels = np.concatenate([np.ones(len(robot_vertices)), -np.ones(len(obstacle_vertices))])
    z = labels[:, None] * y
    n = len(y)
    kkt = np.zeros((n + 1, n + 1))
    kkt[0, 1:] = -labels
    kkt[1:, 0] = labels
    kkt[1:, 1:] = z @ z.T + np.eye(n) / tau
    sol = np.linalg.solve(kkt, np.concatenate([[0.0], np.ones(n)]))
    b, alpha = sol[0], sol[1:]
    return z.T @ alpha, b


def verify_svm_solution(P, G, h, x, z, tol: float) -> str:
    """One answer of ``min ½xᵀPx`` s.t. ``Gx ≤ h`` (h = -1) through the batched check; ``""`` when accepted."""
    if x is None:
        return "no finite primal solution"
    G = np.asarray(G, float)
    assert np.allclose(h, -1.0), "SVM margins are Gx <= -1"
    zz = np.full(len(G), np.nan) if z is None else np.asarray(z, float)
    return verify_svm_batch(P, G[None], np.ones((1, len(G)), bool), np.asarray(x, float)[None], zz[None], tol)[0]


def constraint_values(engine, sample_vertices: np.ndarray) -> np.ndarray:
    """``w·p + offset − D`` of an engine's planes for every (slot, j, slot vertex, l), NaN on padding vertices."""
    robot_vertices = engine.slots.vertices(sample_vertices)
    vals = np.einsum("kjld,kjvd->kjvl", engine.w, robot_vertices) + engine.offset[:, :, None, :]
    vals = vals - engine.layout.inflation[None, :, None, None]
    return np.where(engine.layout.mask[None, :, :, None], vals, np.nan)
