"""Convex primitives given by their vertices and an inflation radius.

Every primitive is a *sphere-swept convex hull*: the convex hull of
``vertices`` grown by ``inflation``.  A circle/sphere is one vertex grown by its
radius, a capsule two vertices grown by its radius, a box or polytope its corners
with inflation 0.  The vertices are the classification data of the paper
(Section IV); the inflation is the ``D`` of the constraint ``w·p + w_b ≥ D``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .errors import GeometryError

MAX_COORDINATE = 1e6
"""Largest accepted coordinate, size or radius in metres. Beyond it geometry is
meaningless and the arithmetic of the kernels (and Coal's qhull, which crashed
on 1e308 in a fuzz test) degrades."""


def as_numbers(value) -> np.ndarray:
    """``value`` as a float array; ValueError for anything but numbers (numpy alone takes ``True`` as 1.0 and
    ``"1"`` as 1.0, so ``[true, false]`` would pass as a position)."""
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "iuf":
            raise ValueError(f"an array of {value.dtype}, not numbers")
    else:
        stack = [value]
        while stack:
            item = stack.pop()
            if isinstance(item, list | tuple):
                stack.extend(item)
            elif isinstance(item, bool | np.bool_ | str | bytes):
                raise ValueError(f"{item!r} is not a number")
    return np.asarray(value, dtype=float)


def _vector(value, dim: int | None, key: str, what: str) -> np.ndarray:
    try:
        arr = as_numbers(value)
    except (TypeError, ValueError):
        raise GeometryError(key, f"{what} must be numbers, got {value!r}", accepted="a list of numbers") from None
    if arr.ndim != 1 or (dim is not None and arr.shape[0] != dim) or arr.shape[0] not in (2, 3):
        want = f"{dim} numbers" if dim else "2 or 3 numbers"
        raise GeometryError(key, f"{what} has shape {arr.shape}, got {value!r}", accepted=want)
    if not np.isfinite(arr).all():
        raise GeometryError(key, f"{what} is not finite: {value!r}", accepted="finite numbers")
    _bounded(arr, key, what)
    return arr


def _bounded(arr: np.ndarray, key: str, what: str) -> None:
    if np.abs(arr).max(initial=0.0) > MAX_COORDINATE:
        raise GeometryError(
            key,
            f"{what} has a magnitude above {MAX_COORDINATE:g} m: {arr.tolist()}",
            accepted=f"coordinates and sizes within ±{MAX_COORDINATE:g} m",
        )


def _radius(value, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise GeometryError(key, f"got {value!r}", accepted="a finite number >= 0")
    if value < 0:
        raise GeometryError(key, f"negative radius {value!r}", accepted="a finite number >= 0")
    _bounded(np.array([value], float), key, "radius")
    return float(value)


def rotation_matrix(rotation, dim: int, key: str = "rotation") -> np.ndarray:
    """2D: angle in degrees.  3D: [roll, pitch, yaw] in degrees (XYZ fixed axes) or a 3x3 matrix."""
    if rotation is None:
        return np.eye(dim)
    if dim == 2:
        if isinstance(rotation, bool) or not isinstance(rotation, (int, float)) or not math.isfinite(rotation):
            raise GeometryError(key, f"got {rotation!r}", accepted="an angle in degrees (2D)")
        a = math.radians(rotation)
        return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    arr = np.asarray(rotation, dtype=float) if _is_numeric(rotation) else None
    if arr is not None and arr.shape == (3,) and np.all(np.isfinite(arr)):
        r, p, y = np.radians(arr)
        rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
        ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
        rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
        return rz @ ry @ rx
    if arr is not None and arr.shape == (3, 3) and np.all(np.isfinite(arr)):
        if np.allclose(arr @ arr.T, np.eye(3), atol=1e-9) and np.linalg.det(arr) > 0:
            return arr
        raise GeometryError(key, "3x3 matrix is not a rotation", accepted="an orthonormal matrix with det +1")
    raise GeometryError(
        key, f"got {rotation!r}", accepted="[roll, pitch, yaw] in degrees or a 3x3 rotation matrix (3D)"
    )


def _is_numeric(value) -> bool:
    try:
        np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    return True


@dataclass(frozen=True)
class Shape:
    """A convex primitive: ``hull(vertices) ⊕ ball(inflation)``."""

    vertices: np.ndarray  # (n, d)
    inflation: float
    kind: ClassVar[str] = "shape"
    core: ClassVar[str] = "polytope"  # point | segment | polygon | box | polytope

    @property
    def dim(self) -> int:
        return int(self.vertices.shape[1])

    def transformed(self, rotation: np.ndarray, translation) -> Shape:
        """The same shape moved by ``p -> R p + t``."""
        R = np.asarray(rotation, dtype=float)
        t = np.asarray(translation, dtype=float)
        moved = self.vertices @ R.T + t
        if not np.all(np.isfinite(moved)):
            raise GeometryError(self.kind, f"moved to non-finite vertices by {t.tolist()}", accepted="finite motions")
        _bounded(moved, self.kind, "the moved vertices")
        return _rebuild(self, moved)

    def to_config(self) -> dict:
        raise NotImplementedError


def _rebuild(shape: Shape, vertices: np.ndarray) -> Shape:
    new = object.__new__(type(shape))
    object.__setattr__(new, "vertices", vertices)
    object.__setattr__(new, "inflation", shape.inflation)
    for name in getattr(shape, "__dataclass_fields__", {}):
        if name not in ("vertices", "inflation"):
            object.__setattr__(new, name, getattr(shape, name))
    return new


class Circle(Shape):
    kind = "circle"
    core = "point"

    def __init__(self, center, radius, *, key: str = "circle"):
        c = _vector(center, 2, f"{key}.center", "center")
        object.__setattr__(self, "vertices", c[None, :])
        object.__setattr__(self, "inflation", _radius(radius, f"{key}.radius"))

    @property
    def center(self) -> np.ndarray:
        return self.vertices[0]

    def to_config(self) -> dict:
        return {"shape": "circle", "center": self.center.tolist(), "radius": self.inflation}


class Sphere(Circle):
    kind = "sphere"

    def __init__(self, center, radius, *, key: str = "sphere"):
        c = _vector(center, 3, f"{key}.center", "center")
        object.__setattr__(self, "vertices", c[None, :])
        object.__setattr__(self, "inflation", _radius(radius, f"{key}.radius"))

    def to_config(self) -> dict:
        return {"shape": "sphere", "center": self.center.tolist(), "radius": self.inflation}


class Capsule(Shape):
    kind = "capsule"
    core = "segment"

    def __init__(self, a, b, radius, *, key: str = "capsule"):
        pa = _vector(a, None, f"{key}.a", "end point a")
        pb = _vector(b, pa.shape[0], f"{key}.b", "end point b")
        object.__setattr__(self, "vertices", np.stack([pa, pb]))
        object.__setattr__(self, "inflation", _radius(radius, f"{key}.radius"))

    def to_config(self) -> dict:
        return {
            "shape": "capsule",
            "a": self.vertices[0].tolist(),
            "b": self.vertices[1].tolist(),
            "radius": self.inflation,
        }


class Box(Shape):
    """Axis-aligned box of ``size`` around ``center``, optionally rotated.

    Corner ``i`` has coordinate ``j`` at ``+size/2`` when bit ``j`` of ``i`` is
    set; distance kernels rely on this order to recover the box frame.
    In 2D the corners are reordered counter-clockwise.
    """

    kind = "box"
    core = "box"

    def __init__(self, center, size, rotation=None, *, key: str = "box"):
        c = _vector(center, None, f"{key}.center", "center")
        s = _vector(size, c.shape[0], f"{key}.size", "size")
        if (s <= 0).any():
            raise GeometryError(
                f"{key}.size",
                f"got {size!r}, a box needs every side > 0",
                accepted="positive side lengths (use a circle of radius 0 for a point)",
            )
        R = rotation_matrix(rotation, c.shape[0], f"{key}.rotation")
        d = c.shape[0]
        corners = (CORNER_SIGNS[d] * (s / 2)) @ R.T + c
        edges = corners[[1, 3]] - corners[0] if d == 2 else corners[[1, 2, 4]] - corners[0]
        if ((edges * edges).sum(axis=1) == 0).any():  # e.g. a side of 3e-71 m at x = 5 m: the corners coincide
            raise GeometryError(
                f"{key}.size",
                f"got {size!r}: a side this small vanishes at center {c.tolist()} (floating-point resolution)",
                accepted="sides larger than about 1e-15 times the coordinates",
            )
        object.__setattr__(self, "vertices", corners)
        object.__setattr__(self, "inflation", 0.0)

    @property
    def center(self) -> np.ndarray:
        return self.vertices.mean(axis=0)

    def to_config(self) -> dict:
        center, axes, half = box_frame(self.vertices)
        R = axes.T  # columns are the box axes
        rotation = math.degrees(math.atan2(R[1, 0], R[0, 0])) if self.dim == 2 else R.tolist()
        return {"shape": "box", "center": center.tolist(), "size": (2 * half).tolist(), "rotation": rotation}


def _corner_signs(d: int, order: list[int]) -> np.ndarray:
    """Corner i has coordinate j at +1 when bit j of i is set, the corners in ``order``; read-only: every box
    shares it."""
    signs = np.array([[1.0 if (i >> j) & 1 else -1.0 for j in range(d)] for i in range(2**d)])[order]
    signs.flags.writeable = False
    return signs


#: a box's corners about its centre in half sides, per dimension, in 2D counter-clockwise (built once: Box() is
#: called once per obstacle of a map of 10 000)
CORNER_SIGNS = {2: _corner_signs(2, [0, 1, 3, 2]), 3: _corner_signs(3, list(range(8)))}


def box_frame(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(center, axes as rows, half extents) of box corners produced by :class:`Box`."""
    v = np.asarray(vertices)
    d = v.shape[-1]
    center = v.mean(axis=-2)
    if d == 2:
        e = np.stack([v[..., 1, :] - v[..., 0, :], v[..., 3, :] - v[..., 0, :]], axis=-2)
    else:
        e = np.stack([v[..., 1 << j, :] - v[..., 0, :] for j in range(d)], axis=-2)
    length = np.linalg.norm(e, axis=-1)
    # a vertex set that is not a box (callers test sets of eight, e.g. a sphere padded to eight) may have a
    # zero edge here: its axis is left zero (no box), not NaN with a RuntimeWarning
    axes = np.divide(e, length[..., None], out=np.zeros_like(e, dtype=float), where=length[..., None] > 0)
    return center, axes, length / 2


class Polygon(Shape):
    """Convex polygon from its vertices (any order); rejects non-convex or degenerate input."""

    kind = "polygon"
    core = "polygon"

    def __init__(self, vertices, *, key: str = "polygon", inflation: float = 0.0):
        pts = _points(vertices, 2, f"{key}.vertices")
        if len(pts) < 3:
            raise GeometryError(
                f"{key}.vertices", f"got {len(pts)} vertices", accepted="at least 3 vertices of a convex polygon"
            )
        hull = _convex_hull_2d(pts)
        area = (
            0.5 * abs(_cross2(hull[1:] - hull[0], np.roll(hull, -1, axis=0)[1:] - hull[0]).sum())
            if len(hull) >= 3
            else 0.0
        )
        scale = max(np.ptp(pts, axis=0).max(), 1e-300)
        if len(hull) < 3 or area <= 1e-12 * scale * scale:
            raise GeometryError(
                f"{key}.vertices",
                "the vertices are collinear or coincide (zero area)",
                accepted="vertices spanning a polygon of positive area",
            )
        on_hull = {tuple(p) for p in hull}
        seen: dict[tuple, int] = {}
        for i, p in enumerate(pts):
            if tuple(p) in seen:
                raise GeometryError(
                    f"{key}.vertices[{i}]",
                    f"{p.tolist()} repeats vertex {seen[tuple(p)]}",
                    accepted="the corners of a convex polygon, each once",
                )
            seen[tuple(p)] = i
            if tuple(p) not in on_hull:
                raise GeometryError(
                    f"{key}.vertices[{i}]",
                    f"{p.tolist()} is not a corner of the convex hull (non-convex polygon, or a duplicate or "
                    "collinear vertex)",
                    accepted="the corners of a convex polygon, each once",
                )
        object.__setattr__(self, "vertices", hull)
        object.__setattr__(self, "inflation", _radius(inflation, f"{key}.inflation"))

    def to_config(self) -> dict:
        return _with_inflation({"shape": "polygon", "vertices": self.vertices.tolist()}, self.inflation)


class Polytope(Shape):
    """Convex polytope (3D) from its vertices, grown by ``inflation``; rejects interior points and flat sets."""

    kind = "polytope"
    core = "polytope"

    def __init__(self, vertices, *, key: str = "polytope", inflation: float = 0.0):
        from scipy.spatial import ConvexHull, QhullError

        pts = _points(vertices, 3, f"{key}.vertices")
        if len(pts) < 4:
            raise GeometryError(
                f"{key}.vertices", f"got {len(pts)} vertices", accepted="at least 4 vertices of a convex polytope"
            )
        try:
            hull = ConvexHull(pts)
        except QhullError:
            raise GeometryError(
                f"{key}.vertices",
                "the vertices are coplanar or coincide (zero volume)",
                accepted="vertices spanning a polytope of positive volume",
            ) from None
        missing = sorted(set(range(len(pts))) - set(hull.vertices.tolist()))
        if missing:
            i = missing[0]
            raise GeometryError(
                f"{key}.vertices[{i}]",
                f"{pts[i].tolist()} is not a vertex of the convex hull (non-convex input, or a duplicate or interior "
                "point)",
                accepted="the vertices of a convex polytope, each once",
            )
        object.__setattr__(self, "vertices", pts)
        object.__setattr__(self, "inflation", _radius(inflation, f"{key}.inflation"))

    def to_config(self) -> dict:
        return _with_inflation({"shape": "polytope", "vertices": self.vertices.tolist()}, self.inflation)


def _with_inflation(table: dict, inflation: float) -> dict:
    return {**table, "inflation": inflation} if inflation > 0 else table


def _points(value, dim: int, key: str) -> np.ndarray:
    try:
        pts = as_numbers(value)
    except (TypeError, ValueError):
        raise GeometryError(key, f"got {value!r}", accepted=f"a list of [{', '.join('xyz'[:dim])}] points") from None
    if pts.ndim != 2 or pts.shape[1] != dim:
        raise GeometryError(
            key, f"got an array of shape {pts.shape}", accepted=f"a list of points with {dim} coordinates"
        )
    if not np.all(np.isfinite(pts)):
        raise GeometryError(key, "contains NaN or infinite coordinates", accepted="finite numbers")
    _bounded(pts, key, "vertices")
    return pts


def _cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _convex_hull_2d(pts: np.ndarray) -> np.ndarray:
    """Andrew's monotone chain; strictly convex corners, counter-clockwise."""
    order = np.lexsort((pts[:, 1], pts[:, 0]))
    p = [tuple(x) for x in pts[order]]
    unique = []
    for q in p:
        if not unique or unique[-1] != q:
            unique.append(q)
    if len(unique) < 3:
        return np.array(unique)
    tol = 1e-12 * max(np.ptp(pts, axis=0).max(), 1e-300) ** 2

    def half(points):
        chain: list[tuple] = []
        for q in points:
            while len(chain) >= 2 and _cross2(np.subtract(chain[-1], chain[-2]), np.subtract(q, chain[-2])) <= tol:
                chain.pop()
            chain.append(q)
        return chain

    lower = half(unique)
    upper = half(unique[::-1])
    return np.array(lower[:-1] + upper[:-1])


_SHAPES = {
    "circle": ("center", "radius"),
    "sphere": ("center", "radius"),
    "capsule": ("a", "b", "radius"),
    "box": ("center", "size", "rotation"),
    "polygon": ("vertices", "inflation"),
    "polytope": ("vertices", "inflation"),
}


def shape_from_config(table, key: str) -> Shape:
    """Build a shape from a TOML table such as ``{shape = "box", center = [..], size = [..]}``."""
    if not isinstance(table, dict):
        raise GeometryError(key, f"got {table!r}", accepted="a table with a 'shape' key")
    kind = table.get("shape")
    if not isinstance(kind, str) or kind not in _SHAPES:
        raise GeometryError(f"{key}.shape", f"got {kind!r}", accepted=", ".join(repr(k) for k in _SHAPES))
    allowed = set(_SHAPES[kind]) | {"shape"}
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise GeometryError(f"{key}.{unknown[0]}", f"unknown key for a {kind}", accepted=", ".join(sorted(allowed)))
    optional = {"rotation", "inflation"}
    for field in _SHAPES[kind]:
        if field not in table and field not in optional:
            raise GeometryError(f"{key}.{field}", f"missing for a {kind}", accepted=f"keys {', '.join(_SHAPES[kind])}")
    if kind == "circle":
        return Circle(table["center"], table["radius"], key=key)
    if kind == "sphere":
        return Sphere(table["center"], table["radius"], key=key)
    if kind == "capsule":
        return Capsule(table["a"], table["b"], table["radius"], key=key)
    if kind == "box":
        return Box(table["center"], table["size"], table.get("rotation"), key=key)
    if kind == "polygon":
        return Polygon(table["vertices"], key=key, inflation=table.get("inflation", 0.0))
    return Polytope(table["vertices"], key=key, inflation=table.get("inflation", 0.0))
