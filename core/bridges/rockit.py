"""Decoupled separating hyperplanes in a rockit ``Ocp`` (the optional extra ``rockit``: ``rockit-meco``).

:class:`RockitBridge` samples the robot's vertices on the Ocp's control grid
(``ocp.sample(..., grid="control")``), so any rockit transcription whose
samples are known works (multiple shooting, single shooting, collocation),
and hands the Opti rockit transcribes to, with those samples, to an
:class:`~sephyr.bridges.opti.OptiBridge`.  Between the samples the
certificate checks the motion as rockit's integrator defines it
(``grid="integrator"``, ``refine`` sub-steps per interval: sampled, not
proved).  :meth:`RockitBridge.solve` returns rockit's own ``OcpSolution``, so
``sol.sample(x, grid="control")`` reads as after ``ocp.solve()``; the bridge's
verdict is :attr:`RockitBridge.last`.

:func:`coupled_rockit` writes the coupled formulation (the paper's baseline:
hyperplanes as decision variables) into an Ocp, for comparison on the same
problem.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping, Sequence

import casadi as ca
import numpy as np

from ..config import resolve_bridge
from ..errors import ConfigError
from ..manager import PluginManager, default_manager
from ..motion import Motion
from ..shapes import Primitives, Shape
from .opti import BridgeSolution, OptiBridge, check_between_samples, robot_layout


def _rockit():
    try:
        return importlib.import_module("rockit")
    except ImportError:
        raise ConfigError(
            "rockit", "is not installed", accepted='pip install "sephyr[rockit]" (the rockit-meco package)'
        ) from None


def transcribed_opti(ocp) -> ca.Opti:
    """The ``casadi.Opti`` rockit transcribed ``ocp`` into (rockit keeps it on its method; no public accessor)."""
    rockit = _rockit()
    if not isinstance(ocp, rockit.Ocp):
        raise ConfigError("ocp", f"got {type(ocp).__name__}", accepted="a rockit.Ocp")
    ocp._transcribe()
    opti = getattr(getattr(ocp._transcribed, "_method", None), "opti", None)
    if not isinstance(opti, ca.Opti):
        raise ConfigError(
            "ocp",
            f"rockit {getattr(rockit, '__version__', '?')} keeps no Opti where sephyr looks for it",
            accepted="rockit-meco 0.6 with a direct method (MultipleShooting, SingleShooting, DirectCollocation)",
        )
    return opti


def sampled(ocp, expr: ca.MX, grid: str, **kwargs) -> tuple[np.ndarray | ca.MX, list[ca.MX]]:
    """``expr`` (a column) at each point of ``grid``: its times (numbers, or an expression of the Opti's variables
    for a free final time) and one column per point."""
    times, values = ocp.sample(expr, grid=grid, **kwargs)
    values = ca.MX(values)
    if values.shape[0] != expr.numel():  # rockit returns (points, n) or (n, points) by expression shape
        values = values.T
    try:
        t = np.asarray(ca.evalf(times), dtype=float).reshape(-1)
    except RuntimeError:  # a free final time: the times are expressions of the Opti's variables
        t = ca.vec(ca.MX(times))
    return t, [values[:, k] for k in range(values.shape[1])]


class RockitBridge:
    """sephyr's decoupled collision constraints on a rockit ``Ocp``.

    ``vertices``: the robot's vertices as a function of the Ocp's state
    expression ``ocp.x`` (a Python callable or a ``casadi.Function``),
    returning (Nr * v, d) rows as ``robot`` lays its primitives out.  The
    other arguments are :class:`~sephyr.bridges.opti.OptiBridge`'s; the
    certificate checks ``certify.refine`` sub-steps per interval of rockit's
    integrator (1: the samples only).
    """

    def __init__(
        self,
        ocp,
        vertices: Callable | ca.Function,
        robot: Primitives | Sequence[Shape],
        obstacles: Sequence[Shape] = (),
        *,
        motions: Sequence[Motion | None] = (),
        between_samples: str = "samples",
        clearance: float = 0.0,
        update: bool = True,
        config: Mapping | None = None,
        plugins: PluginManager | None = None,
    ):
        self.ocp = ocp
        opti = transcribed_opti(ocp)
        layout = robot_layout(robot)
        rows = layout.n * layout.vertices.shape[-2]
        try:
            body = ca.MX(vertices(ocp.x))
        except (RuntimeError, TypeError, ValueError) as exc:
            raise ConfigError("vertices", f"failed on the Ocp's state: {exc}", accepted="a function of ocp.x") from None
        if body.shape != (rows, layout.dim):
            raise ConfigError(
                "vertices", f"returns shape {body.shape}", accepted=f"({rows}, {layout.dim}): one vertex per row"
            )
        flat = ca.vec(body.T)
        times, samples = sampled(ocp, flat, "control")
        substeps, substep_times = [], None
        refine = resolve_bridge(config or {}, plugins or default_manager())["certify"]["refine"]
        if refine > 1:
            substep_times, fine = sampled(ocp, flat, "integrator", refine=refine)
            substeps = [ca.reshape(v, layout.dim, rows).T for v in fine]
        if isinstance(times, ca.MX) and any(m is not None for m in motions):
            raise ConfigError(
                "motions",
                "moving obstacles need the samples' times, and this Ocp's final time is free",
                accepted="a fixed T with moving obstacles",
            )
        self.opti_bridge = OptiBridge(
            opti,
            [ca.reshape(v, layout.dim, rows).T for v in samples],
            layout,
            obstacles,
            motions=motions,
            times=times,
            between_samples=between_samples,
            substeps=substeps,
            substep_times=substep_times,
            clearance=clearance,
            update=update,
            config=config,
            plugins=plugins,
        )
        #: the bridge's verdict on the last solve: success (certified), status, certificate, iterations, ...
        self.last: BridgeSolution | None = None

    def solve(self, warm_start: BridgeSolution | None = None):
        """Solve the Ocp with the obstacles; rockit's ``OcpSolution`` of the result (the verdict: :attr:`last`)."""
        solution = importlib.import_module("rockit.solution")
        self.last = self.opti_bridge.solve(warm_start)
        return solution.OcpSolution(self.last, self.ocp)


def coupled_rockit(
    ocp, vertices: Callable | ca.Function, robot, obstacles: Sequence[Shape], between_samples: str = "samples"
) -> list:
    """The coupled formulation (paper Section IV) written into ``ocp``: per robot primitive and obstacle a plane
    ``(w, b)`` of decision variables, with ``w·p_r ≥ b + D`` for the robot's vertices, ``w·p_o + r_o ≤ b`` for the
    obstacle's and ``‖w‖² ≤ 1``. ``between_samples``: ``"samples"`` (a plane at every control-grid point, as in
    rockit's own hyperplane example) or ``"swept"`` (a plane per interval, held by the robot's vertices at both
    of its ends: each interval's hull, for a robot of circles or spheres). Static obstacles only (their vertices
    are constants). Returns the planes' variables ``[(w, b), ...]``, primitive-major."""
    layout = robot_layout(robot)
    check_between_samples(between_samples, layout)
    obstacle_primitives = Primitives.from_shapes(list(obstacles))
    v_per = layout.vertices.shape[-2]
    body = ca.MX(vertices(ocp.x))
    planes = []
    for j in range(layout.n):
        for l in range(obstacle_primitives.n):
            if between_samples == "swept":  # a control: one plane per interval
                w, b = ocp.control(layout.dim), ocp.control()
                ends, grid = (body, ocp.next(body)), {}
            else:
                w = ocp.variable(layout.dim, grid="control", include_last=True)
                b = ocp.variable(grid="control", include_last=True)
                ends, grid = (body,), {"grid": "control"}
            for end in ends:
                for v in np.nonzero(layout.mask[j])[0]:
                    ocp.subject_to(ca.dot(w, end[j * v_per + v, :].T) >= b + float(layout.inflation[j]), **grid)
            inflation = float(obstacle_primitives.inflation[l])
            for q in obstacle_primitives.vertices[l][obstacle_primitives.mask[l]]:
                ocp.subject_to(ca.dot(w, ca.DM(q)) + inflation <= b, **grid)
            ocp.subject_to(ca.sumsqr(w) <= 1, **grid)
            ocp.set_initial(w, ca.DM.ones(layout.dim) / np.sqrt(layout.dim))
            planes.append((w, b))
    return planes
