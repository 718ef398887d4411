"""asyncnav.World against the brute-force numpy references of reference.py."""

import numpy as np
import pytest
import reference as ref

from asyncnav import World


def random_rays(rng, n):
    origins = np.stack(
        [rng.uniform(-6, 30, n), rng.uniform(-12, 12, n), rng.uniform(-0.5, 8, n)], axis=1
    ).astype(np.float32)
    directions = rng.normal(size=(n, 3)).astype(np.float32) * 3.0
    return origins, directions


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("backend", ["kernel", "parry"])
def test_cast_rays_any_origin_matches_brute_force(seed, backend):
    rng = np.random.default_rng(seed)
    boxes = ref.random_boxes(rng, 100)
    world = World.from_boxes(boxes)
    origins, directions = random_rays(rng, 6000)
    got = world.cast_rays(origins, directions, 30.0, backend=backend)
    assert got.dtype == np.float32 and got.shape == (6000,)
    want = ref.cast_rays(boxes, origins, directions, 30.0)
    assert ref.agree(got, want, boxes, origins, directions, 30.0).all()
    assert np.isfinite(want).mean() > 0.3


@pytest.mark.parametrize("seed", range(3))
def test_cast_rays_shared_origin_matches_brute_force(seed):
    rng = np.random.default_rng(10 + seed)
    boxes = ref.random_boxes(rng, 150)
    world = World.from_boxes(boxes)
    for _ in range(3):
        origin = np.array([rng.uniform(0, 20), rng.uniform(-5, 5), rng.uniform(0.2, 4)], np.float32)
        directions = rng.normal(size=(5000, 3)).astype(np.float32)
        got = world.cast_rays(origin, directions, 25.0)
        want = ref.cast_rays(boxes, origin, directions, 25.0)
        assert ref.agree(got, want, boxes, origin, directions, 25.0).all()


def test_hits_lie_on_surfaces():
    rng = np.random.default_rng(3)
    boxes = ref.random_boxes(rng, 80)
    world = World.from_boxes(boxes)
    origins, directions = random_rays(rng, 3000)
    outside = world.distance(origins) > 0.01
    origins, directions = origins[outside], directions[outside]
    t = world.cast_rays(origins, directions, 40.0)
    hit = np.isfinite(t)
    assert hit.sum() > 500
    unit = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    points = origins[hit] + t[hit, None] * unit[hit]
    assert np.abs(world.distance(points)).max() < 1e-4
    normals = np.array([ref.surface_normal(boxes, p) for p in points])
    eps = 1e-3
    out = world.distance((points + eps * normals).astype(np.float32))
    inside = world.distance((points - eps * normals).astype(np.float32))
    # Out along the normal: about eps away (less only near an edge of another surface).
    assert (out > 0.5 * eps).mean() > 0.99 and (out < 1.01 * eps + 1e-5).all()
    assert (inside == 0).mean() > 0.99


@pytest.mark.parametrize("backend", ["kernel", "parry"])
def test_distance_matches_brute_force(backend):
    rng = np.random.default_rng(4)
    boxes = ref.random_boxes(rng, 120)
    world = World.from_boxes(boxes)
    points = np.stack(
        [rng.uniform(-15, 40, 4000), rng.uniform(-20, 20, 4000), rng.uniform(-1, 9, 4000)],
        axis=1,
    ).astype(np.float32)
    got = world.distance(points, backend=backend)
    want = ref.distance(boxes, points)
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=2e-5)
    assert (got == 0).any() and (got > 0).any()
    radius = 0.3
    np.testing.assert_array_equal(world.collides(points, radius), got <= radius)


def test_forest_honours_count_sizes_keep_clear_and_seed():
    keep = [(0.0, 0.0, 1.5), (20.0, 0.0, 2.0), (10.0, 3.0, 1.0)]
    world = World.forest(keep_clear=keep, seed=11)
    b = world.boxes
    assert b.dtype == np.float32 and b.shape == (40, 7)
    assert ((b[:, 0] >= 0) & (b[:, 0] <= 20) & (np.abs(b[:, 1]) <= 5)).all()
    assert ((b[:, 3:5] >= 0.4) & (b[:, 3:5] <= 0.6)).all()
    assert ((b[:, 5] >= 3) & (b[:, 5] <= 6)).all()
    np.testing.assert_allclose(b[:, 2], b[:, 5] / 2, atol=1e-6)
    for x, y, r in keep:
        # Horizontal distance from the disc centre to each footprint, in the box frames.
        centre, half, c, s = ref.box_frames(b)
        local = ref.to_local((np.array([x, y, 0.0]) - centre)[None], c, s)[0]
        q = np.maximum(np.abs(local[:, :2]) - half[:, :2], 0)
        assert (np.linalg.norm(q, axis=1) > r).all()
    np.testing.assert_array_equal(b, World.forest(keep_clear=keep, seed=11).boxes)
    assert not np.array_equal(b, World.forest(keep_clear=keep, seed=12).boxes)
    big = World.forest(length=40, width=20, density=0.2, height=(10, 10), seed=0)
    assert len(big.boxes) == 160 and np.allclose(big.boxes[:, 5], 10)
    with pytest.raises(ValueError, match="keep-clear"):
        World.forest(keep_clear=[(10.0, 0.0, 100.0)])
    with pytest.raises(ValueError, match="density"):
        World.forest(density=-1)
    with pytest.raises(ValueError, match="seed"):
        World.forest(seed=-1)


def test_from_boxes_round_trip_and_moving_obstacles():
    boxes = np.array([[5, 0, 1, 1, 1, 2, 0.3], [9, 2, 2, 0.5, 2, 4, -1.0]], np.float32)
    world = World.from_boxes(boxes)
    np.testing.assert_array_equal(world.boxes, boxes)
    world.time = 1.0
    k = world.add_moving([3.0, -4.0, 1.0, 1.0, 1.0, 2.0, 0.0], [0.0, 2.0, 0.0])
    assert k == 0 and world.num_static == 2 and world.num_moving == 1 and len(world) == 3
    world.step(0.5)
    world.step(1.0)
    assert world.time == pytest.approx(2.5)
    moved = world.boxes[2]
    np.testing.assert_allclose(moved[:3], [3.0, -1.0, 1.0], atol=1e-6)
    np.testing.assert_array_equal(world.velocities[2], [0, 2, 0])
    assert (world.velocities[:2] == 0).all()
    # A ray along x at y = -1 hits the moving box's face at x = 2.5, not at its old place.
    for backend in ["kernel", "parry"]:
        t = world.cast_rays([0.0, -1.0, 1.0], [[1.0, 0.0, 0.0]], 50.0, backend=backend)
        assert t[0] == pytest.approx(2.5, abs=1e-5)
        t = world.cast_rays([[0.0, -4.0, 1.0]], [[1.0, 0.0, 0.0]], 50.0, backend=backend)
        assert np.isinf(t[0])
    assert world.distance([3.0, -1.0, 1.0])[0] == 0
    assert world.collides([[3.0, -1.8, 1.0]], 0.31)[0]
    assert not world.collides([[3.0, -1.8, 1.0]], 0.29)[0]
    world.time = 0.0
    np.testing.assert_allclose(world.boxes[2, :3], [3.0, -6.0, 1.0], atol=1e-6)


def test_bad_input_raises_value_error():
    world = World.forest(seed=1)
    good_o, good_d = np.zeros(3, np.float32) + 1, np.ones((4, 3), np.float32)
    cases = [
        (np.ones((5, 2)), good_d, 10.0, "origins must be"),
        (good_o, np.ones((4, 2)), 10.0, "directions must be"),
        (np.ones((3, 3)), good_d, 10.0, "origins must be"),
        ([np.nan, 0, 1], good_d, 10.0, "finite"),
        (good_o, np.zeros((4, 3)), 10.0, "non-zero"),
        (good_o, good_d, -1.0, "max_range"),
        (good_o, good_d, float("nan"), "max_range"),
    ]
    for o, d, r, msg in cases:
        with pytest.raises(ValueError, match=msg):
            world.cast_rays(o, d, r)
    with pytest.raises(ValueError, match="points must be"):
        world.distance(np.ones((3, 4)))
    with pytest.raises(ValueError, match="finite"):
        world.distance([[0, 0, np.inf]])
    with pytest.raises(ValueError, match="radius"):
        world.collides([[0, 0, 1]], -1.0)
    with pytest.raises(ValueError, match="box 1"):
        World.from_boxes([[0, 0, 1, 1, 1, 1, 0], [0, 0, 1, 0, 1, 1, 0]])
    with pytest.raises(ValueError, match="boxes must be"):
        World.from_boxes(np.ones((2, 6)))
    with pytest.raises(ValueError, match="backend"):
        world.cast_rays(good_o, good_d, 1.0, backend="embree")
    with pytest.raises(ValueError, match="finite"):
        world.time = float("nan")
    assert World().cast_rays([0, 0, 1], [[0, 0, -1]], 5.0)[0] == pytest.approx(1.0)
