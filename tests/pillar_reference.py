"""An independent float64 numpy implementation of the paper's pillar pseudo-image (Eq. 1-2).

Written from the formulas, not from the Rust kernel: r = |p|, theta = atan2(y, x),
phi = arccos(z / r), column = floor((theta - theta_min) / dtheta), row = floor((phi - phi_min) /
dphi); pixel = min(r over its points, r_max), r_max when empty.
"""

from __future__ import annotations

import numpy as np


def pillarize_reference(points, grid) -> np.ndarray:
    """Pseudo-image (n_phi, n_theta) float32 of ``points`` (N, C>=3), computed in float64.

    The input is first rounded to float32, as asyncnav's kernel receives it.
    """
    p = np.asarray(points).astype(np.float32).astype(np.float64).reshape(-1, np.shape(points)[-1])
    n_phi, n_theta = grid.shape
    img = np.full(n_phi * n_theta, np.inf)
    if len(p):
        x, y, z = p[:, 0], p[:, 1], p[:, 2]
        with np.errstate(all="ignore"):
            r = np.sqrt(x * x + y * y + z * z)
            theta = np.arctan2(y, x)
            phi = np.arccos(z / r)
            col = np.floor((theta - grid.theta_min) / grid.dtheta)
            row = np.floor((phi - grid.phi_min) / grid.dphi)
            keep = (
                np.isfinite(r)
                & (r >= grid.r_min)
                & (r > 0)
                & (col >= 0)
                & (col < n_theta)
                & (row >= 0)
                & (row < n_phi)
            )
        pixel = row[keep].astype(np.int64) * n_theta + col[keep].astype(np.int64)
        np.minimum.at(img, pixel, r[keep])
    return np.minimum(img, grid.r_max).astype(np.float32).reshape(n_phi, n_theta)


def edge_distance(points, grid) -> np.ndarray:
    """Angular distance (rad) of each point to its nearest azimuth or polar bin edge."""
    p = np.asarray(points, dtype=np.float64)[:, :3]
    r = np.linalg.norm(p, axis=1)
    with np.errstate(all="ignore"):
        theta = np.arctan2(p[:, 1], p[:, 0])
        phi = np.arccos(p[:, 2] / r)
    ft = (theta - grid.theta_min) / grid.dtheta
    fp = (phi - grid.phi_min) / grid.dphi
    dt = np.abs(ft - np.round(ft)) * grid.dtheta
    dp = np.abs(fp - np.round(fp)) * grid.dphi
    return np.minimum(dt, dp)
