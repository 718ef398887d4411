"""asyncnav.geometry: quaternion rotation and yaw, numpy and torch, against scipy."""

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from asyncnav.geometry import (
    body_to_world,
    quaternion_matrix,
    quaternion_yaw,
    quaternion_yaw_torch,
    rotate_vectors,
)


def _quaternions(n=64, seed=0):
    """Unit quaternions (n, 4) w x y z and their scipy rotations."""
    rot = Rotation.random(n, random_state=seed)
    xyzw = rot.as_quat()
    return np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=1), rot


def test_the_matrix_and_the_torch_rotation_are_scipys():
    q, rot = _quaternions()
    v = np.random.default_rng(1).normal(size=(len(q), 3))
    for k in range(len(q)):
        np.testing.assert_allclose(quaternion_matrix(3.0 * q[k]), rot[k].as_matrix(), atol=1e-12)
    world = body_to_world(torch.from_numpy(q), torch.from_numpy(v)).numpy()
    np.testing.assert_allclose(world, rot.apply(v), atol=1e-12)


def test_the_yaw_is_scipys_z_angle_of_the_zyx_sequence():
    q, rot = _quaternions()
    expected = rot.as_euler("ZYX")[:, 0]
    np.testing.assert_allclose(quaternion_yaw(q), expected, atol=1e-9)
    yaw_torch = quaternion_yaw_torch(torch.from_numpy(q)).numpy()
    np.testing.assert_allclose(yaw_torch, expected, atol=1e-9)
    assert quaternion_yaw(q[0].astype(np.float32)).dtype == np.float32


def test_a_quaternion_without_a_direction_is_refused_not_turned_into_nan():
    for q in ([0.0, 0.0, 0.0, 0.0], [np.nan, 0.0, 0.0, 1.0]):
        with pytest.raises(ValueError, match="finite and non-zero"):
            quaternion_matrix(np.array(q))
        with pytest.raises(ValueError, match="finite and non-zero"):
            rotate_vectors(np.array([q]), np.ones((1, 3)))
    with pytest.raises(ValueError, match=r"\(\.\.\., 4\)"):
        quaternion_matrix(np.ones(3))
