"""asyncnav.Lidar against numpy references: brute-force ray casts, quaternion rotation and a
float64 pillarization."""

import numpy as np
import pytest
import reference as ref

from asyncnav import Lidar, PillarGrid, World

from pillar_reference import pillarize_reference

SENSOR = np.array([10.0, 0.0, 1.5], np.float32)
TILT = np.array([0.95, 0.17, 0.13, 0.2])
TILT = (TILT / np.linalg.norm(TILT)).astype(np.float32)


@pytest.fixture(scope="module")
def world():
    return World.forest(length=30, width=20, keep_clear=[(10.0, 0.0, 1.0)], seed=3)


def zenith_deg(d):
    return np.degrees(np.arccos(np.clip(d[:, 2], -1, 1)))


def test_mid360_pattern_facts():
    lidar = Lidar()
    assert lidar.rays_per_frame == 20_000
    d0, d1 = lidar.directions(0.0), lidar.directions(0.1)
    assert d0.dtype == np.float32 and d0.shape == (20_000, 3)
    np.testing.assert_allclose(np.linalg.norm(d0, axis=1), 1, atol=1e-6)
    z = zenith_deg(d0)
    assert z.min() >= 37.99 and z.max() <= 97.01
    assert z.min() < 39 and z.max() > 96
    az = np.degrees(np.arctan2(d0[:, 1], d0[:, 0]))
    assert np.histogram(az, bins=36, range=(-180, 180))[0].min() > 300
    # Bundles of four emitters on a bar 8 deg long, equally spaced, that rotates: their
    # zenith spread runs from 0 to 8 deg, and across the bar they spread in azimuth.
    bundle = d0.reshape(-1, 4, 3)
    gaps = np.degrees(np.arccos(np.clip(np.sum(bundle[:, 1:] * bundle[:, :-1], -1), -1, 1)))
    inside = (z.reshape(-1, 4).min(1) > 38.5) & (z.reshape(-1, 4).max(1) < 96.5)  # unclamped
    np.testing.assert_allclose(gaps[inside], 8 / 3, atol=0.08)  # small angles: first order
    spread = np.ptp(z.reshape(-1, 4), axis=1)[inside]
    assert spread.min() < 0.2 and spread.max() > 7.9
    bundle_az = np.degrees(np.arctan2(bundle[..., 1], bundle[..., 0]))
    assert np.ptp(np.unwrap(bundle_az, period=360, axis=1), axis=1)[inside].max() > 7.0
    # About one swing up and down per frame, lingering at the top and bottom of the field.
    counts = np.histogram(z, bins=6, range=(38, 97))[0]
    assert counts[[0, -1]].min() > 3 * counts[2:4].max()
    # Successive frames differ; a frame is the same within its 0.1 s.
    assert not np.array_equal(d0, d1)
    np.testing.assert_array_equal(d0, lidar.directions(0.099))
    assert lidar.frame_index(0.25) == 2

    def coverage(frames):
        hit = np.zeros((60, 360), bool)
        for j in range(frames):
            d = lidar.directions(0.1 * j)
            a = (np.degrees(np.arctan2(d[:, 1], d[:, 0])) + 180).astype(int) % 360
            e = np.clip((zenith_deg(d) - 38).astype(int), 0, 59)
            hit[e, a] = True
        return hit.mean()

    c = [coverage(n) for n in (1, 2, 5, 20)]
    assert c[0] < 0.8 and c[0] < c[1] < c[2] < c[3] and c[3] > 0.95, c


def test_mid360_frames_cover_the_pillar_grid_like_the_vendors_and_leave_holes():
    lidar = Lidar()
    grid = PillarGrid()
    shares, holes = [], []
    for j in range(40):
        # Every ray's return at 5 m: the pillars it leaves at r_max are the ones no ray hit.
        points = 5.0 * lidar.directions(0.1 * j)
        hit = pillarize_reference(points, grid) < grid.r_max
        shares.append(hit.mean())
        holes.append((~hit[2:-2]).sum())  # rows well inside the field of view
    # The vendor's frame covers about 0.91 of the 780 pillars; a frame of ours the same, and
    # single frames leave interior pillars empty that later ones fill.
    assert 0.88 < np.mean(shares) < 0.94, np.mean(shares)
    assert min(holes) >= 0 and np.mean(holes) > 10


def test_scan_at_a_tilted_attitude_lands_on_surfaces(world):
    mount = ([0.1, 0.0, 0.05], [0.9914449, 0.0, 0.1305262, 0.0])
    lidar = Lidar(max_range=20.0, mount=mount)
    pts = lidar.scan(world, SENSOR, TILT, 0.3)
    assert pts.dtype == np.float32 and pts.ndim == 2 and pts.shape[1] == 3
    assert len(pts) > 5000
    world_pts = ref.quat_rotate(TILT, pts) + SENSOR
    assert ref.distance(world.boxes, world_pts).max() < 2e-4
    # The same ranges as an independent brute-force cast of the frame's rays, rotated by the
    # full attitude with numpy's quaternion algebra.
    ranges = lidar.scan_ranges(world, SENSOR, TILT, 0.3)
    body = ref.quat_rotate(mount[1], lidar.directions(0.3))
    np.testing.assert_allclose(body, lidar.directions(0.3, frame="body"), atol=1e-6)
    origin = SENSOR + ref.quat_rotate(TILT, np.array(mount[0]))
    dirs = ref.quat_rotate(TILT, body)
    want = ref.cast_rays(world.boxes, origin, dirs, 20.0)
    want = np.where(want >= 0.1, want, np.inf)
    assert ref.agree(ranges, want, world.boxes, origin, dirs, 20.0).all()
    # Yaw-only would be wrong: the tilted scan sees a different ground.
    flat = lidar.scan_ranges(world, SENSOR, [1, 0, 0, 0], 0.3)
    same = (flat == ranges) | (np.abs(flat - np.where(np.isfinite(ranges), ranges, 0)) < 1e-3)
    assert (~same).mean() > 0.3


def pillarize(ranges, directions, grid):
    """Float64 reference of the paper's pillarization of ranges along directions."""
    theta_min, theta_max, dtheta, phi_min, phi_max, dphi, r_min, r_max = grid
    n_theta = int(np.floor((theta_max - theta_min) / dtheta + 1e-9))
    n_phi = int(np.floor((phi_max - phi_min) / dphi + 1e-9))
    d = directions.astype(np.float64)
    theta = np.arctan2(d[:, 1], d[:, 0])
    phi = np.arccos(d[:, 2] / np.linalg.norm(d, axis=1))
    col = np.floor((theta - theta_min) / dtheta)
    row = np.floor((phi - phi_min) / dphi)
    r = ranges.astype(np.float64)
    ok = (col >= 0) & (col < n_theta) & (row >= 0) & (row < n_phi) & (r >= r_min)
    ok &= np.isfinite(r)
    image = np.full(n_phi * n_theta, r_max)
    np.minimum.at(image, (row[ok] * n_theta + col[ok]).astype(int), r[ok])
    return image.reshape(n_phi, n_theta).astype(np.float32)


PAPER_GRID = (
    -np.pi / 2,
    np.pi / 2,
    np.pi / 60,
    np.radians(35),
    np.radians(100),
    np.pi / 36,
    0.1,
    10.0,
)


def test_scan_image_equals_pillarized_ranges(world):
    lidar = Lidar(range_noise_std=0.02, dropout=0.1, seed=4)
    assert lidar.image_shape == (13, 60)
    for t in (0.0, 0.1, 0.77):
        image = lidar.scan_image(world, SENSOR, TILT, t, env=3)
        assert image.dtype == np.float32 and image.shape == (13, 60)
        ranges = lidar.scan_ranges(world, SENSOR, TILT, t, env=3)
        want = pillarize(ranges, lidar.directions(t), PAPER_GRID)
        np.testing.assert_array_equal(image, want)
        assert (image < 10).mean() > 0.5


def test_batches_equal_single_scans(world):
    other = World.forest(seed=9)
    lidar = Lidar(range_noise_std=0.05, dropout=0.2)
    positions = np.array([SENSOR, [2.0, 1.0, 2.0], [5.0, -1.0, 1.0]], np.float32)
    quats = np.array([TILT, [1, 0, 0, 0], [0.7071, 0, 0, 0.7071]], np.float32)
    times = np.array([0.2, 0.5, 1.3])
    worlds = [world, other, world]
    ranges = lidar.scan_ranges_batch(worlds, positions, quats, times)
    points = lidar.scan_batch(worlds, positions, quats, times)
    images = lidar.scan_image_batch(worlds, positions, quats, times)
    assert ranges.shape == (3, 20_000) and points.shape == (3, 20_000, 3)
    assert images.shape == (3, 13, 60) and images.dtype == np.float32
    for e in range(3):
        one = lidar.scan_ranges(worlds[e], positions[e], quats[e], times[e], env=e)
        np.testing.assert_array_equal(ranges[e], one)
        pts = lidar.scan(worlds[e], positions[e], quats[e], times[e], env=e)
        np.testing.assert_array_equal(points[e][np.isfinite(ranges[e])], pts)
        assert np.isnan(points[e][~np.isfinite(ranges[e])]).all()
        img = lidar.scan_image(worlds[e], positions[e], quats[e], times[e], env=e)
        np.testing.assert_array_equal(images[e], img)
    shared = lidar.scan_ranges_batch(world, positions, quats, 0.2)
    np.testing.assert_array_equal(shared[0], ranges[0])


def test_noise_and_dropout_are_seeded(world):
    clean = Lidar().scan_ranges(world, SENSOR, TILT, 0.0)
    noisy = Lidar(range_noise_std=0.05, dropout=0.25, seed=1)
    a = noisy.scan_ranges(world, SENSOR, TILT, 0.0)
    np.testing.assert_array_equal(a, noisy.scan_ranges(world, SENSOR, TILT, 0.0))
    assert not np.array_equal(a, noisy.scan_ranges(world, SENSOR, TILT, 0.0, env=1))
    b = Lidar(range_noise_std=0.05, dropout=0.25, seed=2).scan_ranges(world, SENSOR, TILT, 0.0)
    assert not np.array_equal(a, b)
    hit = np.isfinite(clean)
    kept = np.isfinite(a) & hit
    assert kept.sum() / hit.sum() == pytest.approx(0.75, abs=0.02)
    both = kept & (clean < 39)
    err = a[both] - clean[both]
    assert np.std(err) == pytest.approx(0.05, rel=0.1) and abs(np.mean(err)) < 0.005


def test_grid_pattern_one_ray_per_pillar(world):
    lidar = Lidar("grid")
    assert lidar.rays_per_frame == 13 * 60 and lidar.cycle_frames == 1
    d = lidar.directions(0.0)
    np.testing.assert_array_equal(d, lidar.directions(12.3))
    image = lidar.scan_image(world, SENSOR, [1, 0, 0, 0], 0.0)
    ranges = lidar.scan_ranges(world, SENSOR, [1, 0, 0, 0], 0.0)
    # Every pillar holds exactly its own ray: the image is the ranges clipped at r_max.
    want = np.where(np.isfinite(ranges) & (ranges < 10), ranges, 10).astype(np.float32)
    order = np.lexsort((np.arctan2(d[:, 1], d[:, 0]), -d[:, 2]))
    np.testing.assert_array_equal(image.ravel(), want[order])


def test_bad_arguments_raise_value_error(world):
    with pytest.raises(ValueError, match="pattern"):
        Lidar("velodyne")
    with pytest.raises(ValueError, match="rate_hz"):
        Lidar(rate_hz=0)
    with pytest.raises(ValueError, match="dropout"):
        Lidar(dropout=1.5)
    with pytest.raises(ValueError, match="seed"):
        Lidar(seed=2**64)
    with pytest.raises(ValueError, match="min_range"):
        Lidar(min_range=50.0)
    with pytest.raises(ValueError, match="mount"):
        Lidar(mount=([0, 0, 0], [0, 0, 0, 0]))
    with pytest.raises(ValueError, match="azimuth"):
        Lidar("grid", azimuth=(1.0, 0.0, 0.1))
    lidar = Lidar()
    with pytest.raises(ValueError, match="quaternion"):
        lidar.scan(world, SENSOR, [0, 0, 0, 0], 0.0)
    with pytest.raises(ValueError, match="position"):
        lidar.scan(world, [np.nan, 0, 1], [1, 0, 0, 0], 0.0)
    with pytest.raises(ValueError, match="position must be"):
        lidar.scan(world, [0, 1], [1, 0, 0, 0], 0.0)
    with pytest.raises(ValueError, match="finite"):
        lidar.scan_ranges(world, SENSOR, [1, 0, 0, 0], float("inf"))
    with pytest.raises(ValueError, match="same E"):
        lidar.scan_ranges_batch(world, np.zeros((2, 3)), np.ones((3, 4)), 0.0)
    with pytest.raises(ValueError, match="worlds"):
        lidar.scan_ranges_batch([world, world], np.zeros((3, 3)), np.ones((3, 4)), 0.0)


def test_the_vendors_pattern_refuses_the_grids_ray_layout():
    with pytest.raises(ValueError, match="'mid360' pattern is the vendor's and takes neither"):
        Lidar("mid360", azimuth=(-1.0, 1.0, 0.1))
    assert Lidar("grid", azimuth=(-1.0, 1.0, 0.1)).rays_per_frame > 0
