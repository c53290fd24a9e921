"""From a config to a certified result: build the plugins, transcribe, solve, check."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from .certify import certification_backend, certify, distances
from .config import Config, load_config
from .errors import ConfigError
from .hyperplanes import Filters, HyperplaneEngine
from .interfaces import BroadPhaseBackend, Formulation, HyperplaneBackend, NLPSolver, Plugin, Robot, Scenario, Transcription
from .manager import PluginManager
from .result import Result
from .scene import Scene


@dataclass
class Pipeline:
    """Every configured plugin, instantiated."""

    config: Config
    robot: Robot
    scenario: Scenario
    transcription: Transcription
    formulation: Formulation
    in_collision: HyperplaneBackend
    collision_free: HyperplaneBackend
    broad_phase: BroadPhaseBackend
    solver: NLPSolver
    filters: Filters
    certifier: BroadPhaseBackend


def instantiate(plugins: PluginManager, kind: str, section: str, table: Mapping[str, Any], selector: str) -> Plugin:
    cls = plugins.get(kind, table[selector], key=f"{section}.{selector}")
    options = {k: v for k, v in table.items() if k != selector}
    try:
        return cls(**options)
    except ConfigError as exc:
        if exc.key == section or exc.key.startswith(section.split(".")[0] + ".") or exc.key.startswith(section.split(".")[0] + "["):
            raise
        # plugins name their own option; the full key path is added here
        raise exc.with_key(f"{section}.{exc.key}") from None


def build(config: Config | Mapping | str, plugins: PluginManager | None = None) -> Pipeline:
    plugins = plugins or PluginManager()
    cfg = load_config(config, plugins=plugins)
    d = cfg.data
    make = lambda kind, section, selector="name": instantiate(plugins, kind, section, _section(d, section), selector)  # noqa: E731
    return Pipeline(
        config=cfg,
        robot=make("robot", "robot"),
        scenario=make("scenario", "scenario"),
        transcription=make("transcription", "transcription"),
        formulation=make("formulation", "formulation"),
        in_collision=make("hyperplane", "hyperplanes.in_collision", "backend"),
        collision_free=make("hyperplane", "hyperplanes.collision_free", "backend"),
        broad_phase=make("broad_phase", "broad_phase", "backend"),
        solver=make("nlp_solver", "solver"),
        filters=Filters(**d["filters"]),
        certifier=certification_backend(d["certify"]["backend"], plugins),
    )


def _section(data: dict, dotted: str) -> dict:
    node = data
    for part in dotted.split("."):
        node = node[part]
    return node


def check_endpoints(ocp, backend: BroadPhaseBackend, tolerance: float) -> None:
    """Start or goal inside an obstacle is bad input, not a solver failure."""
    states = ocp.state_values(ocp.nlp.bounds()["x0"])
    dist = distances(ocp, states[:, [0, -1]], backend)
    for key, row in (("scenario.start", dist[0]), ("scenario.goal", dist[-1])):
        if row.size and row.min() < -tolerance:
            j, l = np.unravel_index(int(np.argmin(row)), row.shape)
            raise ConfigError(
                key,
                f"the robot there overlaps obstacle {l} (signed distance {row[j, l]:.4g} m)",
                accepted="a start and goal where the robot is collision-free",
            )


def solve(config: Config | Mapping | str, *, plugins: PluginManager | None = None) -> Result:
    """Solve one planning problem; invalid input raises ConfigError, solver trouble is a result."""
    t_build = time.perf_counter()
    pipe = build(config, plugins)
    robot = pipe.robot
    scene: Scene = pipe.scenario.build(robot)
    robot.check_scene(scene)
    ocp = pipe.transcription.transcribe(robot, scene)
    cert_options = pipe.config["certify"]
    tolerance = cert_options["tolerance"]
    check_endpoints(ocp, pipe.certifier, tolerance)
    engine = HyperplaneEngine(
        robot.primitive_layout(),
        scene.obstacle_primitives,
        ocp.n_samples,
        pipe.in_collision,
        pipe.collision_free,
        pipe.broad_phase,
        pipe.filters,
    )
    pipe.formulation.apply(ocp, engine)
    build_time = time.perf_counter() - t_build
    resolved = pipe.config.to_dict()
    if getattr(robot, "urdf_path", None) is not None:  # the file actually used, so the result reproduces the run
        resolved["robot"]["urdf"] = str(robot.urdf_path)
    out = pipe.solver.solve(ocp.nlp)
    states = ocp.state_values(out.x)
    controls = ocp.control_values(out.x)
    cert, sample_distances = certify(ocp, out.x, pipe.certifier, refine=cert_options["refine"], margin=cert_options["margin"], tolerance=tolerance)
    success = out.success and cert.collision_free
    status, reason = out.status, out.reason
    if out.success and not cert.collision_free:
        status = "collision"
        w = cert.worst_pair
        reason = f"the solver converged ({out.status}) but the trajectory collides: clearance {cert.min_clearance:.3g} m at sample {w['sample']} (obstacle {w['obstacle']})"
    s = engine.stats
    n_ls, n_qp = s.n_ls, s.n_qp
    if pipe.formulation.counts_initialisation:
        n_ls, n_qp = n_ls + s.n_ls_init, n_qp + s.n_qp_init
    return Result(
        success=bool(success),
        status=status,
        reason=reason,
        iterations=out.iterations,
        wall_time_s=out.wall_time_s,
        wall_per_iter_s=out.wall_time_s / max(out.iterations, 1),
        build_time_s=build_time,
        objective=out.objective,
        n_ls=n_ls,
        n_qp=n_qp,
        t_ls_s=s.t_ls_s,
        t_qp_s=s.t_qp_s,
        min_clearance=cert.min_clearance,
        min_clearance_continuous=cert.min_clearance_continuous,
        collision_free=cert.collision_free,
        inter_sample_collision=cert.inter_sample_collision,
        solver_status=out.status,
        n_qp_fallback=s.n_qp_fallback,
        trajectory=states.T.tolist(),
        controls=controls.T.tolist(),
        times=ocp.sample_times(out.x).tolist(),
        final_time_s=ocp.final_time(out.x) if ocp.time_block else None,
        scene=scene.to_dict(),
        config=resolved,
        hyperplanes=s.summary(),
        solver_stats=out.stats,
        worst_pair=cert.worst_pair,
        certificate=cert.to_dict(),
        active_hyperplanes=active_hyperplanes(engine, sample_distances, max(pipe.filters.broad_phase_ls, pipe.filters.broad_phase_qp)),
    )


def active_hyperplanes(engine: HyperplaneEngine, dist: np.ndarray, threshold: float) -> list[dict]:
    """The final hyperplanes of the pairs that matter (within the broad-phase threshold)."""
    if dist.size == 0:
        return []
    rows = []
    for k, j, l in zip(*np.nonzero(dist <= threshold)):
        rows.append({"sample": int(k), "robot_primitive": int(j), "obstacle": int(l), "normal": engine.w[k, j, l].tolist(), "offset": float(engine.offset[k, j, l])})
    return rows


__all__ = ["Pipeline", "build", "solve"]
