"""The kinodynamic planner's elastic band in numpy: the reference the Rust kernel
(``asyncnav._core.smooth_path``) is tested and benchmarked against."""

from __future__ import annotations

import numpy as np


def band_reference(points, field, *, clearance, floor, iterations, smoothing=0.3):
    """The elastic band in numpy, vectorised over the points (Jacobi: each iteration reads
    the previous path only), for the Rust kernel to match."""
    path = np.array(points, np.float64)
    for _ in range(iterations):
        inner = path[1:-1]
        here = field.at(inner)
        pulled = inner + smoothing * (0.5 * (path[:-2] + path[2:]) - inner)
        pulled_clearance = field.at(pulled)
        keep = pulled_clearance >= np.minimum(here, floor)
        inner = np.where(keep[:, None], pulled, inner)
        here = np.where(keep, pulled_clearance, here)
        away = field.gradient(inner)
        away /= np.maximum(np.linalg.norm(away, axis=1, keepdims=True), 1e-6)
        pushed = inner + np.maximum(clearance - here, 0.0)[:, None] * away
        path[1:-1] = np.where((field.at(pushed) > here)[:, None], pushed, inner)
    return path
