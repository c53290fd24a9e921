"""Figures of a result (matplotlib, imported only when asked for)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import SephyrError
from .result import Result


def plot_result(result: Result, path: Path) -> None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise SephyrError("--plot needs matplotlib: pip install 'sephyr[plot]'") from None
    from sephyr.shapes import shape_from_config

    obstacles = [shape_from_config(t, f"scene.obstacles[{i}]") for i, t in enumerate(result.scene["obstacles"])]
    if obstacles and obstacles[0].dim == 3:
        raise SephyrError("3D figures arrive with the manipulator robots; this result is 3D")
    traj = np.asarray(result.trajectory)[:, :2]
    radius = float(result.config["robot"].get("radius", 0.0))
    fig, ax = plt.subplots(figsize=(6, 6))
    for shape in obstacles:
        if shape.core == "point":
            ax.add_patch(plt.Circle(shape.vertices[0], shape.inflation, color="0.35"))
        elif shape.core == "segment":
            ax.plot(*shape.vertices.T, color="0.35", linewidth=2 * 72 * shape.inflation / 2, solid_capstyle="round")
        else:
            ax.add_patch(plt.Polygon(shape.vertices, color="0.35"))
    for p in traj:
        ax.add_patch(plt.Circle(p, radius, fill=False, color="tab:blue", alpha=0.35))
    ax.plot(*traj.T, "-o", color="tab:blue", markersize=2, label="trajectory")
    span = np.ptp(np.vstack([traj] + [o.vertices for o in obstacles]), axis=0).max() if obstacles else 1.0
    for plane in result.active_hyperplanes:
        w, b = np.asarray(plane["normal"]), plane["offset"]
        centre = traj[plane["sample"]]
        foot = centre - (w @ centre + b) * w  # the robot's projection onto the plane w·p + b = 0
        tangent = np.array([-w[1], w[0]]) * 0.08 * span
        ax.plot(*np.stack([foot - tangent, foot + tangent]).T, color="tab:red", linewidth=0.8, alpha=0.7)
    ax.plot(*traj[0], "s", color="tab:green", label="start")
    ax.plot(*traj[-1], "*", color="tab:orange", markersize=12, label="goal")
    ax.set_aspect("equal")
    ax.set_title(f"{'success' if result.success else 'failed'}: {result.iterations} iterations, clearance {result.min_clearance:.3g} m")
    ax.legend(loc="best")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
