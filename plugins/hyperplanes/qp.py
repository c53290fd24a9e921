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
from sephyr.errors import ConfigError, closest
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
    # On a turning rectangle's hulls near touching (degenerate: parallel faces,
    # gaps of 1e-3 m and less) a few QPs ran for seconds: one solve spent 59 s
    # in 233 QPs; capped at 1 000 iterations it took 1.3 s, the same success
    # and objective (+0.003 %), the capped QPs falling back to the LS-SVM.
    "proxqp": QPBackendInfo(
        {
            "eps_abs": 1e-9,
            "eps_rel": 0.0,
            "check_duality_gap": True,
            "eps_duality_gap_abs": 1e-10,
            "eps_duality_gap_rel": 0.0,
            "max_iter": 1000,
        },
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


def known_qp_backends() -> list[str]:
    """Every backend qpsolvers has an adapter for, installed or not (its one ``<name>_`` module per backend)."""
    import pkgutil

    import qpsolvers.solvers

    return sorted(m.name[:-1] for m in pkgutil.iter_modules(qpsolvers.solvers.__path__) if m.name.endswith("_"))


def verify_svm_batch(
    P: np.ndarray, G: np.ndarray, mask: np.ndarray, x: np.ndarray, z: np.ndarray, tol: float
) -> list[str]:
    """KKT check of ``min ½xᵀPx`` s.t. ``G x ≤ -1`` for a batch of answers, all at once.

    ``G`` (n, m, k) with ``mask`` (n, m) marking real rows, primal ``x`` (n, k),
    dual ``z`` (n, m; NaN where the solver gave none).  Returns one reason per
    answer, ``""`` where it is accepted.
    """
    # reductions over the batch first, reasons only for the answers that fail: scalar checks per pair cost about
    # 10 µs a pair here (1.5x at 10 pairs, 2.6x at 100; the same at one or two). Each test is its residual minus
    # its tolerance (a - t <= 0 exactly when a <= t), so one max decides them all; a NaN anywhere (no finite
    # answer, no multipliers) makes that max NaN, which is never accepted
    residual = np.matmul(G, x[:, :, None])[:, :, 0] + 1.0  # G x - h, h = -1 (padding rows are finite copies)
    slack = np.where(mask, residual, -np.inf).max(axis=1)
    z = np.where(mask, z, 0.0)
    low = z.min(axis=1)
    scale = np.maximum(1.0, np.abs(x).max(axis=1))
    stationarity = np.abs(x @ P.T + np.matmul(z[:, None, :], G)[:, 0, :]).max(axis=1)
    curvature = ((x @ P) * x).sum(axis=1)
    gap = np.abs((z * residual).sum(axis=1))  # z is 0 on padding rows
    excess = np.stack(
        [slack - tol, -low - tol * scale, stationarity - tol * scale, gap - tol * np.maximum(1.0, curvature)]
    )
    accepted = excess.max(axis=0) <= 0.0
    if accepted.all():
        return [""] * len(x)
    finite_x = np.isfinite(x).all(axis=1)
    finite_z = np.isfinite(z).all(axis=1)
    reasons = [""] * len(x)
    for i in np.nonzero(~accepted)[0].tolist():
        if not finite_x[i]:
            reasons[i] = "no finite primal solution"
        elif not slack[i] <= tol:
            reasons[i] = f"margin constraint violated by {slack[i]:.2e}"
        elif not finite_z[i]:
            reasons[i] = "no dual solution to verify optimality"
        elif not low[i] >= -tol * scale[i]:
            reasons[i] = f"negative multiplier {low[i]:.2e}"
        elif not stationarity[i] <= tol * scale[i]:
            reasons[i] = f"stationarity residual {stationarity[i]:.2e}"
        else:
            reasons[i] = f"complementarity gap {gap[i]:.2e}"
    return reasons


class QPSVM(HyperplaneBackend):
    name = "qp"
    summary = "hard-margin QP-SVM (paper Eq. 5) through any qpsolvers backend, KKT-verified"
    allows_penetration = False
    options = {
        "solver": Option(
            "quadprog",
            "str",
            "qpsolvers backend name (see `sephyr plugins`): quadprog, the fastest that solves the near-touching "
            "pairs on polygons (docs/between_samples.md); proxqp as in the paper",
        ),
        "settings": Option({}, "table", "solver settings passed to qpsolvers, on top of sephyr's accuracy defaults"),
        "tolerance": Option(1e-6, "float", "KKT residual accepted when verifying each answer", positive),
    }

    def __init__(self, **options):
        super().__init__(**options)
        solver = self.solver
        available = installed_qp_backends()
        if solver not in available:
            known = known_qp_backends()
            problem = (
                f"qpsolvers backend {solver!r} is not installed"
                if solver in known
                else f"qpsolvers has no backend {solver!r}"
            )
            raise ConfigError(
                "solver",
                problem,
                accepted=", ".join(repr(s) for s in available)
                + " (install others with pip, e.g. `pip install qpsolvers[open_source_solvers]`)",
                suggestion=None if solver in known else closest(solver, known),
            )
        info = QP_BACKENDS.get(solver, QPBackendInfo())
        self.offset_weight = info.offset_weight
        user_settings = self.settings
        self.settings = {**info.settings, **self.settings}  # sephyr's accuracy defaults, the user's on top
        if user_settings:
            self._check_settings(user_settings)
        self._by_size: dict[tuple, tuple] = {}

    def _check_settings(self, user_settings: dict) -> None:
        """One tiny QP with the settings: a backend that rejects one (unknown name, wrong type) says so now.

        Otherwise every pair solve would raise, each be counted as a failed
        QP and replaced by the LS-SVM plane: a silently different method.
        """
        import qpsolvers

        problem = qpsolvers.Problem(np.eye(2), np.zeros(2), np.array([[-1.0, -1.0]]), np.array([-1.0]))
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                qpsolvers.solve_problem(problem, solver=self.solver, **self.settings)
        except Exception as exc:  # each backend rejects settings with its own error type
            raise ConfigError(
                "settings",
                f"{self.solver} rejects {sorted(user_settings)}: {type(exc).__name__}: {str(exc).splitlines()[0]}",
                accepted=f"settings {self.solver} knows (see its documentation)",
            ) from None

    def solve(self, robot_vertices, robot_mask, obstacle_vertices, obstacle_mask) -> HyperplaneBatch:
        import qpsolvers

        n_pairs, n_robot, d = robot_vertices.shape
        if n_pairs == 0:
            return HyperplaneBatch(np.zeros((0, d)), np.zeros(0), np.zeros(0, bool), [])
        # the engine hands a backend a few pairs a call, so the call's fixed cost is most of a pair's: every step
        # below is one numpy call for the batch, and what depends only on the sizes is built once (_constants)
        P, q, h, signs = self._constants(n_robot, obstacle_vertices.shape[1], d)
        y = np.concatenate([robot_vertices, obstacle_vertices], axis=1)
        mask = np.concatenate([robot_mask, obstacle_mask], axis=1)
        centre = (y * mask[..., None]).sum(axis=1) / mask.sum(axis=1)[:, None]
        # centred and scaled to unit size: the hard-margin SVM's normal does not depend on the scale
        # (w of the scaled problem is scale × w), but QP tolerances do: a scene in micrometres made
        # ProxQP fail 1 482 of 2 088 solves and take 40 s
        rel = np.where(mask[..., None], y - centre[:, None, :], 0.0)
        scale = np.maximum(np.abs(rel).max(axis=(1, 2)), 1e-300)
        G_all = np.empty(mask.shape + (d + 1,))  # rows -Γ_k (y_k, 1): G (w, b) ≤ -1 is Γ_k (w·y_k + b) ≥ 1
        G_all[..., :d] = rel / scale[:, None, None]
        G_all[..., d] = 1.0
        G_all *= signs
        x = np.full((n_pairs, d + 1), np.nan)
        z = np.full(mask.shape, np.nan)
        failed: dict[int, str] = {}
        full = mask.all(axis=1).tolist()  # most pairs have no padding: their rows need no gather
        with warnings.catch_warnings():  # once for the batch: entering it per pair cost as much as a QP
            warnings.simplefilter("ignore")
            for i in range(n_pairs):  # qpsolvers solves one problem per call
                G = G_all[i] if full[i] else G_all[i][mask[i]]
                try:
                    sol = qpsolvers.solve_problem(
                        qpsolvers.Problem(P, q, G, h[: len(G)]), solver=self.solver, **self.settings
                    )
                except Exception as exc:  # backends raise assorted errors on infeasible input
                    failed[i] = f"{type(exc).__name__}: {exc}"
                    continue
                if not sol.found or sol.x is None:
                    failed[i] = "solver reported no solution"
                    continue
                x[i] = sol.x
                if sol.z is not None:
                    if full[i]:
                        z[i] = sol.z
                    else:
                        z[i, mask[i]] = sol.z
        checks = verify_svm_batch(P, G_all, mask, x, z, self.tolerance)
        reasons = [
            f"{self.solver}: {failed.get(i, reason)}" for i, reason in enumerate(checks) if reason or i in failed
        ]
        ok = np.array([not reason and i not in failed for i, reason in enumerate(checks)], dtype=bool)
        w = np.where(ok[:, None], x[:, :d] / scale[:, None], 0.0)
        b = np.where(ok, x[:, d] - (w * centre).sum(axis=1), 0.0)
        return HyperplaneBatch(w, b, ok, reasons)

    def _constants(self, n_robot: int, n_obstacle: int, d: int) -> tuple:
        """P, q, h and the label signs of a pair's QP for these vertex counts, built once each."""
        key = (n_robot, n_obstacle, d)
        if key not in self._by_size:
            P = np.eye(d + 1)
            P[d, d] = self.offset_weight
            signs = np.concatenate([-np.ones(n_robot), np.ones(n_obstacle)])[:, None]  # -Γ: robot +1, obstacle -1
            self._by_size[key] = (P, np.zeros(d + 1), -np.ones(n_robot + n_obstacle), signs)
        return self._by_size[key]


@hookimpl
def sephyr_register_hyperplane_backends(register):
    register.add(QPSVM)
