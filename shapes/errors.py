"""The one error of the geometry layer, independent of the rest of sephyr."""

from __future__ import annotations


class GeometryError(ValueError):
    """A shape that cannot be used: non-convex, degenerate, NaN, negative radius, too large.

    ``key`` names the offending field (e.g. ``obstacles[2].radius``), ``problem``
    says what is wrong and ``accepted`` what would be right, so that callers
    that read shapes from a file can point at the entry.
    """

    def __init__(self, key: str, problem: str, *, accepted: str | None = None):
        self.key = key
        self.problem = problem
        self.accepted = accepted
        message = f"{key}: {problem}"
        if accepted:
            message += f"; accepted: {accepted}"
        super().__init__(message)
