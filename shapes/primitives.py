"""Padded arrays of primitives: the batched form every kernel works on."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .shapes import Shape


@dataclass(frozen=True)
class Primitives:
    """``n`` primitives with at most ``v`` vertices each, in ``d`` dimensions.

    ``vertices`` is ``(..., n, v, d)`` (leading axes for samples); rows past a
    primitive's own vertex count repeat its last vertex, so max/min reductions
    and edge loops need no mask, while ``mask`` (n, v) marks the real ones for
    the classifiers.
    """

    vertices: np.ndarray
    mask: np.ndarray
    inflation: np.ndarray
    cores: tuple[str, ...]

    @property
    def n(self) -> int:
        return len(self.cores)

    @property
    def dim(self) -> int:
        return int(self.vertices.shape[-1])

    @staticmethod
    def from_shapes(shapes: Sequence[Shape]) -> Primitives:
        if not shapes:
            return Primitives(np.zeros((0, 1, 2)), np.zeros((0, 1), bool), np.zeros(0), ())
        dims = {s.dim for s in shapes}
        if len(dims) != 1:
            raise ValueError(f"primitives of mixed dimensions {sorted(dims)}")
        vmax = max(len(s.vertices) for s in shapes)
        d = dims.pop()
        vertices = np.empty((len(shapes), vmax, d))
        mask = np.zeros((len(shapes), vmax), dtype=bool)
        for i, s in enumerate(shapes):
            k = len(s.vertices)
            vertices[i, :k] = s.vertices
            vertices[i, k:] = s.vertices[-1]
            mask[i, :k] = True
        return Primitives(
            vertices, mask, np.array([s.inflation for s in shapes], dtype=float), tuple(s.core for s in shapes)
        )

    def with_vertices(self, vertices: np.ndarray) -> Primitives:
        """Same layout, new (posed) vertices, e.g. ``(K, n, v, d)`` along a trajectory."""
        return Primitives(vertices, self.mask, self.inflation, self.cores)

    def take(self, rows) -> Primitives:
        """The primitives at these indices (a list or an index array; repeats allowed), in that order."""
        rows = np.asarray(rows, dtype=int)
        cores = self.cores
        picked = (cores[0],) * len(rows) if len(set(cores)) == 1 else tuple(cores[i] for i in rows.tolist())
        return Primitives(self.vertices[rows], self.mask[rows], self.inflation[rows], picked)

    def pad_to(self, vmax: int) -> Primitives:
        v = self.vertices.shape[-2]
        if v >= vmax:
            return self
        extra = np.repeat(self.vertices[..., -1:, :], vmax - v, axis=-2)
        mask = np.concatenate([self.mask, np.zeros(self.mask.shape[:-1] + (vmax - v,), bool)], axis=-1)
        return Primitives(np.concatenate([self.vertices, extra], axis=-2), mask, self.inflation, self.cores)

    def flatten_sets(self) -> Primitives:
        """``S`` sets of these ``n`` primitives (vertices ``(S, n, v, d)``, mask ``(n, v)`` or ``(S, n, v)``) as one
        set of ``S * n``, set-major: primitive ``l`` of set ``k`` becomes ``k * n + l``.

        Obstacles that move are one such set per slot or time; as one static
        set every kernel takes them unchanged.
        """
        S, n, v, d = self.vertices.shape
        return Primitives(
            self.vertices.reshape(S * n, v, d),
            np.broadcast_to(self.mask, (S, n, v)).reshape(S * n, v),
            np.tile(self.inflation, S),
            tuple(self.cores) * S,
        )
