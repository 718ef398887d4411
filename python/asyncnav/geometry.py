"""Attitude quaternions (w, x, y, z, world from body), once in numpy and once in torch.

numpy: :func:`quaternion_matrix` (the rotation matrix), :func:`rotate_vectors` (a batch of
vectors), :func:`heading_rotation` and :func:`quaternion_yaw`; torch: :func:`body_to_world`,
:func:`quaternion_matrix_torch`, :func:`heading_matrix_torch` and
:func:`quaternion_yaw_torch`. Importing this module does not import
torch (the torch functions import it when called), so the envs can use it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import torch


def _unit(q: np.ndarray) -> np.ndarray:
    """Quaternions q (..., 4) float64 of norm 1, or ValueError for one that has no direction
    (zero, non-finite): normalising it would give NaN."""
    q = np.asarray(q, np.float64)
    if q.shape[-1:] != (4,):
        raise ValueError(f"quaternions must be (..., 4) (w, x, y, z), got shape {q.shape}")
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    if not (np.isfinite(norm).all() and (norm > 1e-12).all()):
        raise ValueError("quaternions must be finite and non-zero (w, x, y, z)")
    return q / norm


def quaternion_matrix(q: np.ndarray) -> np.ndarray:
    """The rotation matrix (3, 3) float64 of one quaternion q (4,), normalised first."""
    w, x, y, z = _unit(q)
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
    q = _unit(q)
    w, u = q[:, :1], q[:, 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def heading_rotation(q: np.ndarray) -> np.ndarray:
    """World-from-heading rotation (2, 2) float64 in the horizontal plane of one quaternion q
    (4,): [[cos yaw, -sin yaw], [sin yaw, cos yaw]], yaw read from the body x axis's
    horizontal direction (yaw 0 when it points straight up or down, as atan2(0, 0) gives)."""
    r = quaternion_matrix(q)
    norm = np.hypot(r[0, 0], r[1, 0])
    c, s = (r[0, 0] / norm, r[1, 0] / norm) if norm > 1e-6 else (1.0, 0.0)
    return np.array([[c, -s], [s, c]])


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


def _quaternion_products_to_matrix() -> np.ndarray:
    """(16, 9): the rotation matrix of a unit quaternion q, row-major, as a linear map of
    its products q_a q_b (row 4 a + b): w^2 + x^2 - y^2 - z^2 for r00, and so on."""
    m = np.zeros((4, 4, 3, 3))
    w, x, y, z = range(4)
    for (a, b), sign in [((w, w), 1), ((x, x), 1), ((y, y), -1), ((z, z), -1)]:
        m[a, b, 0, 0] += sign
    for (a, b), sign in [((w, w), 1), ((x, x), -1), ((y, y), 1), ((z, z), -1)]:
        m[a, b, 1, 1] += sign
    for (a, b), sign in [((w, w), 1), ((x, x), -1), ((y, y), -1), ((z, z), 1)]:
        m[a, b, 2, 2] += sign
    off_diagonal = {
        (0, 1): [((x, y), 2), ((w, z), -2)],
        (0, 2): [((x, z), 2), ((w, y), 2)],
        (1, 0): [((x, y), 2), ((w, z), 2)],
        (1, 2): [((y, z), 2), ((w, x), -2)],
        (2, 0): [((x, z), 2), ((w, y), -2)],
        (2, 1): [((y, z), 2), ((w, x), 2)],
    }
    for (i, j), terms in off_diagonal.items():
        for (a, b), weight in terms:
            m[a, b, i, j] += weight
    return m.reshape(16, 9)


_PRODUCTS_TO_MATRIX = _quaternion_products_to_matrix()


def quaternion_matrix_torch(q: torch.Tensor) -> torch.Tensor:
    """Rotation matrices (..., 3, 3) of unit quaternions q (..., 4) (w x y z, world from
    body): the torch twin of :func:`quaternion_matrix`, without its normalisation. One outer
    product and one matrix product (the matrix is quadratic in q), so that an exported
    graph has four operations here instead of some fifty."""
    products = (q[..., :, None] * q[..., None, :]).reshape(*q.shape[:-1], 16)
    return (products @ q.new_tensor(_PRODUCTS_TO_MATRIX)).reshape(*q.shape[:-1], 3, 3)


def heading_matrix_torch(r: torch.Tensor) -> torch.Tensor:
    """Heading-from-body matrices R_z(-yaw) R (..., 3, 3) of world-from-body rotations r: the
    heading frame turns with the yaw only (x forward, y left, z up).

    cos and sin of the yaw atan2(r10, r00) come straight from r's first column (the body x
    axis's horizontal direction): the same numbers without the angle, and an exported graph
    without atan2's many operations. A 1e-12 added to r00 gives an attitude whose x axis
    points straight up or down yaw 0, as atan2(0, 0) does, and changes no other float32 value."""
    import torch

    r00 = r[..., 0, 0] + 1e-12
    r10 = r[..., 1, 0]
    norm = torch.sqrt(r00 * r00 + r10 * r10)
    c, s = (r00 / norm)[..., None], (r10 / norm)[..., None]
    row0, row1 = r[..., 0, :], r[..., 1, :]
    return torch.stack([c * row0 + s * row1, c * row1 - s * row0, r[..., 2, :]], dim=-2)
