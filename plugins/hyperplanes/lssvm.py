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
from sephyr.options import Option, positive_at_most

CHUNK = 2048  # pairs per vectorised block (measured: larger blocks fall out of cache)


def lssvm_hyperplanes(
    robot_vertices: np.ndarray,
    robot_mask: np.ndarray,
    obstacle_vertices: np.ndarray,
    obstacle_mask: np.ndarray,
    tau: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Batched LS-SVM: returns ``w`` (P, d) and ``b`` (P,) with ``w·y + b > 0`` on the robot side.

    With ``A_k = Γ_k [y_k, 1]`` and ``Γ_k² = 1`` the blocks of ``Λ + τAᵀA`` are
    ``I + τΣ y yᵀ``, ``τΣ y`` and ``τΣ 1``, and ``τAᵀ1 = [τΣ Γ y, τΣ Γ]``: all
    weighted sums.  (After centring ``Σ y`` vanishes up to rounding; it is kept
    so the solve stays exact.)  The pair axis is put last so every operation
    is a long contiguous vector operation: numpy's per-matrix loops for small
    stacked matrices (``linalg.cholesky``, ``matmul``) cost more than the
    arithmetic.
    """
    if len(robot_vertices) > CHUNK:  # stay in cache: a loop over chunks, not pairs
        parts = [
            lssvm_hyperplanes(
                robot_vertices[i : i + CHUNK],
                robot_mask[i : i + CHUNK],
                obstacle_vertices[i : i + CHUNK],
                obstacle_mask[i : i + CHUNK],
                tau,
            )
            for i in range(0, len(robot_vertices), CHUNK)
        ]
        return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])
    y = np.concatenate([robot_vertices, obstacle_vertices], axis=1)  # (P, n, d)
    Y = np.ascontiguousarray(y.transpose(2, 1, 0))  # (d, n, P)
    W = np.concatenate([robot_mask, obstacle_mask], axis=1).T.astype(float)  # (n, P)
    G = np.concatenate([robot_mask.astype(float), -obstacle_mask.astype(float)], axis=1).T  # weight * Γ
    d = Y.shape[0]
    count = W.sum(axis=0)
    centre = (Y * W).sum(axis=1) / count  # (d, P)
    Yc = Y - centre[:, None, :]
    WYc = Yc * W
    m = d + 1
    M = np.empty((m, m, Y.shape[2]))
    for i in range(d):
        for j in range(i, d):
            M[i, j] = M[j, i] = tau * (WYc[i] * Yc[j]).sum(axis=0) + (1.0 if i == j else 0.0)
        M[i, d] = M[d, i] = tau * WYc[i].sum(axis=0)
    M[d, d] = tau * count
    r = np.empty((m, Y.shape[2]))
    for i in range(d):
        r[i] = tau * (G * Yc[i]).sum(axis=0)
    r[d] = tau * G.sum(axis=0)
    theta = _cholesky_solve_last(M, r)
    w = theta[:d].T
    b = theta[d] - (theta[:d] * centre).sum(axis=0)
    return np.ascontiguousarray(w), b


def _cholesky_solve_last(M: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Solve SPD systems ``M[:, :, p] x = r[:, p]`` for all p: Cholesky, then two substitutions.

    The loops run over the (at most 4) rows, never over the pairs.
    """
    m = r.shape[0]
    L = np.zeros_like(M)
    for j in range(m):
        diag = M[j, j] - sum(L[j, k] * L[j, k] for k in range(j))
        L[j, j] = np.sqrt(diag)
        for i in range(j + 1, m):
            L[i, j] = (M[i, j] - sum(L[i, k] * L[j, k] for k in range(j))) / L[j, j]
    z = np.empty_like(r)
    for i in range(m):
        z[i] = (r[i] - sum(L[i, j] * z[j] for j in range(i))) / L[i, i]
    x = np.empty_like(r)
    for i in reversed(range(m)):
        x[i] = (z[i] - sum(L[j, i] * x[j] for j in range(i + 1, m))) / L[i, i]
    return x


class LSSVM(HyperplaneBackend):
    name = "lssvm"
    summary = "LS-SVM (paper Eq. 6): one batched Cholesky solve for all pairs; defined for penetrating pairs"
    allows_penetration = True
    options = {
        "tau": Option(
            1000.0,
            "float",
            "misclassification penalty τ of Eq. 6 (larger: closer to hard margin)",
            # measured on 50 random pairs: from 1e12 to 1e300 the normals move by 3e-12; the fuzzer's τ overflowed
            positive_at_most(1e12, " (beyond it the planes no longer change)"),
        ),
    }

    def solve(self, robot_vertices, robot_mask, obstacle_vertices, obstacle_mask) -> HyperplaneBatch:
        w, b = lssvm_hyperplanes(robot_vertices, robot_mask, obstacle_vertices, obstacle_mask, self.tau)
        return HyperplaneBatch(w, b)


@hookimpl
def sephyr_register_hyperplane_backends(register):
    register.add(LSSVM)
