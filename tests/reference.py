"""Independent numpy references for the world and LiDAR tests: a brute-force ray/box slab test
over every box (float64), point-to-box distance, and quaternion rotation."""

from __future__ import annotations

import numpy as np


def box_frames(boxes: np.ndarray):
    """Centres (M, 3), half sides (M, 3), cos and sin of the yaw (M,) of (M, 7) boxes."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    return b[:, :3], 0.5 * b[:, 3:6], np.cos(b[:, 6]), np.sin(b[:, 6])


def to_local(v: np.ndarray, c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Rotate (..., M, 3) world vectors into each box's frame (undo its yaw)."""
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([c * x + s * y, -s * x + c * y, z], axis=-1)


def cast_rays(boxes, origins, directions, max_range, chunk=2048) -> np.ndarray:
    """Distance along each ray to the first box or ground (z = 0) surface below max_range, inf
    where none, 0 from inside; every box tested, float64."""
    o = np.broadcast_to(np.asarray(origins, np.float64), np.shape(directions)).reshape(-1, 3)
    d = np.asarray(directions, np.float64).reshape(-1, 3)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    centre, half, c, s = box_frames(boxes)
    out = np.empty(len(d))
    for a in range(0, len(d), chunk):
        oo, dd = o[a : a + chunk], d[a : a + chunk]
        with np.errstate(divide="ignore", invalid="ignore"):
            ground = np.where(
                oo[:, 2] <= 0, 0.0, np.where(dd[:, 2] < 0, -oo[:, 2] / dd[:, 2], np.inf)
            )
            best = ground
            if len(centre):
                lo = to_local(oo[:, None, :] - centre[None], c, s)
                ld = to_local(np.broadcast_to(dd[:, None, :], lo.shape), c, s)
                t0 = (-half - lo) / ld
                t1 = (half - lo) / ld
                parallel = ld == 0
                inside = np.abs(lo) <= half
                tmin = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(t0, t1))
                tmax = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(t0, t1))
                near = np.maximum(tmin.max(axis=2), 0.0)
                far = tmax.min(axis=2)
                hit = np.where(near <= far, near, np.inf)
                best = np.minimum(best, hit.min(axis=1))
        out[a : a + chunk] = np.where(best < max_range, best, np.inf)
    return out


def distance(boxes, points) -> np.ndarray:
    """Distance from each point to the nearest box or the ground, 0 inside, float64."""
    p = np.asarray(points, np.float64).reshape(-1, 3)
    best = np.maximum(p[:, 2], 0.0)
    centre, half, c, s = box_frames(boxes)
    if len(centre):
        q = np.abs(to_local(p[:, None, :] - centre[None], c, s)) - half
        best = np.minimum(best, np.linalg.norm(np.maximum(q, 0.0), axis=2).min(axis=1))
    return best


def surface_normal(boxes, point) -> np.ndarray:
    """Outward unit normal of the surface nearest to `point` (a box face or the ground)."""
    p = np.asarray(point, np.float64)
    centre, half, c, s = box_frames(boxes)
    if len(centre):
        q = np.abs(to_local(p[None] - centre, c, s)) - half
        dist = np.linalg.norm(np.maximum(q, 0.0), axis=1)
        k = int(np.argmin(dist))
        if dist[k] < abs(p[2]):
            local = to_local((p - centre[k])[None], c[k : k + 1], s[k : k + 1])[0]
            axis = int(np.argmax(np.abs(local) / half[k]))
            n_local = np.zeros(3)
            n_local[axis] = np.sign(local[axis])
            # Back to the world: apply the yaw.
            return np.array(
                [
                    c[k] * n_local[0] - s[k] * n_local[1],
                    s[k] * n_local[0] + c[k] * n_local[1],
                    n_local[2],
                ]
            )
    return np.array([0.0, 0.0, 1.0])


def rotation_matrix(q) -> np.ndarray:
    """The rotation matrix (3, 3) of the quaternion q = (w, x, y, z), normalised first."""
    w, x, y, z = np.asarray(q, np.float64) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quat_rotate(q, v) -> np.ndarray:
    """Rotate vectors (..., 3) by the unit quaternion q = (w, x, y, z)."""
    return np.asarray(v, np.float64) @ rotation_matrix(q).T


def random_boxes(rng: np.random.Generator, m: int) -> np.ndarray:
    """(m, 7) boxes over 30 x 20 m, some floating, random yaw."""
    h = rng.uniform(0.5, 6.0, m)
    cz = np.where(rng.random(m) < 0.2, rng.uniform(1.0, 5.0, m), h / 2)
    return np.stack(
        [
            rng.uniform(-2, 25, m),
            rng.uniform(-8, 8, m),
            cz,
            rng.uniform(0.2, 2.0, m),
            rng.uniform(0.2, 2.0, m),
            h,
            rng.uniform(-4, 4, m),
        ],
        axis=1,
    ).astype(np.float32)


def agree(got, want, boxes, origins, directions, max_range) -> np.ndarray:
    """Per ray: our range equals the reference's (rtol 2e-4), or the ray grazes an edge, where
    a direction within 1e-4 of it gives our answer."""
    got = np.asarray(got, np.float64)
    both_inf = np.isinf(got) & np.isinf(want)
    with np.errstate(invalid="ignore"):
        ok = both_inf | (np.abs(got - want) <= 2e-4 * (1 + np.abs(want)))
    bad = np.flatnonzero(~ok)
    o = np.broadcast_to(np.asarray(origins, np.float64), np.shape(directions))
    for k in bad:
        d = np.asarray(directions[k], np.float64)
        d = d / np.linalg.norm(d)
        for axis in range(3):
            for e in (-1e-4, 1e-4):
                d2 = d.copy()
                d2[axis] += e
                w = cast_rays(boxes, o[k : k + 1], d2[None], max_range)[0]
                if (np.isinf(w) and np.isinf(got[k])) or abs(w - got[k]) <= 2e-4 * (1 + w):
                    ok[k] = True
    return ok
