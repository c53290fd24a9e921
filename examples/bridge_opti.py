"""The paper's 2D problem written in CasADi's Opti, with sephyr's decoupled hyperplanes added by the bridge.

Run: python examples/bridge_opti.py

The robot is a disc of radius 0.2 m moving with ṗ = v (v held over each of N
intervals), from start to goal in T = 10 s, minimising Σ‖v_k‖², among four
random rectangles (the scene of examples/holonomic.toml). Everything but the
obstacles is the user's Opti; ``OptiBridge`` adds the rows w·p + b ≥ D, keeps
their planes updated between Ipopt's iterations and certifies the result
(docs/bridges.md).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from sephyr.bridges import OptiBridge
from sephyr.shapes import Box, Circle

START, GOAL = np.array([0.0, 4.4444]), np.array([10.0, 5.5556])
OBSTACLES = [  # the scene of examples/holonomic.toml (random_rectangles, seed 1, pair 2), rounded
    Box([1.6394, 9.1387], [0.5559, 0.7752]),
    Box([8.1276, 4.1385], [0.4559, 0.5117]),
    Box([7.3894, 5.3695], [0.5748, 0.3138]),
    Box([3.1234, 4.5673], [0.4649, 0.6942]),
]


def build(start=START, goal=GOAL, N: int = 30, T: float = 10.0):
    """The user's problem: their own Opti, variables and constraints."""
    opti = ca.Opti()
    X = opti.variable(2, N + 1)  # positions at the samples
    U = opti.variable(2, N)  # velocities, held over each interval
    opti.subject_to(X[:, 1:] == X[:, :-1] + T / N * U)
    opti.subject_to(X[:, 0] == start)
    opti.subject_to(X[:, N] == goal)
    opti.minimize(ca.sumsqr(U))
    line = start[:, None] + (goal - start)[:, None] * np.linspace(0.0, 1.0, N + 1)
    opti.set_initial(X, line)
    opti.set_initial(U, np.diff(line, axis=1) / (T / N))
    return opti, X


def between(X, T: float = 10.0, refine: int = 10):
    """The disc's centre between the samples, as the model moves it (straight: v is held), and the times."""
    N = X.shape[1] - 1
    points = [X[:, k] + i / refine * (X[:, k + 1] - X[:, k]) for k in range(N) for i in range(1, refine)]
    times = [(k + i / refine) * T / N for k in range(N) for i in range(1, refine)]
    return [p.T for p in points], times


def bridged(opti, X, obstacles, **options) -> OptiBridge:
    """sephyr's part: the robot's vertices at the samples (and between them), its primitives and the obstacles."""
    substeps, substep_times = between(X)
    return OptiBridge(
        opti,
        [X[:, k].T for k in range(X.shape[1])],  # the robot's one vertex (the disc's centre) at each sample
        [Circle([0.0, 0.0], 0.2)],  # its primitive: a disc of radius D = 0.2
        obstacles,
        between_samples="swept",  # the disc moves straight within an interval: each interval's capsule is kept clear
        times=np.linspace(0.0, 10.0, X.shape[1]),
        substeps=substeps,  # checked by the certificate (exact distances at each)
        substep_times=substep_times,
        **options,
    )


def main() -> int:
    opti, X = build()
    sol = bridged(opti, X, OBSTACLES).solve()
    print(f"{sol.status}: {sol.iterations} iterations, objective {sol.objective:.6g}, {1e3 * sol.wall_time_s:.1f} ms")
    print(f"certified: {sol.success}, clearance at the samples {sol.certificate.min_clearance:.4f} m")
    print("path:", np.round(sol.value(X)[:, ::10].T, 3).tolist())
    return 0 if sol.success else 1


if __name__ == "__main__":
    raise SystemExit(main())
