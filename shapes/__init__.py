"""Convex primitives (circles, spheres, capsules, boxes, polygons, polytopes) and exact distances."""

from .errors import GeometryError
from .primitives import Primitives
from .shapes import (
    Box,
    Capsule,
    Circle,
    Polygon,
    Polytope,
    Shape,
    Sphere,
    box_frame,
    rotation_matrix,
    shape_from_config,
)

__all__ = [
    "Box",
    "Capsule",
    "Circle",
    "GeometryError",
    "Polygon",
    "Polytope",
    "Primitives",
    "Shape",
    "Sphere",
    "box_frame",
    "rotation_matrix",
    "shape_from_config",
]
