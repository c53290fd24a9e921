"""Small vectorised kernels shared by the distance and closest-point modules (no sephyr imports).

The short-axis reductions loop over a last axis of 2-8 entries, where numpy's
own reductions cost ~42 ns per row, ten times the elementwise ufunc, unless
the rows are so few that one call of numpy's beats a loop of calls.
"""

from __future__ import annotations

import numpy as np


def _few_rows(x: np.ndarray) -> bool:
    """Whether numpy's own reduction over the last axis is the cheaper: it costs ~1.4 µs and ~42 ns a row, the loop
    ~0.7 µs a column (measured on this project's machine), so below 16 (k − 3) rows of k entries.  Either gives
    the same values: a minimum, maximum or ``or`` does not depend on the order of its operands."""
    k = x.shape[-1]
    return x.size < 16 * (k - 3) * k


def _amax(x: np.ndarray) -> np.ndarray:
    if _few_rows(x):
        return x.max(axis=-1)
    out = x[..., 0]
    for i in range(1, x.shape[-1]):
        out = np.maximum(out, x[..., i])
    return out


def _amin(x: np.ndarray) -> np.ndarray:
    if _few_rows(x):
        return x.min(axis=-1)
    out = x[..., 0]
    for i in range(1, x.shape[-1]):
        out = np.minimum(out, x[..., i])
    return out


def _any(x: np.ndarray) -> np.ndarray:
    if _few_rows(x):
        return x.any(axis=-1)
    out = x[..., 0]
    for i in range(1, x.shape[-1]):
        out = out | x[..., i]
    return out


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = a[..., 0] * b[..., 0]
    for i in range(1, a.shape[-1]):
        out = out + a[..., i] * b[..., i]
    return out


def _excess(p: np.ndarray, h: np.ndarray) -> np.ndarray:
    ex = np.maximum(np.abs(p) - h, 0.0)
    return np.sqrt(np.einsum("...d,...d->...", ex, ex))


def segment_box_local_closest(q0: np.ndarray, d: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(t, distance) of the point q0 + t d, t in [0, 1], closest to the box [-h, h] (local frame).

    The squared distance is convex and piecewise quadratic in t between the
    breakpoints where a coordinate crosses a face: its minimum is a
    breakpoint, an end point, or a stationary point of one piece.
    """
    moving = np.abs(d) > 1e-15
    safe = np.where(moving, d, 1.0)
    bps = np.concatenate([(h - q0) / safe, (-h - q0) / safe], axis=-1)
    bps = np.where(np.concatenate([moving, moving], axis=-1), bps, 0.0)
    ts = np.sort(
        np.clip(np.concatenate([np.zeros(q0.shape[:-1] + (1,)), np.ones(q0.shape[:-1] + (1,)), bps], axis=-1), 0, 1),
        axis=-1,
    )
    lo, hi = ts[..., :-1], ts[..., 1:]
    mid = 0.5 * (lo + hi)
    pm = q0[..., None, :] + mid[..., None] * d[..., None, :]
    active = np.abs(pm) > h[..., None, :]
    sgn = np.sign(pm)
    off = q0[..., None, :] - sgn * h[..., None, :]
    dd = np.where(active, d[..., None, :], 0.0)
    num = -np.einsum("...kd,...kd->...k", dd, off)
    den = np.einsum("...kd,...kd->...k", dd, dd)
    tstar = np.clip(np.where(den > 0, num / np.where(den > 0, den, 1.0), mid), lo, hi)
    cand = np.concatenate([ts, tstar], axis=-1)
    pts = q0[..., None, :] + cand[..., None] * d[..., None, :]
    excess = _excess(pts, h[..., None, :])
    best = excess.argmin(axis=-1)[..., None]
    return np.take_along_axis(cand, best, axis=-1)[..., 0], np.take_along_axis(excess, best, axis=-1)[..., 0]
