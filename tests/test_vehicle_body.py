"""The vehicle's body as a box at its attitude (``vehicle_body``) instead of a sphere.

The reference for the box test is the separating-axis theorem for two boxes, written here in
numpy: two boxes are apart exactly when one of the 15 axes (each box's 3 face normals and the 9
cross products of their edges) separates their projections."""

from __future__ import annotations

import itertools

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from reference import rotation_matrix

from asyncnav import World
from asyncnav.models.io import flight_record

RNG = np.random.default_rng(7)


def _boxes_overlap(ca, ra, ha, cb, rb, hb) -> bool:
    """Separating axes of two boxes: centres, rotation matrices (columns: the box's axes),
    half sides."""
    axes = [ra[:, i] for i in range(3)] + [rb[:, j] for j in range(3)]
    axes += [np.cross(ra[:, i], rb[:, j]) for i, j in itertools.product(range(3), range(3))]
    gap = np.asarray(cb, float) - ca
    for axis in axes:
        if np.linalg.norm(axis) < 1e-9:  # parallel edges: covered by the face normals
            continue
        reach_a = np.sum(ha * np.abs(axis @ ra))
        reach_b = np.sum(hb * np.abs(axis @ rb))
        if abs(axis @ gap) > reach_a + reach_b:
            return False
    return True


def _reference(prisms: np.ndarray, center, q, sides) -> bool:
    r, half = rotation_matrix(q), 0.5 * np.asarray(sides, float)
    if center[2] - np.sum(half * np.abs(r[2])) <= 0.0:  # the ground
        return True
    for cx, cy, cz, sx, sy, sz, yaw in prisms:
        c, s = np.cos(yaw), np.sin(yaw)
        rb = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        if _boxes_overlap(
            np.asarray(center), r, half, [cx, cy, cz], rb, 0.5 * np.array([sx, sy, sz])
        ):
            return True
    return False


def test_box_collides_matches_the_separating_axis_theorem():
    prisms = np.column_stack(
        [
            RNG.uniform(0, 10, 25),
            RNG.uniform(-4, 4, 25),
            RNG.uniform(0.5, 3, 25),
            RNG.uniform(0.2, 1.0, (25, 3)),
            RNG.uniform(-np.pi, np.pi, 25),
        ]
    )
    world = World(prisms)
    agree, hits = 0, 0
    for _ in range(1500):
        center = RNG.uniform([0, -4, 0.1], [10, 4, 3.5])
        q = RNG.normal(size=4)
        q /= np.linalg.norm(q)
        sides = RNG.uniform(0.05, 0.8, 3)
        want = _reference(prisms, center, q, sides)
        got = world.box_collides(tuple(center), tuple(q), tuple(sides))
        agree += got == want
        hits += want
    # Float32 against float64: a pose grazing a face within rounding may go either way.
    assert agree >= 1497, f"{1500 - agree} of 1500 poses disagree"
    assert 150 < hits < 1350, hits


def _plate_env(**vehicle):
    """A route at 1.5 m under a plate whose underside is 0.2 m above it, 3-6 m along."""
    plate = World(np.array([[4.5, 0.0, 1.8, 3.0, 4.0, 0.2, 0.0]]))
    return gym.make(
        "asyncnav/ForestNav-v0",
        world=plate,
        start=(0.0, 0.0, 1.5),
        goal=(10.0, 0.0, 1.5),
        **vehicle,
    )


def _fly_forward(env, steps=900):
    env.reset(seed=0)
    info = {}
    for _ in range(steps):
        _, _, terminated, truncated, info = env.step(np.array([0.3, 0.0, 0.0], np.float32))
        if terminated or truncated:
            break
    return info


def test_a_flat_body_passes_under_a_plate_its_bounding_sphere_would_hit():
    flat = (0.5, 0.5, 0.1)  # half-diagonal 0.357 m
    sphere = 0.5 * float(np.linalg.norm(flat))
    under_box = _fly_forward(_plate_env(vehicle_body=flat))
    assert not under_box["collision"] and under_box["position"][0] > 6.0, under_box
    under_sphere = _fly_forward(_plate_env(vehicle_radius=sphere))
    assert under_sphere["collision"], under_sphere
    assert 3.0 - sphere - 0.1 < under_sphere["position"][0] < 6.0


def test_the_body_keyword_is_checked_and_recorded():
    env = gym.make("asyncnav/ForestNav-v0", vehicle_body=(0.5, 0.5, 0.1))
    check_env(env.unwrapped, skip_render_check=True)
    assert env.unwrapped.vector.radii[0] == pytest.approx(0.5 * np.sqrt(0.51))
    with pytest.raises(ValueError, match="give one"):
        _plate_env(vehicle_body=(0.5, 0.5, 0.1), vehicle_radius=0.3)
    with pytest.raises(ValueError, match=r"vehicle_body.*sides > 0"):
        _plate_env(vehicle_body=(0.5, 0.0, 0.1))
    record = flight_record({"vehicle_body": (0.5, 0.5, 0.1)})["vehicle"]
    assert record["collision_box"] == [0.5, 0.5, 0.1]
    assert record["collision_radius"] == pytest.approx(0.5 * np.sqrt(0.51))
    assert flight_record()["vehicle"]["collision_box"] is None


def test_a_body_turned_by_a_zero_quaternion_is_refused():
    world = World(np.array([[6.0, 0.0, 1.0, 2.0, 2.0, 2.0, 0.0]]))
    with pytest.raises(ValueError, match="non-zero quaternion"):
        world.box_collides((6.0, 0.0, 1.0), (0.0, 0.0, 0.0, 0.0), (0.2, 0.2, 0.2))
    assert world.box_collides((6.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0), (0.2, 0.2, 0.2))
