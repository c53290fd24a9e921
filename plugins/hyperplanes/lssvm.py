"""LS-SVM hyperplanes (paper Eq. 6), batched over all pairs in one call.

Eq. 6 is the dual of ``min ½‖w‖² + τ/2 Σ e_k²`` s.t. ``Γ_k(w·y_k + b) = 1 − e_k``.
Eliminating ``α`` (and ``e``) leaves the Schur complement, the normal equations
of a (d+1)-unknown least-squares problem::

    (Λ + τ AᵀA) θ = τ Aᵀ 1,   A_k = Γ_k [y_k, 1],   Λ = diag(1, …, 1, 0)

which is symmetric positive definite, so it is solved by Cholesky: 3×3 in 2D,
4×4 in 3D, whatever the number of vertices.  Padding vertices get weight 0,
so pairs of different vertex counts share one batched call.  The data are
centred per pair first (exact, since the offset is not regularised) for
conditioning.
"""

from __future__ import annotations

import numpy as np

from sephyr.hookspecs import hookimpl
from sephyr.interfaces import HyperplaneBackend, HyperplaneBatch
from sephyr.options import Option, positive


def lssvm_hyperplanes(
    robot_vertices: np.ndarray,
    robot_mask: np.ndarray,
    obstacle_vertices: np.ndarray,
    obstacle_mask: np.ndarray,
    tau: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Batched LS-SVM: returns ``w`` (P, d) and ``b`` (P,) with ``w·y + b > 0`` on the robot side."""
    y = np.concatenate([robot_vertices, obstacle_vertices], axis=1)  # (P, n, d)
    weight = np.concatenate([robot_mask, obstacle_mask], axis=1).astype(float)  # (P, n)
    labels = np.concatenate([np.ones(robot_mask.shape), -np.ones(obstacle_mask.shape)], axis=1)
    count = weight.sum(axis=1)
    centre = np.einsum("pn,pnd->pd", weight, y) / count[:, None]
    yc = y - centre[:, None, :]
    d = y.shape[2]
    a = np.concatenate([labels[..., None] * yc, labels[..., None]], axis=2)  # (P, n, d+1)
    normal = tau * np.einsum("pn,pni,pnj->pij", weight, a, a)
    normal[:, np.arange(d), np.arange(d)] += 1.0
    rhs = tau * np.einsum("pn,pni->pi", weight, a)
    theta = cholesky_solve(normal, rhs)
    w = theta[:, :d]
    b = theta[:, d] - np.einsum("pd,pd->p", w, centre)
    return w, b


def cholesky_solve(matrices: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Solve stacked SPD systems by one batched Cholesky and row-wise substitution.

    The loops run over the (at most 4) rows, never over the pairs.
    """
    chol = np.linalg.cholesky(matrices)
    m = rhs.shape[1]
    z = np.empty_like(rhs)
    for i in range(m):
        z[:, i] = (rhs[:, i] - np.einsum("pj,pj->p", chol[:, i, :i], z[:, :i])) / chol[:, i, i]
    x = np.empty_like(rhs)
    for i in reversed(range(m)):
        x[:, i] = (z[:, i] - np.einsum("pj,pj->p", chol[:, i + 1 :, i], x[:, i + 1 :])) / chol[:, i, i]
    return x


def lssvm_dense_reference(robot_vertices: np.ndarray, obstacle_vertices: np.ndarray, tau: float) -> tuple[np.ndarray, float]:
    """Eq. 6 as printed in the paper, one pair, solved densely (the test reference)."""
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


class LSSVM(HyperplaneBackend):
    name = "lssvm"
    summary = "LS-SVM (paper Eq. 6): one batched Cholesky solve for all pairs; defined for penetrating pairs"
    allows_penetration = True
    options = {
        "tau": Option(1000.0, "float", "misclassification penalty τ of Eq. 6 (larger: closer to hard margin)", positive),
    }

    def __init__(self, tau: float = 1000.0):
        super().__init__(tau=tau)
        self.tau = tau

    def solve(self, robot_vertices, robot_mask, obstacle_vertices, obstacle_mask) -> HyperplaneBatch:
        w, b = lssvm_hyperplanes(robot_vertices, robot_mask, obstacle_vertices, obstacle_mask, self.tau)
        return HyperplaneBatch(w, b)


@hookimpl
def sephyr_register_hyperplane_backends(register):
    register.add(LSSVM)
