"""Neighbour lists with a skin (Verlet lists): the pairs that can be near, without a pass over every pair.

A map of thousands of obstacles makes every update bound every pair (slots x
robot primitives x obstacles: 1.2 million at m = 10⁴, N = 120) to find the few
within the filters' reach.  A full pass instead lists the pairs whose bound is
within ``reach + skin``, and remembers the robot vertices it saw.  Every point
of a slot's hull is a convex combination of its vertices, so when no vertex
has moved farther than ``skin`` since the pass, no point has either: a pair's
distance (and its unchanged plane's slack, ``w`` being a unit normal) has
fallen by at most the largest displacement δ, and an unlisted pair is still
beyond ``reach + skin − δ ≥ reach``.  Only the listed pairs are looked at
again, until some vertex moves beyond the skin and a full pass lists afresh.
"""

from __future__ import annotations

import numpy as np


class NeighbourList:
    """The pairs (slot, primitive, obstacle) of one full pass whose value was within ``reach + skin``."""

    def __init__(self, mask: np.ndarray, reach: float, skin: float):
        self.mask = mask  # (Nr, v): the real vertices of each primitive's slot vertex set
        self.reach = reach
        self.skin = skin
        self.at: np.ndarray | None = None  # the robot vertices (slots, Nr, v, d) of the last full pass
        self.pairs: tuple = ()
        self.values = np.zeros(0)

    def moved(self, vertices: np.ndarray) -> np.ndarray | None:
        """Each (slot, primitive)'s largest vertex displacement since the pass, or None where a full pass is due
        (none yet, or some vertex beyond the skin)."""
        if self.at is None:
            return None
        step = vertices - self.at
        moved = np.sqrt(np.where(self.mask, (step * step).sum(axis=-1), 0.0).max(axis=-1))
        return None if moved.max() >= self.skin else moved  # strictly within: unlisted pairs stay beyond reach

    def refresh(self, vertices: np.ndarray, values: np.ndarray) -> None:
        """A full pass: ``values`` (slots, Nr, No) of every pair at these vertices."""
        self.at = vertices.copy()
        self.pairs = np.nonzero(values <= self.reach + self.skin)
        self.values = values[self.pairs]

    def beyond(self, moved: np.ndarray, shape: tuple) -> np.ndarray:
        """A bound for every pair, valid for the unlisted ones: ``reach + skin − δ`` (above ``reach``)."""
        out = np.empty(shape)
        out[...] = (self.reach + self.skin - moved)[:, :, None]
        return out
