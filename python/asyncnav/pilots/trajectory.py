"""Trajectories in the plane for the kinodynamic planner: a path pulled smooth inside a
clearance field, its curvature, and the fastest speed profile along it within acceleration
limits. numpy, with the band's iterations in Rust; lengths in m, speeds in m/s,
accelerations in m/s^2."""

from __future__ import annotations

import numpy as np

from asyncnav import _core


class ClearanceField:
    """A clearance grid (H, W) m whose cell (0, 0) is centred on ``origin`` (2,) and whose
    row i, column j lie at origin + cell (j, i); read bilinearly, with its gradient.
    Clearances above 1000 m (+inf far from every prism) read as 1000."""

    def __init__(self, clearance: np.ndarray, origin: np.ndarray, cell: float):
        self.clearance = np.ascontiguousarray(np.minimum(np.asarray(clearance, np.float64), 1e3))
        self.origin = np.asarray(origin, np.float64)
        self.cell = float(cell)
        height, width = self.clearance.shape
        self._top = np.array([width - 2, height - 2])

    def _corners(self, points: np.ndarray):
        u = (points - self.origin) / self.cell
        base = np.minimum(np.maximum(np.floor(u).astype(int), 0), self._top)
        f = np.minimum(np.maximum(u - base, 0.0), 1.0)
        j0, i0 = base[:, 0], base[:, 1]
        c = self.clearance
        return (c[i0, j0], c[i0, j0 + 1], c[i0 + 1, j0], c[i0 + 1, j0 + 1]), f[:, 0], f[:, 1]

    def at(self, points: np.ndarray) -> np.ndarray:
        """Clearance (P,) m at points (P, 2) world (held at the grid's edge)."""
        (c00, c01, c10, c11), fx, fy = self._corners(points)
        return (c00 * (1 - fx) + c01 * fx) * (1 - fy) + (c10 * (1 - fx) + c11 * fx) * fy

    def gradient(self, points: np.ndarray) -> np.ndarray:
        """d clearance / d (x, y) (P, 2) at points (P, 2): the direction away from the
        nearest prism, about unit length where the field is a distance."""
        (c00, c01, c10, c11), fx, fy = self._corners(points)
        gx = ((c01 - c00) * (1 - fy) + (c11 - c10) * fy) / self.cell
        gy = ((c10 - c00) * (1 - fx) + (c11 - c01) * fx) / self.cell
        return np.stack([gx, gy], axis=1)


def resample(points: np.ndarray, spacing: float) -> np.ndarray:
    """The polyline ``points`` (P, 2) resampled at equal arc length ``spacing`` m (its ends
    kept; at least two points)."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        return points[[0, -1]].copy()
    n = max(2, int(np.ceil(s[-1] / spacing)) + 1)
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, points[:, 0]), np.interp(t, s, points[:, 1])], axis=1)


def smooth_path(
    points: np.ndarray,
    field: ClearanceField,
    *,
    clearance: float,
    floor: float = 0.0,
    iterations: int = 200,
    smoothing: float = 0.3,
) -> np.ndarray:
    """An elastic band: the path ``points`` (P, 2), its ends fixed, pulled towards the mean of
    its neighbours (``smoothing`` of the way per iteration, every point from the same previous
    path: it shortens and straightens) wherever that keeps the point at least ``floor`` m
    from every prism or no closer than it was; then each point closer than ``clearance``
    (>= floor) is pushed up the clearance gradient by its shortfall, where that takes it
    farther. No point ends closer to a prism than min(``floor``, where it started). Runs in
    Rust (``asyncnav._core.smooth_path``; a plan's 500 iterations over a 25 m path take a few
    milliseconds). Returns (P, 2)."""
    return _core.smooth_path(
        np.ascontiguousarray(points, np.float64),
        field.clearance,
        (float(field.origin[0]), float(field.origin[1])),
        field.cell,
        clearance=clearance,
        floor=floor,
        iterations=iterations,
        smoothing=smoothing,
    )


def curvature(points: np.ndarray, baseline: int = 1) -> np.ndarray:
    """Unsigned curvature (P,) 1/m of a polyline (P, 2) of (about) equal spacing: that of the
    circle through each point and the points ``baseline`` before and after it (the ends take
    their nearest interior value). A longer baseline reads the bend the vehicle flies, not
    the zigzag of grid cells within it."""
    k = np.zeros(len(points))
    b = baseline
    if len(points) <= 2 * b:
        return k
    a, o, c = points[: -2 * b], points[b:-b], points[2 * b :]
    ab, bc, ca = (np.linalg.norm(u - v, axis=1) for u, v in ((a, o), (o, c), (c, a)))
    cross = np.abs((o - a)[:, 0] * (c - a)[:, 1] - (o - a)[:, 1] * (c - a)[:, 0])
    k[b:-b] = 2.0 * cross / np.maximum(ab * bc * ca, 1e-12)
    k[:b], k[-b:] = k[b], k[-b - 1]
    return k


def speed_profile(
    spacing: float,
    limit: np.ndarray,
    *,
    accel: float,
    start_speed: float,
) -> np.ndarray:
    """The fastest speeds (P,) m/s at the points of a path of equal ``spacing`` m that stay
    below ``limit`` (P,) m/s, start at min(start_speed, limit[0]) and change by at most
    ``accel`` m/s^2 along the path (v'^2 <= v^2 + 2 accel ds forward and backward); no end
    speed is imposed."""
    v = np.array(limit, np.float64)
    v[0] = min(v[0], start_speed)
    step = 2.0 * accel * spacing
    for i in range(1, len(v)):
        v[i] = min(v[i], np.sqrt(v[i - 1] ** 2 + step))
    for i in range(len(v) - 2, -1, -1):
        v[i] = min(v[i], np.sqrt(v[i + 1] ** 2 + step))
    return v
