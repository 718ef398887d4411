"""asyncnav.pillarize against the independent float64 reference, and its error behaviour."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import asyncnav

from pillar_reference import edge_distance, pillarize_reference

GRIDS = [
    asyncnav.PillarGrid(),
    asyncnav.PillarGrid(
        theta_min=-math.pi,
        theta_max=math.pi,
        dtheta=math.pi / 90,
        phi_min=0.0,
        phi_max=math.pi,
        dphi=math.pi / 45,
        r_min=0.0,
        r_max=30.0,
    ),
    asyncnav.PillarGrid(
        theta_min=-0.3,
        theta_max=2.9,
        dtheta=0.013,
        phi_min=1.2,
        phi_max=2.0,
        dphi=0.04,
        r_min=1.0,
        r_max=5.0,
    ),
]


def random_cloud(rng, n, scale=12.0):
    return rng.uniform(-scale, scale, size=(n, 3)).astype(np.float32)


# --- the grid ---------------------------------------------------------------------------------


def test_default_grid_is_the_papers():
    g = asyncnav.PillarGrid()
    assert g.shape == (13, 60) == (g.n_phi, g.n_theta)
    assert g.theta_min == -math.pi / 2 and g.theta_max == math.pi / 2
    assert g.dtheta == math.pi / 60 and g.dphi == math.pi / 36
    assert g.phi_min == math.radians(35) and g.phi_max == math.radians(100)
    assert (g.r_min, g.r_max) == (0.1, 10.0)
    assert "Mid-360" in asyncnav.PillarGrid.__doc__


def test_bin_count_rule():
    g = asyncnav.PillarGrid(
        theta_min=0.0, theta_max=1.0, dtheta=0.1, phi_min=0.0, phi_max=0.35, dphi=0.1
    )
    assert g.shape == (math.floor(0.35 / 0.1 + 1e-9), math.floor(1.0 / 0.1 + 1e-9)) == (3, 10)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"dtheta": 0.0},
        {"dtheta": -0.1},
        {"dphi": 0.0},
        {"theta_min": 1.0, "theta_max": 0.5},
        {"theta_min": -4.0, "theta_max": 4.0},
        {"phi_min": 1.0, "phi_max": 0.5},
        {"phi_min": -0.1},
        {"phi_max": 3.5},
        {"r_min": 10.0, "r_max": 5.0},
        {"r_min": 5.0, "r_max": 5.0},
        {"r_min": -1.0},
        {"r_max": float("nan")},
        {"theta_min": float("-inf")},
        {"dphi": float("inf")},
        {"dtheta": 10.0},
    ],
)
def test_bad_grids_raise_value_error(kwargs):
    with pytest.raises(ValueError, match="pillar grid"):
        asyncnav.PillarGrid(**kwargs)


def test_grid_is_keyword_only_comparable_and_picklable():
    with pytest.raises(TypeError):
        asyncnav.PillarGrid(-1.0, 1.0)  # type: ignore[misc]
    g = GRIDS[2]
    assert pickle.loads(pickle.dumps(g)) == g
    assert g != asyncnav.PillarGrid()
    assert "shape (20, 246)" in repr(g)


# --- parity with the reference ----------------------------------------------------------------


@pytest.mark.parametrize("grid", GRIDS, ids=["default", "full-sphere", "odd"])
@pytest.mark.parametrize("n", [1, 17, 1000, 20_000])
def test_random_clouds_equal_the_reference(grid, n):
    rng = np.random.default_rng(n)
    pts = random_cloud(rng, n)
    np.testing.assert_array_equal(asyncnav.pillarize(pts, grid), pillarize_reference(pts, grid))
    np.testing.assert_array_equal(grid.pillarize(pts), pillarize_reference(pts, grid))


def test_200k_points_equal_the_reference():
    rng = np.random.default_rng(7)
    pts = random_cloud(rng, 200_000, scale=30.0)
    got = asyncnav.pillarize(pts)
    assert got.dtype == np.float32 and got.shape == (13, 60)
    np.testing.assert_array_equal(got, pillarize_reference(pts, asyncnav.PillarGrid()))


def adversarial_points(grid):
    """Points on bin edges, the axes, r_min, behind the sensor, straight up/down, NaN/inf."""
    rows = []
    for i in range(grid.n_theta + 1):
        for j in range(grid.n_phi + 1):
            theta = grid.theta_min + i * grid.dtheta
            phi = grid.phi_min + j * grid.dphi
            for r in (grid.r_min, 1.0, grid.r_max, 2 * grid.r_max):
                rows.append(
                    [
                        r * math.sin(phi) * math.cos(theta),
                        r * math.sin(phi) * math.sin(theta),
                        r * math.cos(phi),
                    ]
                )
    nan, inf = float("nan"), float("inf")
    rows += [
        [1, 0, 0],
        [0, 1, 0],
        [0, -1, 0],
        [-1, 0, 0],
        [-1, -0.0, 0],
        [-0.0, -0.0, 1],
        [0, 0, 1],
        [0, 0, -1],
        [0, 0, 0],
        [grid.r_min, 0, 0],
        [grid.r_min * 0.999, 0, 0],
        [-3, 0.5, 0.2],
        [-3, -0.5, 0.2],
        [nan, 1, 0],
        [1, nan, 0],
        [1, 0, nan],
        [inf, 0, 0],
        [0, -inf, 0],
        [0, 0, inf],
        [1e30, 1e30, -1e30],
        [3e38, 1, -3e38],
        [1e-30, 1e-30, 0.5],
    ]
    return np.array(rows, dtype=np.float32)


@pytest.mark.parametrize("grid", GRIDS, ids=["default", "full-sphere", "odd"])
def test_adversarial_points_equal_the_reference(grid):
    pts = adversarial_points(grid)
    np.testing.assert_array_equal(grid.pillarize(pts), pillarize_reference(pts, grid))
    # One at a time too, so that no point hides behind a nearer one in its bin.
    for p in pts:
        np.testing.assert_array_equal(grid.pillarize(p[None]), pillarize_reference(p[None], grid))


def test_pillarize_is_exact_for_points_near_bin_edges():
    # The kernel bins exactly as the float64 reference does, also for points within a few
    # 1e-5 rad of a bin edge, where its fast float32 angle could fall on the wrong side and it
    # re-bins with the exact formula: the clouds concentrate there (median distance to an edge
    # < 1e-4 rad) to exercise that path.
    grid = asyncnav.PillarGrid()
    rng = np.random.default_rng(3)
    n = 50_000
    theta = grid.theta_min + grid.dtheta * (rng.integers(0, 61, n) + rng.normal(0, 2e-5, n))
    phi = grid.phi_min + grid.dphi * (rng.integers(0, 14, n) + rng.normal(0, 2e-5, n))
    r = rng.uniform(0.05, 12, n)
    pts = np.stack(
        [r * np.sin(phi) * np.cos(theta), r * np.sin(phi) * np.sin(theta), r * np.cos(phi)], axis=1
    ).astype(np.float32)
    assert np.median(edge_distance(pts, grid)) < 1e-4
    np.testing.assert_array_equal(grid.pillarize(pts), pillarize_reference(pts, grid))


def test_pixels_are_min_range_capped_at_r_max():
    # Three points in the bin straight ahead (row 11, column 30), one beyond r_max elsewhere.
    pts = np.array(
        [[3.0, 0.01, 0.0], [2.0, 0.01, 0.0], [5.0, 0.02, 0.0], [0.0, 50.0, 0.0]], dtype=np.float32
    )
    img = asyncnav.pillarize(pts)
    assert img[11, 30] == np.float32(math.hypot(2.0, 0.01))
    assert img[11, 59] == 10.0  # the 50 m point, capped
    assert np.count_nonzero(img < 10.0) == 1


# --- input conversion and errors --------------------------------------------------------------


def test_input_types_are_converted():
    rng = np.random.default_rng(11)
    pts = random_cloud(rng, 500)
    expected = pillarize_reference(pts, asyncnav.PillarGrid())
    wide = np.hstack([pts, rng.normal(size=(500, 2)).astype(np.float32)])
    variants = [
        pts.astype(np.float64),
        np.asfortranarray(pts),
        wide,  # intensity and ring columns are ignored
        wide[:, :3],  # a strided view
        pts.tolist(),
        pts[::-1],  # a negative-stride view (same image: order does not matter)
    ]
    for v in variants:
        np.testing.assert_array_equal(asyncnav.pillarize(v), expected)
    ints = np.array([[1, 0, 0], [3, 1, 0], [0, -2, 0]], dtype=np.int32)
    np.testing.assert_array_equal(
        asyncnav.pillarize(ints), pillarize_reference(ints, asyncnav.PillarGrid())
    )


def test_empty_cloud_is_all_r_max():
    # An empty list is 1-D for numpy and is rejected below; a (0, C) array is an empty cloud.
    for empty in (np.zeros((0, 3), np.float32), np.zeros((0, 5))):
        img = asyncnav.pillarize(empty)
        assert img.shape == (13, 60) and np.all(img == 10.0)


@pytest.mark.parametrize(
    "bad, shape",
    [
        (np.zeros(6, np.float32), "(6,)"),
        (np.zeros((5, 2), np.float32), "(5, 2)"),
        (np.zeros((2, 5, 3), np.float32), "(2, 5, 3)"),
        ([], "(0,)"),
        (np.float32(1.0), "()"),
    ],
)
def test_bad_shapes_raise_value_error_naming_the_expected_shape(bad, shape):
    with pytest.raises(ValueError, match=r"points must be \(N, C\) with C >= 3") as info:
        asyncnav.pillarize(bad)
    assert f"got shape {shape}" in str(info.value)


@pytest.mark.parametrize(
    "bad",
    [
        [["a", "b", "c"]],
        np.array([[1 + 2j, 0, 0]]),
        np.array([[None, 1, 2]], dtype=object),
        None,
        "points",
    ],
)
def test_non_numeric_input_raises_type_error(bad):
    with pytest.raises(TypeError, match="numeric"):
        asyncnav.pillarize(bad)


def test_grid_argument_must_be_a_grid():
    with pytest.raises(TypeError):
        asyncnav.pillarize(np.zeros((1, 3), np.float32), grid="default")


# --- batch ------------------------------------------------------------------------------------


def test_batch_equals_one_by_one():
    rng = np.random.default_rng(5)
    grid = GRIDS[1]
    clouds = [random_cloud(rng, n) for n in (0, 1, 300, 5000, 20_000)]
    clouds.append(random_cloud(rng, 40).astype(np.float64).tolist())
    out = grid.pillarize_batch(clouds)
    assert out.shape == (len(clouds), *grid.shape) and out.dtype == np.float32
    for b, c in enumerate(clouds):
        np.testing.assert_array_equal(out[b], pillarize_reference(c, grid))
    stacked = np.stack([random_cloud(rng, 1000) for _ in range(4)])
    np.testing.assert_array_equal(
        grid.pillarize_batch(stacked), np.stack([grid.pillarize(c) for c in stacked])
    )
    assert grid.pillarize_batch([]).shape == (0, *grid.shape)


def test_batch_errors_name_the_cloud():
    grid = asyncnav.PillarGrid()
    with pytest.raises(ValueError, match=r"clouds\[1\] must be \(N, C\)"):
        grid.pillarize_batch([np.zeros((3, 3)), np.zeros((3, 2))])
    with pytest.raises(TypeError):
        grid.pillarize_batch(5)


def test_batch_is_the_same_with_one_or_two_threads():
    rng = np.random.default_rng(9)
    clouds = [random_cloud(rng, 3000) for _ in range(16)]
    before = asyncnav.get_num_threads()
    try:
        asyncnav.set_num_threads(1)
        assert asyncnav.get_num_threads() == 1
        one = asyncnav.PillarGrid().pillarize_batch(clouds)
        asyncnav.set_num_threads(2)
        two = asyncnav.PillarGrid().pillarize_batch(clouds)
    finally:
        asyncnav.set_num_threads(before)
    np.testing.assert_array_equal(one, two)
    with pytest.raises(ValueError, match="num_threads"):
        asyncnav.set_num_threads(0)


# --- properties -------------------------------------------------------------------------------

coords = st.floats(min_value=-20, max_value=20, allow_nan=False, width=32)
clouds = hnp.arrays(np.float32, st.tuples(st.integers(0, 60), st.just(3)), elements=coords)


@settings(max_examples=150, deadline=None)
@given(clouds, st.randoms(use_true_random=False))
def test_permutation_invariance(pts, rnd):
    perm = list(range(len(pts)))
    rnd.shuffle(perm)
    np.testing.assert_array_equal(asyncnav.pillarize(pts), asyncnav.pillarize(pts[perm]))


@settings(max_examples=150, deadline=None)
@given(clouds, hnp.arrays(np.float32, (1, 3), elements=coords))
def test_adding_a_point_never_raises_a_pixel(pts, extra):
    before = asyncnav.pillarize(pts)
    after = asyncnav.pillarize(np.vstack([pts, extra]))
    assert np.all(after <= before)
    assert np.count_nonzero(after != before) <= 1


@settings(max_examples=100, deadline=None)
@given(clouds, st.integers(1, 4), st.floats(width=32))
def test_extra_columns_change_nothing(pts, k, fill):
    wide = np.hstack([pts, np.full((len(pts), k), fill, np.float32)])
    np.testing.assert_array_equal(asyncnav.pillarize(wide), asyncnav.pillarize(pts))


@settings(max_examples=150, deadline=None)
@given(clouds)
def test_property_clouds_equal_the_reference(pts):
    np.testing.assert_array_equal(
        asyncnav.pillarize(pts), pillarize_reference(pts, asyncnav.PillarGrid())
    )


# --- the pillarizer bound to ray directions ---------------------------------------------------


def test_ray_pillarizer_bins_directions_and_takes_ranges():
    rng = np.random.default_rng(2)
    grid = asyncnav.PillarGrid()
    dirs = rng.normal(size=(5000, 3)).astype(np.float32)
    ranges = rng.uniform(0.0, 15.0, 5000).astype(np.float32)
    ranges[::9] = np.inf
    ranges[1::13] = np.nan
    rp = asyncnav.RayPillarizer(dirs, grid)
    assert rp.num_rays == 5000 and rp.grid == grid
    unit = dirs.astype(np.float64) / np.linalg.norm(dirs.astype(np.float64), axis=1, keepdims=True)
    # Reference: the point at distance 1 along each unit direction fixes the bin.
    in_view = pillarize_reference(unit, asyncnav.PillarGrid(r_min=0.0, r_max=10.0))
    assert (in_view < 10).sum() > 0
    img = rp.image(ranges)
    expected = np.full(grid.shape, grid.r_max, np.float32)
    d = unit
    theta = np.arctan2(d[:, 1], d[:, 0])
    phi = np.arccos(d[:, 2] / np.sqrt((d * d).sum(1)))
    col = np.floor((theta - grid.theta_min) / grid.dtheta)
    row = np.floor((phi - grid.phi_min) / grid.dphi)
    ok = (col >= 0) & (col < 60) & (row >= 0) & (row < 13)
    np.testing.assert_array_equal(rp.rays_in_view, np.flatnonzero(ok))
    with np.errstate(invalid="ignore"):
        ok &= ranges >= grid.r_min
    for k in np.flatnonzero(ok):
        i, j = int(row[k]), int(col[k])
        expected[i, j] = min(expected[i, j], ranges[k])
    np.testing.assert_array_equal(img, expected)
    with pytest.raises(ValueError, match="ranges must have length 5000"):
        rp.image(ranges[:-1])
    with pytest.raises(ValueError, match="direction 1 must be finite and non-zero"):
        asyncnav.RayPillarizer([[1, 0, 0], [0, 0, 0]])
    with pytest.raises(ValueError, match=r"directions must be \(R, 3\)"):
        asyncnav.RayPillarizer(np.zeros((4, 4)))


def test_the_gil_is_released_while_the_kernel_runs():
    import threading
    import time

    pts = random_cloud(np.random.default_rng(0), 3_000_000)
    window = {}
    ticks = []

    def call():
        window["start"] = time.perf_counter()
        asyncnav.pillarize(pts)
        window["end"] = time.perf_counter()

    worker = threading.Thread(target=call)
    worker.start()
    while worker.is_alive():
        ticks.append(time.perf_counter())
    worker.join()
    # With the GIL held for the whole call this thread could not tick inside the window.
    inside = [t for t in ticks if window["start"] + 1e-3 < t < window["end"] - 1e-3]
    assert window["end"] - window["start"] > 3e-3
    assert len(inside) > 10


def test_a_grid_of_more_bins_than_an_image_can_hold_is_refused():
    with pytest.raises(ValueError, match="the grid is too large"):
        asyncnav.PillarGrid(dtheta=1e-5, dphi=1e-5)
