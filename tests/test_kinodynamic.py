"""The kinodynamic planner and its trajectory pieces: curvature and speed profiles against
analytic cases, the elastic band against its clearance guarantee, and flights that keep to
the vehicle's limits through real ForestNav worlds."""

from __future__ import annotations

import numpy as np
import pytest
from band_reference import band_reference

from asyncnav import QuadrotorParams
from asyncnav.envs.nav import ForestNavVectorEnv
from asyncnav.evaluation.evaluate import evaluate
from asyncnav.pilots import KinodynamicPlanner, make_pilot
from asyncnav.pilots.trajectory import (
    ClearanceField,
    curvature,
    resample,
    smooth_path,
    speed_profile,
)


def _disc_field(centre, radius, cell=0.05, size=8.0) -> ClearanceField:
    """The exact clearance of a disc on a square grid round the origin."""
    n = round(size / cell) + 1
    origin = np.array([-size / 2, -size / 2])
    jj, ii = np.meshgrid(np.arange(n), np.arange(n))
    xy = origin + cell * np.stack([jj, ii], axis=-1)
    return ClearanceField(np.linalg.norm(xy - centre, axis=-1) - radius, origin, cell)


@pytest.mark.parametrize("radius", [0.5, 2.0, 7.0])
@pytest.mark.parametrize("baseline", [1, 3])
def test_curvature_of_a_circle_is_one_over_its_radius(radius, baseline):
    angle = np.arange(0, 1.5, 0.1 / radius)
    circle = radius * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    np.testing.assert_allclose(curvature(circle, baseline), 1 / radius, rtol=1e-6)
    line = np.stack([np.linspace(0, 3, 31), np.full(31, 2.0)], axis=1)
    np.testing.assert_allclose(curvature(line, baseline), 0.0, atol=1e-12)


def test_resampling_keeps_the_ends_and_spaces_points_equally():
    polyline = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]])
    out = resample(polyline, 0.1)
    np.testing.assert_allclose(out[[0, -1]], polyline[[0, -1]])
    np.testing.assert_allclose(np.linalg.norm(np.diff(out, axis=0), axis=1), 0.1, atol=0.03)


def test_the_speed_profile_is_the_fastest_within_its_limits():
    spacing, accel = 0.1, 2.0
    limit = np.full(200, 4.0)
    limit[120:130] = 1.0
    v = speed_profile(spacing, limit, accel=accel, start_speed=0.0)
    assert v[0] == 0.0 and (v <= limit + 1e-12).all()
    # No faster than v^2 + 2 a ds allows between neighbours, either way along the path.
    assert (np.abs(np.diff(v**2)) <= 2 * accel * spacing + 1e-9).all()
    # The fastest such profile: from rest it gains exactly sqrt(2 a s) until a limit binds.
    s = spacing * np.arange(200)
    np.testing.assert_allclose(v[:30], np.minimum(np.sqrt(2 * accel * s[:30]), 4.0))
    # Braking for the slow stretch starts exactly where it must: (4^2 - 1^2) / (2 a) ahead.
    before = 120 - round((16 - 1) / (2 * accel) / spacing)
    assert v[before - 1] == pytest.approx(4.0)
    assert v[before + 1] < 4.0


def test_the_elastic_band_straightens_a_path_but_keeps_its_clearance_floor():
    field = _disc_field(np.array([0.0, 0.0]), 1.0)
    # A path that bows round the disc at 1.6 m from its centre (0.6 m clearance).
    angle = np.linspace(np.pi, 0, 60)
    bow = 1.6 * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    path = np.vstack([[-3.0, 0.0], bow, [3.0, 0.0]])
    path = resample(path, 0.1)
    out = smooth_path(path, field, clearance=0.8, floor=0.4, iterations=300)
    length = lambda p: np.linalg.norm(np.diff(p, axis=0), axis=1).sum()  # noqa: E731
    assert length(out) < length(path)
    assert field.at(out).min() >= 0.4 - 1e-9
    np.testing.assert_allclose(out[[0, -1]], path[[0, -1]])
    # Off the disc the band keeps the whole clearance asked for: it pushes points out to it.
    inner = smooth_path(path * 0.8, field, clearance=0.8, floor=0.8, iterations=300)
    assert field.at(inner[1:-1]).min() >= 0.8 - 0.05


def test_the_rust_band_is_the_numpy_band_on_real_forests():
    env = ForestNavVectorEnv(6, seed=21, density=0.3, v_des=4.0)
    env.reset(seed=21)
    planner = KinodynamicPlanner()
    for n in range(6):
        plan = planner._forest_plan(env.batch, n)
        field = ClearanceField(plan.clearance, plan.origin, planner.cell)
        start = np.asarray(env.batch.start_goal(n)[0])
        raw = resample(planner._grid_path(plan, start), 0.1)
        options = dict(clearance=0.65, floor=0.5, iterations=120)
        np.testing.assert_allclose(
            smooth_path(raw, field, **options), band_reference(raw, field, **options), atol=1e-9
        )


def test_the_band_refuses_bad_input_by_name():
    field = _disc_field(np.array([0.0, 0.0]), 1.0)
    path = np.array([[-3.0, 0.0], [0.0, 1.5], [3.0, 0.0]])
    with pytest.raises(ValueError, match=r"points must be \(P, 2\)"):
        smooth_path(path[:, :1], field, clearance=0.5)
    with pytest.raises(ValueError, match="path holds non-finite values"):
        smooth_path(np.array([[0.0, np.nan]] * 3), field, clearance=0.5)
    with pytest.raises(ValueError, match="clearance, floor and smoothing must be finite"):
        smooth_path(path, field, clearance=float("inf"))


def test_the_clearance_field_reads_a_distance_and_its_gradient():
    field = _disc_field(np.array([1.0, -0.5]), 0.5)
    points = np.array([[3.0, -0.5], [1.0, 2.0], [-1.0, 1.0]])
    exact = np.linalg.norm(points - [1.0, -0.5], axis=1) - 0.5
    np.testing.assert_allclose(field.at(points), exact, atol=2e-3)
    away = (points - [1.0, -0.5]) / np.linalg.norm(points - [1.0, -0.5], axis=1)[:, None]
    np.testing.assert_allclose(field.gradient(points), away, atol=0.02)


def test_the_trajectory_keeps_the_vehicles_acceleration_bound():
    env = ForestNavVectorEnv(4, seed=3, density=0.25, v_des=4.0)
    env.reset(seed=3)
    planner = KinodynamicPlanner()
    a_bound = planner.accel_fraction * 9.81 * np.tan(env.vehicle.max_tilt)
    for n in range(4):
        plan = planner._forest_plan(env.batch, n)
        start = np.asarray(env.batch.start_goal(n)[0])
        points, velocity, acceleration = planner.trajectory(plan, start, 0.0, 4.0, env.vehicle)
        speed = np.linalg.norm(velocity, axis=1)
        assert speed.max() <= 4.0 + 1e-9 and speed[0] == 0.0
        assert np.linalg.norm(acceleration, axis=1).max() <= a_bound + 1e-6
        # Round bends the lateral acceleration v^2 kappa stays within the bound too.
        kappa = curvature(points, planner.curvature_baseline)
        assert (speed**2 * kappa).max() <= a_bound * (1 + 1e-6)
        assert np.linalg.norm(points[-1] - plan.goal[:2]) < 1e-9


def test_a_gentler_vehicle_gets_a_slower_trajectory():
    env = ForestNavVectorEnv(1, seed=5, density=0.3, v_des=4.0)
    env.reset(seed=5)
    planner = KinodynamicPlanner()
    plan = planner._forest_plan(env.batch, 0)
    start = np.asarray(env.batch.start_goal(0)[0])

    def duration(vehicle):
        points, velocity, _ = planner.trajectory(plan, start, 0.0, 4.0, vehicle)
        speed = np.maximum(np.linalg.norm(velocity, axis=1), 1e-3)
        return np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1) / speed[1:])

    assert duration(QuadrotorParams(max_tilt=np.radians(15))) > duration(env.vehicle)


def test_the_kinodynamic_planner_is_a_scripted_pilot_by_name():
    assert isinstance(make_pilot("kinodynamic"), KinodynamicPlanner)


def test_the_kinodynamic_planner_flies_dense_forests_fast():
    result = evaluate(
        KinodynamicPlanner(), trials=24, seed=11, num_envs=24, density=0.25, speed=3.0
    )
    # About 1 % of such worlds fail (BENCHMARKS.md): 24 leave room for two.
    assert result["success_rate"] >= 22 / 24
    assert result["mean_speed"] > 2.5


def test_rotate_vectors_is_the_rotation_matrix_of_each_quaternion():
    from asyncnav.geometry import quaternion_matrix, rotate_vectors

    rng = np.random.default_rng(4)
    q = rng.normal(size=(16, 4))
    v = rng.normal(size=(16, 3))
    want = np.stack([quaternion_matrix(a) @ b for a, b in zip(q, v, strict=True)])
    np.testing.assert_allclose(rotate_vectors(q, v), want, atol=1e-12)


def test_an_elastic_band_of_more_passes_than_a_call_may_hold_is_refused():
    field = _disc_field(np.array([0.0, 0.0]), 1.0)
    path = resample(np.array([[-3.0, 2.0], [3.0, 2.0]]), 0.1)
    with pytest.raises(ValueError, match="iterations must be <= 100000"):
        smooth_path(path, field, clearance=0.8, iterations=10**12)
