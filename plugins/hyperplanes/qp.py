"""Hard-margin QP-SVM hyperplanes (paper Eq. 5 without slack) through qpsolvers.

One QP per pair (qpsolvers solves one problem per call): variables ``(w, b)``,
``min ½‖w‖²`` s.t. ``Γ_k(w·y_k + b) ≥ 1``.  Every answer is verified with its
own KKT residuals (primal feasibility of the margins, stationarity,
complementarity, dual sign); a pair that fails verification is reported
``ok = False`` and the engine falls back to the LS-SVM hyperplane for it.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from sephyr.errors import ConfigError
from sephyr.hookspecs import hookimpl
from sephyr.interfaces import HyperplaneBackend, HyperplaneBatch
from sephyr.options import Option, positive


@dataclass(frozen=True)
class QPBackendInfo:
    """What sephyr knows about one qpsolvers backend."""

    settings: dict = field(default_factory=dict)  # defaults that make it accurate enough
    offset_weight: float = 0.0  # weight on b² in P; > 0 for solvers that need P positive definite
    angle_tolerance_deg: float = 1e-3  # accuracy of the normal against the exact reference (tests)


QP_BACKENDS: dict[str, QPBackendInfo] = {
    # Measured on 2D point/box pairs: proxqp at its default tolerances returned
    # normals 15 degrees off, and without its duality-gap test its multipliers
    # leave complementarity gaps of 1e-5; osqp violated margins by 2e-3.
    "proxqp": QPBackendInfo(
        {"eps_abs": 1e-9, "eps_rel": 0.0, "check_duality_gap": True, "eps_duality_gap_abs": 1e-10, "eps_duality_gap_rel": 0.0},
        angle_tolerance_deg=1e-2,
    ),
    "osqp": QPBackendInfo({"eps_abs": 1e-10, "eps_rel": 1e-10, "polishing": True, "max_iter": 200000}),
    "quadprog": QPBackendInfo(offset_weight=1e-6, angle_tolerance_deg=1e-2),
    "daqp": QPBackendInfo(),
    "piqp": QPBackendInfo(angle_tolerance_deg=1e-2),
    "clarabel": QPBackendInfo(angle_tolerance_deg=1e-2),
}


def installed_qp_backends() -> list[str]:
    import qpsolvers

    return sorted(qpsolvers.available_solvers)


@dataclass
class QPCheck:
    ok: bool
    reason: str = ""


def verify_svm_solution(P, G, h, x, z, tol: float) -> QPCheck:
    """KKT check of ``min ½xᵀPx`` s.t. ``Gx ≤ h`` at primal ``x``, dual ``z``."""
    if x is None or not np.all(np.isfinite(x)):
        return QPCheck(False, "no finite primal solution")
    slack = G @ x - h
    if slack.max() > tol:
        return QPCheck(False, f"margin constraint violated by {slack.max():.2e}")
    if z is None or not np.all(np.isfinite(z)):
        return QPCheck(False, "no dual solution to verify optimality")
    scale = max(1.0, float(np.abs(x).max()))
    if z.min() < -tol * scale:
        return QPCheck(False, f"negative multiplier {z.min():.2e}")
    stationarity = np.abs(P @ x + G.T @ z).max()
    if stationarity > tol * scale:
        return QPCheck(False, f"stationarity residual {stationarity:.2e}")
    gap = abs(float(z @ slack))
    if gap > tol * max(1.0, float(x @ P @ x)):
        return QPCheck(False, f"complementarity gap {gap:.2e}")
    return QPCheck(True)


class QPSVM(HyperplaneBackend):
    name = "qp"
    summary = "hard-margin QP-SVM (paper Eq. 5) through any qpsolvers backend, KKT-verified"
    allows_penetration = False
    options = {
        "solver": Option("proxqp", "str", "qpsolvers backend name (proxqp as in the paper; see `sephyr plugins`)"),
        "settings": Option({}, "table", "solver settings passed to qpsolvers, on top of sephyr's accuracy defaults"),
        "tolerance": Option(1e-6, "float", "KKT residual accepted when verifying each answer", positive),
    }

    def __init__(self, solver: str = "proxqp", settings: dict | None = None, tolerance: float = 1e-6):
        super().__init__(solver=solver, settings=settings or {}, tolerance=tolerance)
        available = installed_qp_backends()
        if solver not in available:
            raise ConfigError(
                "solver",
                f"qpsolvers backend {solver!r} is not installed",
                accepted=", ".join(repr(s) for s in available) + " (install others with pip, e.g. `pip install qpsolvers[open_source_solvers]`)",
            )
        self.solver = solver
        info = QP_BACKENDS.get(solver, QPBackendInfo())
        self.offset_weight = info.offset_weight
        self.settings = {**info.settings, **(settings or {})}
        self.tolerance = tolerance

    def solve(self, robot_vertices, robot_mask, obstacle_vertices, obstacle_mask) -> HyperplaneBatch:
        import qpsolvers

        n_pairs, _, d = robot_vertices.shape
        w = np.zeros((n_pairs, d))
        b = np.zeros(n_pairs)
        ok = np.zeros(n_pairs, dtype=bool)
        reasons: list[str] = []
        P = np.eye(d + 1)
        P[d, d] = self.offset_weight
        q = np.zeros(d + 1)
        for i in range(n_pairs):
            y = np.vstack([robot_vertices[i][robot_mask[i]], obstacle_vertices[i][obstacle_mask[i]]])
            labels = np.concatenate([np.ones(robot_mask[i].sum()), -np.ones(obstacle_mask[i].sum())])
            centre = y.mean(axis=0)
            G = -labels[:, None] * np.hstack([y - centre, np.ones((len(y), 1))])
            h = -np.ones(len(y))
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    sol = qpsolvers.solve_problem(qpsolvers.Problem(P, q, G, h), solver=self.solver, **self.settings)
            except Exception as exc:  # backends raise assorted errors on infeasible input
                reasons.append(f"{self.solver}: {type(exc).__name__}: {exc}")
                continue
            check = verify_svm_solution(P, G, h, sol.x, sol.z, self.tolerance) if sol.found else QPCheck(False, "solver reported no solution")
            if not check.ok:
                reasons.append(f"{self.solver}: {check.reason}")
                continue
            w[i] = sol.x[:d]
            b[i] = sol.x[d] - sol.x[:d] @ centre
            ok[i] = True
        return HyperplaneBatch(w, b, ok, reasons)


@hookimpl
def sephyr_register_hyperplane_backends(register):
    register.add(QPSVM)
