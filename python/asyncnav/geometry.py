"""Attitude quaternions (w, x, y, z, world from body), once in numpy and once in torch.

numpy: :func:`quaternion_matrix` (the rotation matrix), :func:`rotate_vectors` (a batch of
vectors) and :func:`quaternion_yaw`; torch:
:func:`body_to_world` and :func:`quaternion_yaw_torch`. Importing this module does not import
torch (the torch functions import it when called), so the envs can use it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import torch


def quaternion_matrix(q: np.ndarray) -> np.ndarray:
    """The rotation matrix (3, 3) float64 of one quaternion q (4,), normalised first."""
    w, x, y, z = np.asarray(q, np.float64) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def rotate_vectors(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Vectors v (N, 3) rotated by quaternions q (N, 4) (w x y z, normalised here), float64:
    ``quaternion_matrix(q[n]) @ v[n]`` for every n at once."""
    q = np.asarray(q, np.float64)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, u = q[:, :1], q[:, 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def quaternion_yaw(q: np.ndarray) -> np.ndarray:
    """Heading (rad, in (-pi, pi]) of quaternions q (..., 4), in q's dtype, shape (...)."""
    w, x, y, z = (q[..., i] for i in range(4))
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def quaternion_yaw_torch(q: torch.Tensor) -> torch.Tensor:
    """Heading (rad, in (-pi, pi]) of quaternions q (..., 4), shape (...)."""
    import torch

    w, x, y, z = q.unbind(-1)
    return torch.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def body_to_world(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Body-frame vectors v (..., 3) in the world frame, attitudes q (..., 4) (unit)."""
    import torch

    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * torch.linalg.cross(u, v, dim=-1)
    return v + w * t + torch.linalg.cross(u, t, dim=-1)
