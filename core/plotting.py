"""Figures of a result (matplotlib, imported only when asked for)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .errors import ConfigError, SephyrError
from .files import check_output_path, is_special

if TYPE_CHECKING:  # a result draws itself through this module: the import is for the annotations only
    from .result import Result


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise SephyrError("--plot needs matplotlib: pip install 'sephyr[plot]'") from None
    return plt


def check_plot_path(path: str | Path, key: str = "--plot") -> None:
    """Before any solving: matplotlib is there, it can write this format, and the path is writable."""
    plt = _pyplot()
    formats = plt.figure().canvas.get_supported_filetypes()
    plt.close("all")
    path = Path(path)
    suffix = path.suffix.lstrip(".").lower()
    if suffix and suffix not in formats:
        raise ConfigError(
            key, f"matplotlib cannot write .{suffix} files", accepted=", ".join(f".{f}" for f in sorted(formats))
        )
    if not suffix and not is_special(path):
        raise ConfigError(key, f"{path} has no file extension", accepted="e.g. figure.png, figure.pdf, figure.svg")
    check_output_path(path, key)


def plot_result(result: Result, path: Path) -> None:
    plt = _pyplot()
    from .pipeline import build_robot

    robot = build_robot(result.config)
    obstacles, motions = scene_obstacles(result.scene)
    posed = robot.posed_vertices(np.asarray(result.trajectory))  # (K, Nr, v, d)
    if robot.dim == 3:
        _plot_3d(result, robot, posed, obstacles, path, plt)
        return
    traj = _reference_path(robot, np.asarray(result.trajectory), posed)
    fig, ax = plt.subplots(figsize=(6, 6))
    times = np.asarray(result.times) + float(result.scene.get("time", 0.0))
    draw_2d(ax, plt, robot, posed, times, obstacles, motions)
    ax.plot(*traj.T, "-o", color="tab:blue", markersize=2, label="trajectory")
    span = np.ptp(np.vstack([traj] + [o.vertices for o in obstacles]), axis=0).max() if obstacles else 1.0
    for i, plane in enumerate(result.active_hyperplanes):
        w, b = np.asarray(plane["normal"]), plane["offset"]
        # the slot's robot position: its sample, or the middle of its interval (swept)
        centre = posed[plane.get("samples", [plane["sample"]]), plane["robot_primitive"]].mean(axis=(0, 1))
        foot = centre - (w @ centre + b) * w  # the robot's projection onto the plane w·p + b = 0
        tangent = np.array([-w[1], w[0]]) * 0.08 * span
        ax.plot(
            *np.stack([foot - tangent, foot + tangent]).T,
            color="tab:red",
            linewidth=0.8,
            alpha=0.7,
            label="active hyperplanes" if i == 0 else None,
        )
    _mark_inter_sample_collision(ax, result)
    ax.plot(*traj[0], "s", color="tab:green", label="start")
    ax.plot(*traj[-1], "*", color="tab:orange", markersize=12, label="goal")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(
        f"{'success' if result.success else 'failed'}: {result.iterations} iterations, clearance "
        f"{result.min_clearance:.3g} m"
    )
    ax.legend(loc="best", fontsize="small")
    _save(fig, path, plt, dpi=120)


def scene_obstacles(scene: dict) -> tuple[list, list]:
    """The obstacle shapes of a recorded scene (where they are at time 0) and their motions (None: static)."""
    from sephyr.shapes import shape_from_config

    from .motion import MOTION_KEYS, motion_from_config

    shapes, motions = [], []
    for i, table in enumerate(scene["obstacles"]):
        shape = shape_from_config({k: v for k, v in table.items() if k not in MOTION_KEYS}, f"scene.obstacles[{i}]")
        shapes.append(shape)
        motions.append(motion_from_config(table, f"scene.obstacles[{i}]", shape.dim))
    return shapes, motions


def draw_2d(ax, plt, robot, posed: np.ndarray, times: np.ndarray, obstacles, motions) -> None:
    """Obstacles and the robot's footprint at every sample; a moving obstacle where it passes closest.

    With moving obstacles the footprints take the colour of their time; each
    moving obstacle is drawn at the sample where it comes closest to the robot,
    in that sample's colour (a footprint and an obstacle of one colour are one
    instant), with its track over the trajectory dotted and its pose at the
    first sample in outline.
    """
    layout = robot.primitive_layout()
    moving = any(m is not None for m in motions)
    cmap = plt.cm.viridis
    norm = plt.Normalize(times[0], times[-1] if times[-1] > times[0] else times[0] + 1.0)
    centre = posed[:, 0][:, layout.mask[0]].mean(axis=1)  # the first primitive's centre at every sample
    for shape, motion in zip(obstacles, motions, strict=True):
        if motion is None:
            _patch(ax, plt, shape.vertices, shape, color="0.35")
            continue
        shifts = motion.displacement(times)  # (K, d)
        track = shape.vertices.mean(axis=0) + shifts
        k = int(np.argmin(np.linalg.norm(track - centre, axis=1)))
        ax.plot(*track.T, ":", color="0.5", linewidth=0.8)
        _patch(ax, plt, shape.vertices + shifts[0], shape, color="0.5", alpha=0.6, fill=False)
        _patch(ax, plt, shape.vertices + shifts[k], shape, color=cmap(norm(times[k])), alpha=0.8)
    for k, sample in enumerate(posed):  # the robot's footprint at every sample, from its own primitives
        colour = cmap(norm(times[k])) if moving else "tab:blue"
        for j in range(layout.n):
            v = sample[j][layout.mask[j]]
            if layout.cores[j] in ("point", "segment"):
                for p in v:
                    ax.add_patch(plt.Circle(p, float(layout.inflation[j]), fill=False, color=colour, alpha=0.45))
            else:
                ax.add_patch(plt.Polygon(v, fill=False, color=colour, alpha=0.45))
    if moving:
        scale = plt.cm.ScalarMappable(cmap=cmap, norm=norm)
        ax.figure.colorbar(scale, ax=ax, shrink=0.7, label="time (s): footprints, moving obstacles at closest")


def _patch(ax, plt, vertices: np.ndarray, shape, color, alpha: float = 1.0, fill: bool = True) -> None:
    if shape.core == "point":
        ax.add_patch(plt.Circle(vertices[0], shape.inflation, color=color, alpha=alpha, fill=fill))
    elif shape.core == "segment":
        ax.plot(*vertices.T, color=color, alpha=alpha, linewidth=72 * shape.inflation, solid_capstyle="round")
    else:
        ax.add_patch(plt.Polygon(vertices, color=color, alpha=alpha, fill=fill))


def _plot_3d(result: Result, robot, posed: np.ndarray, obstacles, path: Path, plt) -> None:
    """The arm's collision capsules along the trajectory, the boxes and the path of its tool point."""
    layout = robot.primitive_layout()
    traj = np.asarray(result.trajectory)
    fig = plt.figure(figsize=(7, 7))
    ax = fig.add_subplot(projection="3d")
    for shape in obstacles:
        v = shape.vertices
        if len(v) == 8:  # box corners: edges join corners that differ in one coordinate bit
            for i in range(8):
                for bit in (1, 2, 4):
                    if i & bit == 0:
                        ax.plot(*np.stack([v[i], v[i | bit]]).T, color="0.3", linewidth=1)
        elif shape.inflation > 0:  # a sphere or capsule: drawn at its real size, not as a dot
            _wire_balls(ax, v, shape.inflation)
        else:
            ax.scatter(*v.T, color="0.3", s=20)
    colours = plt.cm.viridis(np.linspace(0, 1, len(traj)))
    for k, v in enumerate(posed):
        for j in range(layout.n):
            ax.plot(
                *v[j, :2].T,
                color=colours[k],
                linewidth=2 + 60 * float(layout.inflation[j]),
                alpha=0.35,
                solid_capstyle="round",
            )
    tool = [robot.tool_point(state) for state in traj]
    ee = np.array(tool) if tool and tool[0] is not None else posed[:, -1, -1, :]  # no tool point: the last vertex
    ax.plot(
        *ee.T,
        "-o",
        color="tab:red",
        markersize=2,
        label="end effector" if tool and tool[0] is not None else "last vertex",
    )
    ax.scatter(*np.asarray(result.scene["goal"]), marker="*", s=150, color="tab:orange", label="goal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    span = np.ptp(np.vstack([ee] + [o.vertices for o in obstacles]), axis=0).max() if obstacles else 1.0
    centre = np.vstack([ee] + [o.vertices for o in obstacles]).mean(axis=0) if obstacles else ee.mean(axis=0)
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre, strict=True):
        setter(c - span / 1.6, c + span / 1.6)
    title = (
        f"{'success' if result.success else 'failed'}: T = {result.final_time_s:.3g} s, clearance "
        f"{result.min_clearance:.3g} m"
        if result.final_time_s
        else f"clearance {result.min_clearance:.3g} m"
    )
    ax.set_title(title)
    _mark_inter_sample_collision(ax, result)
    ax.legend(loc="upper left")
    times = np.asarray(result.times)
    scale = plt.cm.ScalarMappable(cmap="viridis", norm=plt.Normalize(times[0], times[-1]))
    fig.colorbar(scale, ax=ax, shrink=0.6, pad=0.1, label="time along the trajectory (s)")  # the capsules' colours
    _save(fig, path, plt, dpi=110)


def _wire_balls(ax, centres: np.ndarray, radius: float) -> None:
    """Wireframe balls of ``radius`` around ``centres`` (a sphere: one; a capsule: its two ends, and the tube's
    four lines between them)."""
    u, w = np.meshgrid(np.linspace(0, 2 * np.pi, 13), np.linspace(0, np.pi, 7))
    ball = radius * np.stack([np.cos(u) * np.sin(w), np.sin(u) * np.sin(w), np.cos(w)])
    for c in centres:
        ax.plot_wireframe(*(ball + c[:, None, None]), color="0.35", linewidth=0.5)
    if len(centres) == 2:
        axis = centres[1] - centres[0]
        side = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 * np.linalg.norm(axis) else [0.0, 1.0, 0.0])
        side = radius * side / max(np.linalg.norm(side), 1e-12)
        up = radius * np.cross(axis, side) / max(np.linalg.norm(axis) * radius, 1e-12)
        for offset in (side, -side, up, -up):
            ax.plot(*(centres + offset).T, color="0.35", linewidth=0.5)


def plot_mpc(result, path: Path) -> None:
    """The executed closed-loop motion (``sephyr mpc --plot``): footprints and moving obstacles coloured by time."""
    plt = _pyplot()
    from .pipeline import build_robot

    robot = build_robot(result.config)
    obstacles, motions = scene_obstacles(result.scene)
    states = np.asarray(result.states)
    posed = robot.posed_vertices(states)
    fig, ax = plt.subplots(figsize=(7, 6))
    draw_2d(ax, plt, robot, posed, np.asarray(result.times), obstacles, motions)
    path_xy = _reference_path(robot, states, posed)
    ax.plot(*path_xy.T, "-", color="tab:blue", linewidth=1, label="executed")
    ax.plot(*path_xy[0], "s", color="tab:green", label="start")
    ax.plot(*np.asarray(result.scene["goal"]), "*", color="tab:orange", markersize=12, label="goal")
    timing = result.timing()
    _frame_loop(ax, path_xy, result.scene["goal"], obstacles)
    ax.set_title(
        f"{result.status}: {len(result.steps)} plans, clearance {result.min_clearance:.3g} m"
        + (f", re-solve median {timing['median_solve_ms']:.2f} ms" if timing else "")
    )
    ax.legend(loc="best", fontsize="small")
    _save(fig, path, plt, dpi=120)


def _frame_loop(ax, path_xy: np.ndarray, goal, obstacles) -> None:
    """Limits around the executed path, the goal and the obstacles where they start (moving ones may leave)."""
    frame = np.vstack([path_xy, np.asarray(goal)[None]] + [o.vertices for o in obstacles])
    low, high = frame.min(axis=0), frame.max(axis=0)
    pad = 0.1 * float((high - low).max()) + 0.5
    ax.set_xlim(low[0] - pad, high[0] + pad)
    ax.set_ylim(low[1] - pad, high[1] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def _movable(ax, plt, shape):
    """An obstacle's artist and the function that redraws it displaced by a shift (returns the artist)."""
    v = shape.vertices
    if shape.core == "point":
        patch = ax.add_patch(plt.Circle(v[0], shape.inflation, color="0.35"))

        def move(shift):
            patch.center = tuple(v[0] + shift)
            return patch
    elif shape.core == "segment":
        (line,) = ax.plot(*v.T, color="0.35", linewidth=72 * shape.inflation, solid_capstyle="round")

        def move(shift):
            line.set_data(*(v + shift).T)
            return line
    else:
        patch = ax.add_patch(plt.Polygon(v, color="0.35"))

        def move(shift):
            patch.set_xy(v + shift)
            return patch

    return move


def check_animation_path(path: str | Path, key: str = "--animate") -> None:
    """Before the loop runs: a .gif path that can be written, and matplotlib's Pillow writer."""
    plt = _pyplot()
    plt.close("all")
    from matplotlib import animation

    if Path(path).suffix.lower() != ".gif" and not is_special(Path(path)):
        raise ConfigError(key, f"{path} is not a .gif", accepted="a path ending in .gif")
    if not animation.writers.is_available("pillow"):
        raise ConfigError(key, "matplotlib's Pillow writer is not available", accepted="pip install pillow")
    check_output_path(path, key)


def animate_mpc(result, path: Path, fps: int = 10) -> None:
    """One frame per plan: the executed path so far, the robot, every obstacle where it is then, the plan followed."""
    plt = _pyplot()
    from matplotlib import animation

    from .pipeline import build_robot

    robot = build_robot(result.config)
    layout = robot.primitive_layout()
    obstacles, motions = scene_obstacles(result.scene)
    states = np.asarray(result.states)
    posed = robot.posed_vertices(states)
    path_xy = _reference_path(robot, states, posed)
    fig, ax = plt.subplots(figsize=(7, 5))
    _frame_loop(ax, path_xy, result.scene["goal"], obstacles)
    ax.plot(*np.asarray(result.scene["goal"]), "*", color="tab:orange", markersize=12, label="goal")
    movers = [_movable(ax, plt, shape) for shape in obstacles]  # each: shift -> the obstacle redrawn there
    round_body = layout.cores[0] in ("point", "segment")  # a disc (the holonomic robot), else its polygon

    def body(i: int) -> np.ndarray:
        return posed[i, 0][layout.mask[0]]

    if round_body:
        footprint = ax.add_patch(plt.Circle(body(0)[0], float(layout.inflation[0]), fill=False, color="tab:blue"))
    else:  # a footprint that turns: its polygon, posed at each step
        footprint = ax.add_patch(plt.Polygon(body(0), fill=False, color="tab:blue"))
    (executed,) = ax.plot([], [], "-", color="tab:blue", linewidth=1.2, label="executed")
    (planned,) = ax.plot([], [], "--", color="tab:green", linewidth=1, label="plan followed")
    title = ax.set_title("")
    ax.legend(loc="upper right", fontsize="small")

    def draw(i: int):
        step = result.steps[i]
        t = step["time"]
        artists = [
            move(motion.displacement(t)[0] if motion else 0.0) for move, motion in zip(movers, motions, strict=True)
        ]
        if round_body:
            footprint.center = tuple(body(i)[0])
        else:
            footprint.set_xy(body(i))
        executed.set_data(path_xy[: i + 1, 0], path_xy[: i + 1, 1])
        plan = np.asarray(step.get("plan") or [states[i]])
        plan_xy = _reference_path(robot, plan, robot.posed_vertices(plan))
        planned.set_data(plan_xy[:, 0], plan_xy[:, 1])
        title.set_text(f"t = {t:.1f} s, plan {i}: {step['status']}, {1e3 * step['solve_time_s']:.2f} ms")
        return [*artists, footprint, executed, planned, title]

    movie = animation.FuncAnimation(fig, draw, frames=len(result.steps), blit=False)
    movie.save(str(path), writer=animation.PillowWriter(fps=fps))
    plt.close(fig)


def _mark_inter_sample_collision(ax, result: Result) -> None:
    """Where, and by how much, the trajectory penetrates an obstacle between two samples (the refined check)."""
    worst = (result.certificate or {}).get("worst_pair_continuous", {})
    if not result.inter_sample_collision or "position" not in worst:
        return
    k = worst["interval"]
    ax.plot(
        *np.asarray(worst["position"])[:, None],  # one point, each coordinate as an array (2D and 3D axes)
        "X",
        color="crimson",
        markersize=11,
        linestyle="none",
        label=f"penetration {-worst['distance']:.3g} m between samples {k} and {k + 1}",
    )


def _reference_path(robot, states: np.ndarray, posed: np.ndarray) -> np.ndarray:
    """The point start and goal refer to along the states (one row each): the robot's ``tool_point`` (the
    unicycle's reference point), else its first primitive's first vertex (holonomic2d: its position)."""
    tool = [robot.tool_point(state) for state in states]
    if any(p is None for p in tool):
        return posed[:, 0, 0, :]
    return np.asarray(tool, dtype=float)[:, :2]


def _save(fig, path: Path, plt, dpi: int) -> None:
    path = Path(path)
    if not is_special(path):
        path.parent.mkdir(parents=True, exist_ok=True)
    # a device (/dev/null) has no extension to name the format
    fmt = path.suffix.lstrip(".").lower() or "png"
    fig.savefig(path, dpi=dpi, format=fmt, bbox_inches="tight", pad_inches=0.05)  # no wide white margins
    plt.close(fig)
