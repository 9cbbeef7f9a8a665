"""Geometric primitives that object models are built from.

A `Part` is one SAPIEN visual primitive (box, cylinder, sphere, capsule) with a local pose and a
colour. SAPIEN's cylinders and capsules lie along their local x axis, and so do ours. Every part can
also list points whose convex hull is (or tightly encloses) its surface: the scene generator uses
them, with plain numpy, for footprints, heights and the silhouettes seen from a camera.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

KINDS = ("box", "cylinder", "sphere", "capsule")
_RING = 24  # points per circle; the hull of a 24-gon is within 1% of the circle


def quat_axis_angle(axis, angle: float) -> tuple[float, float, float, float]:
    """Quaternion (w, x, y, z), SAPIEN's order, for a rotation of `angle` radians about `axis`."""
    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis)
    s = np.sin(angle / 2.0)
    return (float(np.cos(angle / 2.0)), *(float(v) for v in axis * s))


def quat_mul(a, b) -> tuple[float, float, float, float]:
    """Hamilton product a * b (apply b first, then a)."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return (
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
    )


def quat_matrix(q) -> np.ndarray:
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


IDENTITY = (1.0, 0.0, 0.0, 0.0)
UPRIGHT = quat_axis_angle((0, 1, 0), -np.pi / 2)  # turns the local x axis to +z


def _ring(radius: float, x: float) -> np.ndarray:
    a = np.linspace(0, 2 * np.pi, _RING, endpoint=False)
    # Circumscribe the polygon so that its hull encloses the true circle.
    r = radius / np.cos(np.pi / _RING)
    return np.stack([np.full_like(a, x), r * np.cos(a), r * np.sin(a)], axis=1)


def _sphere_points(radius: float) -> np.ndarray:
    # Latitude rings plus the poles; inflated like the rings above.
    pts = [np.array([[0, 0, radius], [0, 0, -radius]])]
    for lat in np.linspace(-np.pi / 2, np.pi / 2, 9)[1:-1]:
        ring = _ring(radius * np.cos(lat) / np.cos(np.pi / 16), 0.0)[:, [1, 2, 0]]
        ring[:, 2] = radius * np.sin(lat)
        pts.append(ring)
    return np.concatenate(pts)


@dataclass(frozen=True)
class Part:
    """One primitive. `dims`: box (hx, hy, hz) half sizes; cylinder and capsule (radius, half_length)
    along local x; sphere (radius,). `pos` in metres and `quat` (w, x, y, z) in the object frame,
    whose origin is the centre of the footprint on the table and whose z axis points up."""

    kind: str
    dims: tuple[float, ...]
    color: tuple[float, float, float]
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat: tuple[float, float, float, float] = IDENTITY

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"unknown primitive kind {self.kind!r}; valid: {', '.join(KINDS)}")

    def local_points(self) -> np.ndarray:
        """Points in the part's own frame whose convex hull encloses the primitive."""
        if self.kind == "box":
            hx, hy, hz = self.dims
            return np.array([[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        if self.kind == "cylinder":
            r, hl = self.dims
            return np.concatenate([_ring(r, -hl), _ring(r, hl)])
        if self.kind == "sphere":
            return _sphere_points(self.dims[0])
        r, hl = self.dims  # capsule: two hemispheres joined by a cylinder
        ball = _sphere_points(r)
        return np.concatenate([ball - [hl, 0, 0], ball + [hl, 0, 0]])

    def points(self) -> np.ndarray:
        """Hull points in the object frame."""
        return self.local_points() @ quat_matrix(self.quat).T + np.asarray(self.pos)


# Small constructors, in the object frame with z = 0 on the table.
def box(w: float, d: float, h: float, color, at=(0.0, 0.0, None), quat=IDENTITY) -> Part:
    """Box of width w (x), depth d (y), height h; `at` is its centre, z defaulting to resting on the table."""
    x, y, z = at
    return Part("box", (w / 2, d / 2, h / 2), tuple(color), (x, y, h / 2 if z is None else z), quat)


def upright_cylinder(radius: float, height: float, color, at=(0.0, 0.0), bottom: float = 0.0) -> Part:
    return Part("cylinder", (radius, height / 2), tuple(color), (at[0], at[1], bottom + height / 2), UPRIGHT)


def lying_cylinder(radius: float, length: float, color, at=(0.0, 0.0, None), yaw: float = 0.0) -> Part:
    x, y, z = at
    return Part("cylinder", (radius, length / 2), tuple(color), (x, y, radius if z is None else z),
                quat_axis_angle((0, 0, 1), yaw))


def sphere(radius: float, color, at=(0.0, 0.0, None)) -> Part:
    x, y, z = at
    return Part("sphere", (radius,), tuple(color), (x, y, radius if z is None else z))


def capsule(radius: float, half_length: float, color, at, quat=IDENTITY) -> Part:
    return Part("capsule", (radius, half_length), tuple(color), tuple(at), quat)
