"""Table, camera ring and the pinhole projection shared by the scene generator and the renderer.

All lengths in metres. The table frame has its origin at the centre of the table top, z up;
the world frame (renderer) is the same frame shifted up by TABLE_HEIGHT.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from roep.choices import FRAMINGS
from roep.objects import CATALOG
from roep.objects.primitives import quat_axis_angle, quat_matrix, quat_mul

TABLE_RADIUS = 0.50
TABLE_HEIGHT = 0.72
PLACEMENT_RADIUS = 0.42  # object centres are drawn in this disk (0.08 m margin)
RING_RADIUS = 1.00  # the robot circles the table on this ring, facing the centre
CAMERA_HEIGHT = 1.082  # above the floor: 0.362 m above the table top
NUM_VIEWS = 12
VIEW_STEP = 2 * np.pi / NUM_VIEWS  # 30 degrees; view k sits at angle k * VIEW_STEP, anticlockwise
# Not recorded by the authors. With these, the table top spans about 94% of the image width and the
# top of a 0.30 m bottle at the far edge stays inside the image (see tests/test_renderer.py).
CAMERA_FOVY = np.deg2rad(58.0)
CAMERA_PITCH = np.deg2rad(25.0)  # downwards
# How a frame of `resolution` px width is cut from the camera's view. square: the whole 58 degree
# view, resolution x resolution. table: the same width and horizontal view, only the rows of the
# square frame from TABLE_BAND[0] to TABLE_BAND[1] of its height: the table top spans 0.32-0.67 of
# the square frame's height and a 0.30 m object's top stays below 0.13 (tests/test_renderer.py), the
# rest is black sky, the table's pedestal and the floor. So at 0.6 of the pixels a table frame shows
# the objects as large as the square frame; at the same pixel count, 1.29 times as large.
TABLE_BAND = (0.10, 0.70)


def check_framing(framing) -> str:
    if framing not in FRAMINGS:
        raise ValueError(f"unknown framing {framing!r}; valid framings: {', '.join(FRAMINGS)}")
    return framing


def frame_shape(resolution: int, framing: str = "square") -> tuple[int, int]:
    """(height, width) in pixels of a frame `resolution` px wide."""
    if check_framing(framing) == "square":
        return resolution, resolution
    return int(round(resolution * (TABLE_BAND[1] - TABLE_BAND[0]))), resolution


def intrinsics(resolution: int, framing: str = "square") -> tuple[float, float, float]:
    """Focal length and principal point (cx, cy) in pixels: the same focal length in both framings
    (the width and the horizontal view are the same), the table frame's rows shifted up."""
    focal = (resolution / 2) / np.tan(CAMERA_FOVY / 2)
    shift = 0.0 if check_framing(framing) == "square" else TABLE_BAND[0] * resolution
    return focal, resolution / 2, resolution / 2 - shift


def check_view(view) -> int:
    if not isinstance(view, (int, np.integer)) or isinstance(view, bool) or not 0 <= view < NUM_VIEWS:
        raise ValueError(f"view must be an integer in 0..{NUM_VIEWS - 1}, got {view!r}")
    return int(view)


@lru_cache(maxsize=None)
def camera_pose(view: int) -> tuple[np.ndarray, np.ndarray]:
    """Camera position (table frame) and rotation whose columns are forward, left, up (SAPIEN's axes).
    Cached: the arrays are read-only."""
    angle = check_view(view) * VIEW_STEP
    position = np.array([RING_RADIUS * np.cos(angle), RING_RADIUS * np.sin(angle), CAMERA_HEIGHT - TABLE_HEIGHT])
    forward = np.array([-np.cos(angle) * np.cos(CAMERA_PITCH), -np.sin(angle) * np.cos(CAMERA_PITCH), -np.sin(CAMERA_PITCH)])
    left = np.array([np.sin(angle), -np.cos(angle), 0.0])
    up = np.cross(forward, left)
    rotation = np.stack([forward, left, up], axis=1)
    position.setflags(write=False)
    rotation.setflags(write=False)
    return position, rotation


def camera_quat(view: int, pitch: float = CAMERA_PITCH) -> tuple[float, float, float, float]:
    """SAPIEN quaternion (w, x, y, z) of the camera at `view`: yaw towards the centre, then `pitch` down
    (radians; a randomised appearance jitters it, roep.scenes.appearance)."""
    angle = check_view(view) * VIEW_STEP
    yaw = quat_axis_angle((0, 0, 1), angle + np.pi)
    pitch = quat_axis_angle((0, 1, 0), pitch)  # about the camera's left axis: nose down
    return quat_mul(yaw, pitch)


def project(points: np.ndarray, view: int, resolution: int, framing: str = "square") -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates (u right, v down, N x 2) and depth along the optical axis of table-frame points."""
    position, rot = camera_pose(view)
    cam = (np.asarray(points) - position) @ rot  # columns: forward, left, up
    depth = cam[:, 0]
    focal, cx, cy = intrinsics(resolution, framing)
    uv = np.stack([cx - focal * cam[:, 1] / depth, cy - focal * cam[:, 2] / depth], axis=1)
    return uv, depth


@lru_cache(maxsize=None)
def _part_points(name: str) -> tuple[np.ndarray, ...]:
    """Hull points of each part of `name` in the object's frame (fixed per object, so computed once)."""
    points = tuple(p.points() for p in CATALOG[name].parts)
    for array in points:
        array.setflags(write=False)
    return points


def placed_part_points(name: str, x: float, y: float, yaw: float) -> list[np.ndarray]:
    """Hull points of each part of object `name` placed at (x, y) with `yaw`, table frame."""
    rot = quat_matrix(quat_axis_angle((0, 0, 1), yaw))
    offset = np.array([x, y, 0.0])
    return [points @ rot.T + offset for points in _part_points(name)]


SAMPLE_GRID = 32  # a silhouette's bounding box is sampled on this n x n grid (shares, areas)


class Silhouette:
    """The image region an object covers from one view: a union of convex polygons, one per part."""

    def __init__(self, name: str, x: float, y: float, yaw: float, view: int = 0, resolution: int = 256,
                 framing: str = "square"):
        equations = []
        parts = placed_part_points(name, x, y, yaw)
        all_uv, _ = project(np.concatenate(parts), view, resolution, framing)  # one projection for every part
        start = 0
        for pts in parts:
            uv, start = all_uv[start:start + len(pts)], start + len(pts)
            try:
                hull = ConvexHull(uv)
            except QhullError:  # a part seen exactly edge-on has no area
                continue
            equations.append(hull.equations)
        # every polygon's edges in one array, so that a point test is one product (see contains)
        self.edges = np.concatenate(equations) if equations else np.zeros((0, 3))
        self.polygon_starts = np.cumsum([0] + [len(eq) for eq in equations[:-1]])
        position, _ = camera_pose(view)
        self.distance = float(np.hypot(x - position[0], y - position[1]))
        self.lo, self.hi = all_uv.min(axis=0), all_uv.max(axis=0)
        self.resolution, self.area = resolution, None  # area: in pixels at `resolution`, on first use
        self._samples = None  # samples(), on first use: shares and areas both read it

    def contains(self, uv: np.ndarray) -> np.ndarray:
        """Whether each point lies inside (or on) one of the polygons: on the inner side of all its edges."""
        if not len(self.edges):
            return np.zeros(len(uv), dtype=bool)
        outside_by = uv @ self.edges[:, :2].T + self.edges[:, 2]  # [points, edges of all polygons]
        return (np.maximum.reduceat(outside_by, self.polygon_starts, axis=1) <= 1e-9).any(axis=1)

    def pixels(self, resolution: int) -> float:
        """The silhouette's area in pixels of a frame `resolution` pixels wide (either framing: the
        table frame keeps the square one's focal length), from the grid of `samples`."""
        if self.area is None:
            self.area = float(np.prod(self.hi - self.lo)) * len(self.samples()) / SAMPLE_GRID ** 2
        return self.area * (resolution / self.resolution) ** 2

    def samples(self) -> np.ndarray:
        """Points of the SAMPLE_GRID x SAMPLE_GRID grid over the bounding box that fall inside the
        silhouette (computed once, read-only)."""
        if self._samples is None:
            us = np.linspace(self.lo[0], self.hi[0], SAMPLE_GRID)
            vs = np.linspace(self.lo[1], self.hi[1], SAMPLE_GRID)
            grid = np.stack(np.meshgrid(us, vs), axis=-1).reshape(-1, 2)
            self._samples = grid[self.contains(grid)]
            self._samples.setflags(write=False)
        return self._samples


def visible_fraction(target: Silhouette, other: Silhouette) -> float:
    """Share of `target`'s silhouette not hidden by `other` (which hides it only if nearer)."""
    if other.distance >= target.distance or np.any(other.hi < target.lo) or np.any(other.lo > target.hi):
        return 1.0
    samples = target.samples()
    if len(samples) == 0:
        return 1.0
    return float(1.0 - other.contains(samples).mean())
