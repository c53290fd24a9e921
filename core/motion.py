"""Obstacles that move: a translation as a function of time.

An obstacle's shape is given where it is at time 0; its motion says how far
it has moved at time t (a displacement, no rotation):

* ``velocity = [vx, vy]`` — constant velocity: ``v t``;
* ``waypoints = [[t0, dx, dy], [t1, dx, dy], …]`` — piecewise linear
  between the listed displacements (times increasing), held before the
  first and after the last.

A translating convex shape over an interval ``[t_a, t_b]`` on which its
displacement is linear stays within the hull of its two end poses, which is
what swept hyperplanes separate (:mod:`sephyr.slots`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ConfigError
from .shapes.shapes import MAX_COORDINATE, as_numbers

MOTION_KEYS = ("velocity", "waypoints")


@dataclass(frozen=True)
class Motion:
    """``displacement(t)``: constant ``velocity``, or linear between ``waypoint_times`` and ``waypoint_offsets``."""

    velocity: np.ndarray | None = None  # (d,)
    waypoint_times: np.ndarray | None = None  # (W,)
    waypoint_offsets: np.ndarray | None = None  # (W, d)

    @property
    def dim(self) -> int:
        return int(self.velocity.shape[0] if self.velocity is not None else self.waypoint_offsets.shape[1])

    def displacement(self, times) -> np.ndarray:
        """(T, d) displacements at ``times`` (T,)."""
        t = np.atleast_1d(np.asarray(times, dtype=float))
        if self.velocity is not None:
            return t[:, None] * self.velocity[None, :]
        return np.stack([np.interp(t, self.waypoint_times, c) for c in self.waypoint_offsets.T], axis=1)

    def breakpoints(self) -> np.ndarray:
        """Times where the velocity changes (none for a constant velocity)."""
        return np.zeros(0) if self.waypoint_times is None else self.waypoint_times

    def to_config(self) -> dict:
        if self.velocity is not None:
            return {"velocity": self.velocity.tolist()}
        rows = np.column_stack([self.waypoint_times, self.waypoint_offsets])
        return {"waypoints": rows.tolist()}


def motion_from_config(table: dict, key: str, dim: int) -> Motion | None:
    """The motion keys of an obstacle table (None: it stands still); ConfigError naming the key otherwise."""
    given = [k for k in MOTION_KEYS if k in table]
    if not given:
        return None
    if len(given) == 2:
        raise ConfigError(f"{key}.waypoints", "given with velocity", accepted="either velocity or waypoints")
    if given == ["velocity"]:
        v = _numbers(table["velocity"], f"{key}.velocity")
        if v.shape != (dim,):
            raise ConfigError(f"{key}.velocity", f"got {v.tolist()}", accepted=f"{dim} numbers (m/s)")
        return Motion(velocity=v)
    rows = _numbers(table["waypoints"], f"{key}.waypoints")
    if rows.ndim != 2 or rows.shape[1] != dim + 1 or len(rows) < 1:
        raise ConfigError(
            f"{key}.waypoints",
            f"got an array of shape {list(rows.shape)}",
            accepted=f"rows [t, {', '.join('dx dy dz'.split()[:dim])}]: a time and a displacement",
        )
    times = rows[:, 0]
    if np.any(np.diff(times) <= 0):
        raise ConfigError(f"{key}.waypoints", f"times {times.tolist()}", accepted="strictly increasing times")
    return Motion(waypoint_times=times, waypoint_offsets=rows[:, 1:])


def _numbers(value, key: str) -> np.ndarray:
    try:
        arr = as_numbers(value)
    except (TypeError, ValueError):
        raise ConfigError(key, f"got {value!r}", accepted="numbers") from None
    if not np.all(np.isfinite(arr)) or np.abs(arr).max(initial=0.0) > MAX_COORDINATE:
        raise ConfigError(key, f"got {value!r}", accepted=f"finite numbers within ±{MAX_COORDINATE:g}")
    return arr
