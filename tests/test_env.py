"""The asynchronous navigation environment through gymnasium's API."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

import asyncnav
from asyncnav.envs.nav import REWARD_TERM_NAMES, ForestNavEnv, ForestNavVectorEnv
from asyncnav.envs.render import BAND
from asyncnav.spec import NAV_DEFAULTS

ENV_ID = "asyncnav/ForestNav-v0"


def forward(n, speed=0.5):
    a = np.zeros((n, 3), np.float32)
    a[:, 0] = speed
    return a


def test_registered_and_passes_gymnasiums_checker():
    env = gym.make(ENV_ID)
    assert isinstance(env.unwrapped, ForestNavEnv)
    check_env(env.unwrapped, skip_render_check=False)
    obs, _ = env.reset(seed=0)
    assert obs["image"].shape == (1, 13, 60) and obs["image"].dtype == np.float32
    assert obs["state"].shape == (17,) and obs["aoi"].shape == (1,)
    env.close()


def test_make_vec_gives_the_native_batch_with_next_step_autoreset():
    venv = gym.make_vec(ENV_ID, num_envs=4, vectorization_mode="vector_entry_point")
    assert isinstance(venv.unwrapped, ForestNavVectorEnv)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, info = venv.reset(seed=3)
    assert obs["image"].shape == (4, 1, 13, 60) and obs["state"].shape == (4, 17)
    assert venv.observation_space.contains(obs)
    venv.close()


def test_initial_state_points_at_the_goal_and_holds_v_des():
    venv = ForestNavVectorEnv(3, seed=0, v_des=2.5)
    obs, info = venv.reset(seed=0)
    for i in range(3):
        start, goal = venv.batch.start_goal(i)
        p_rel = np.asarray(goal) - np.asarray(start)
        # The vehicle starts level, facing the goal: p_rel in the body frame is (|g - s|, 0, 0).
        np.testing.assert_allclose(obs["state"][i, :3], [np.linalg.norm(p_rel), 0, 0], atol=1e-4)
        assert abs(np.linalg.norm(obs["state"][i, 3:7]) - 1) < 1e-6
    np.testing.assert_array_equal(obs["state"][:, 13:16], 0)  # no previous action
    np.testing.assert_allclose(obs["state"][:, 16], 2.5)
    np.testing.assert_array_equal(obs["aoi"], 0)
    assert np.all(obs["image"] <= 10.0) and np.all(obs["image"] >= 0.1)


def test_the_same_seed_reproduces_a_rollout_with_one_or_two_threads():
    def rollout(threads):
        asyncnav.set_num_threads(threads)
        venv = ForestNavVectorEnv(8, seed=5)
        obs, _ = venv.reset(seed=11)
        rng = np.random.default_rng(0)
        out = [obs["image"].copy(), obs["state"].copy()]
        for _ in range(120):
            obs, r, te, tr, _ = venv.step(rng.uniform(-1, 1, (8, 3)).astype(np.float32))
            out += [obs["image"].copy(), obs["state"].copy(), obs["aoi"].copy(), r, te, tr]
        return out

    before = asyncnav.get_num_threads()
    try:
        one, two = rollout(1), rollout(2)
    finally:
        asyncnav.set_num_threads(before)
    for a, b in zip(one, two, strict=True):
        np.testing.assert_array_equal(a, b)


def _snapshot(venv):
    """Everything the env shows of its state: observation, last transition, per-env info
    (positions, outcomes, episode statistics), worlds, starts and goals, the drawn trace."""
    batch = venv.batch
    image, state, aoi = batch.observation()
    snap = {"image": image, "state": state, "aoi": aoi}
    snap.update(zip(("reward", "terminated", "truncated"), batch.transition(), strict=True))
    snap.update({f"info.{k}": np.asarray(v) for k, v in batch.info().items()})
    for i in range(venv.num_envs):
        snap[f"boxes{i}"] = batch.boxes(i)
        snap[f"start_goal{i}"] = np.asarray(batch.start_goal(i))
    snap["trace"] = np.array(venv._trace.points)
    return snap


def _assert_same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_bad_actions_raise_and_change_nothing():
    # Two identical envs, flown the same 37 steps (mid-episode, between async frames); one then
    # meets bad actions. Each must be refused with the state left untouched, so that the next
    # good step of both envs is the same step.
    venv, twin = ForestNavVectorEnv(2, seed=0), ForestNavVectorEnv(2, seed=0)
    venv.reset(seed=0)
    twin.reset(seed=0)
    rng = np.random.default_rng(4)
    for _ in range(37):
        a = rng.uniform(-1, 1, (2, 3)).astype(np.float32)
        venv.step(a)
        twin.step(a)
    before = _snapshot(venv)
    _assert_same(before, _snapshot(twin))
    nan_in_one_env = forward(2)
    nan_in_one_env[1, 2] = np.nan
    inf = forward(2)
    inf[0, 0] = np.inf
    bad = [
        (np.zeros((2, 2), np.float32), r"actions must be \(2, 3\)"),
        (np.zeros((3, 3), np.float32), r"actions must be \(2, 3\)"),
        (np.zeros(3, np.float32), r"actions must be \(2, 3\)"),
        (nan_in_one_env, "actions must be finite"),
        (inf, "actions must be finite"),
    ]
    for action, message in bad:
        with pytest.raises(ValueError, match=message):
            venv.step(action)
        _assert_same(_snapshot(venv), before)
    good = rng.uniform(-1, 1, (2, 3)).astype(np.float32)
    got, want = venv.step(good), twin.step(good)
    for k in ("image", "state", "aoi"):
        np.testing.assert_array_equal(got[0][k], want[0][k], err_msg=k)
    for g, w in zip(got[1:4], want[1:4], strict=True):
        np.testing.assert_array_equal(g, w)
    assert got[4].keys() == want[4].keys()
    for k in got[4]:
        np.testing.assert_array_equal(got[4][k], want[4][k], err_msg=k)
    _assert_same(_snapshot(venv), _snapshot(twin))

    env, single_twin = ForestNavEnv(), ForestNavEnv()
    env.reset(seed=0)
    single_twin.reset(seed=0)
    before = _snapshot(env.vector)
    for action in (np.zeros(4, np.float32), np.zeros((1, 3), np.float32)):
        with pytest.raises(ValueError, match=r"action must be \(3,\)"):
            env.step(action)
    with pytest.raises(ValueError, match="action must be finite"):
        env.step(np.array([0.5, np.nan, 0.0], np.float32))
    _assert_same(_snapshot(env.vector), before)
    got, want = env.step(forward(1)[0]), single_twin.step(forward(1)[0])
    np.testing.assert_array_equal(got[0]["state"], want[0]["state"])
    np.testing.assert_array_equal(got[0]["image"], want[0]["image"])
    assert got[1:4] == want[1:4]


def run_until_end(venv, actions, limit=3000):
    for k in range(limit):
        obs, r, te, tr, info = venv.step(actions)
        if te[0] or tr[0]:
            return k, obs, r, te, tr, info
    raise AssertionError("episode did not end")


def test_collision_ends_the_episode_and_next_step_resets():
    venv = ForestNavVectorEnv(1, seed=2, v_des=2.5)
    venv.reset(seed=2)
    # Flying straight at 4 m/s through a 0.2 /m^2 forest hits a prism (or, rarely, gets through).
    k, obs, r, te, tr, info = run_until_end(venv, forward(1, 0.8))
    assert te[0] and not tr[0]
    assert info["outcome"][0] in (1, 2)
    if info["collision"][0]:
        assert info["reward_terms"][0, 4] == -20.0
        assert info["_path_length"][0] and 0 < info["path_length"][0] < 25
    # NEXT_STEP: the following step ignores the action and starts the next episode.
    obs, r, te, tr, info = venv.step(forward(1, 0.8))
    assert r[0] == 0 and not te[0] and not tr[0] and obs["aoi"][0, 0] == 0
    np.testing.assert_array_equal(obs["state"][0, 13:16], 0)


def test_climbing_out_of_the_corridor_is_a_limit_violation():
    venv = ForestNavVectorEnv(1, seed=0, density=0.0)
    venv.reset(seed=0)
    up = np.array([[0.0, 0.0, 1.0]], np.float32)
    k, obs, r, te, tr, info = run_until_end(venv, up)
    assert info["limit"][0] and te[0]
    assert info["position"][0, 2] > 3.9
    assert info["reward_terms"][0, 2] < 0  # the height penalty above z_max = 3 m


def test_flying_sideways_out_of_the_flight_area_is_a_limit_violation():
    # The forest is 16 m wide, the flight area 10 m: leaving |y - y_goal| <= 5 m ends the
    # episode although prisms stand beyond, so no pilot can fly round the forest.
    venv = ForestNavVectorEnv(1, seed=0, density=0.0, lateral=0.0)
    venv.reset(seed=0)
    left = np.array([[0.0, 0.4, 0.0]], np.float32)
    k, obs, r, te, tr, info = run_until_end(venv, left)
    assert info["limit"][0] and te[0] and not info["collision"][0]
    assert 5.0 < abs(info["position"][0, 1]) < 5.2
    narrow = ForestNavVectorEnv(1, seed=0, density=0.0, lateral=0.0, flight_half_width=2.0)
    narrow.reset(seed=0)
    k, obs, r, te, tr, info = run_until_end(narrow, left)
    assert info["limit"][0] and 2.0 < abs(info["position"][0, 1]) < 2.2


def test_the_forest_is_wider_than_the_flight_area():
    venv = ForestNavVectorEnv(1, seed=3)
    venv.reset(seed=3)
    boxes = venv.batch.boxes(0)
    goal_y = venv.batch.start_goal(0)[1][1]
    # 0.2 /m^2 over 20 x 16 m, and prisms beyond the band's limits (goal y +- 5 m) on both sides.
    assert len(boxes) == round(0.2 * 20 * 16)
    assert boxes[:, 1].max() > goal_y + 5.3 and boxes[:, 1].min() < goal_y - 5.3


def test_hovering_times_out_as_truncation():
    venv = ForestNavVectorEnv(1, seed=0, density=0.0, v_des=4.0)
    venv.reset(seed=0)
    k, obs, r, te, tr, info = run_until_end(venv, np.zeros((1, 3), np.float32))
    assert tr[0] and not te[0] and info["timeout"][0]
    # Time limit = 2 x 20 m / 4 m/s + 2 s = 12 s = 1200 control steps.
    assert k + 1 == 1200
    assert info["duration"][0] == pytest.approx(12.0, abs=1e-3)


def test_flying_to_the_goal_in_an_empty_world_succeeds():
    venv = ForestNavVectorEnv(1, seed=4, density=0.0, v_des=2.0)
    obs, _ = venv.reset(seed=4)
    for _ in range(3000):
        p_rel = obs["state"][:, :3]
        # Steer along the body-frame goal direction at 2 m/s (body ~ heading frame when level).
        a = np.clip(p_rel / np.linalg.norm(p_rel, axis=1, keepdims=True) * 2.0 / 5.0, -1, 1)
        a[:, 2] = np.clip(p_rel[:, 2], -0.4, 0.4)
        obs, r, te, tr, info = venv.step(a.astype(np.float32))
        if te[0] or tr[0]:
            break
    assert info["success"][0], info["outcome"]
    assert info["reward_terms"][0, 4] == 20.0
    assert info["mean_speed"][0] == pytest.approx(2.0, abs=0.5)
    assert 19.0 < info["path_length"][0] < 24.0


def test_timing_modes_give_their_ages():
    ages, new_frames = {}, {}
    for timing in ("ideal", "async", "sync"):
        venv = ForestNavVectorEnv(16, seed=1, timing=timing, density=0.0)
        venv.reset(seed=1)
        seen, fresh = [], []
        for _ in range(60):
            obs, _, _, _, info = venv.step(np.zeros((16, 3), np.float32))
            seen.append(obs["aoi"][:, 0].copy())
            fresh.append(info["new_frame"].copy())
        ages[timing] = np.concatenate(seen)
        new_frames[timing] = np.concatenate(fresh)
    np.testing.assert_array_equal(ages["ideal"], 0)
    assert new_frames["ideal"].all()
    # Async 10 Hz: about one new frame every 10 steps per env.
    assert 0.07 < new_frames["async"][16 * 15 :].mean() < 0.13
    a = ages["async"][16 * 15 :]  # after the first frame of every env
    assert a.min() >= 0.0 and a.max() <= 0.13 + 1e-6
    assert 0.04 < a.mean() < 0.09  # about half a period plus the mean latency
    # Sync: one step is one 10 Hz period; the frame is 30 ms old at every decision.
    np.testing.assert_allclose(ages["sync"], 0.03, atol=1e-6)


def test_sync_step_covers_a_perception_period():
    venv = ForestNavVectorEnv(1, seed=0, timing="sync", density=0.0, v_des=4.0)
    venv.reset(seed=0)
    k, *_, info = run_until_end(venv, np.zeros((1, 3), np.float32))
    assert k + 1 == 120  # 12 s at one decision per 0.1 s


def test_reward_terms_sum_to_the_reward():
    # Default weights: 0.1 per dense term; terminal rewards unweighted.
    venv = ForestNavVectorEnv(8, seed=0)
    venv.reset(seed=0)
    for _ in range(50):
        obs, r, te, tr, info = venv.step(forward(8, 0.4))
        terms = info["reward_terms"]
        expected = 0.1 * terms[:, :4].sum(axis=1) + terms[:, 4]
        np.testing.assert_allclose(expected, r, rtol=1e-5, atol=1e-6)
    assert len(REWARD_TERM_NAMES) == info["reward_terms"].shape[1]


def test_rgb_array_render():
    env = ForestNavEnv(render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(20):
        env.step(np.array([0.3, 0.0, 0.0], np.float32))
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) >= 4  # background, prisms, vehicle, path
    # The picture spans the whole forest (16 m wide: 9 m either side at 20 px/m) and draws the
    # flight area's edges, 5 m either side of the goal's y.
    assert frame.shape[0] == 2 * 9 * 20
    assert (frame == BAND).all(-1).any(axis=1).sum() >= 2


def test_bad_configuration_raises():
    with pytest.raises(ValueError, match=r"\(timing\) must be"):
        ForestNavVectorEnv(1, timing="fast")
    with pytest.raises(ValueError, match="perception_hz"):
        ForestNavVectorEnv(1, perception_hz=0.0)
    with pytest.raises(ValueError, match=r"\(lidar\) must be"):
        ForestNavVectorEnv(1, lidar="velodyne")
    with pytest.raises(ValueError, match="num_envs"):
        ForestNavVectorEnv(0)
    with pytest.raises(ValueError, match=r"\(latency_distribution\) must be"):
        ForestNavVectorEnv(1, latency_distribution="poisson")
    with pytest.raises(ValueError, match=r"lateral.*must be < flight_half_width / 2"):
        ForestNavVectorEnv(1, lateral=2.0, flight_half_width=3.5)


def test_normal_latency_keeps_the_age_in_its_bounds():
    venv = ForestNavVectorEnv(16, seed=2, latency_distribution="normal", density=0.0)
    venv.reset(seed=2)
    ages = []
    for _ in range(80):
        obs, *_ = venv.step(np.zeros((16, 3), np.float32))
        ages.append(obs["aoi"][:, 0].copy())
    a = np.concatenate(ages[15:])
    assert a.max() <= 0.13 + 1e-6 and 0.04 < a.mean() < 0.09


def test_the_scan_drawn_lands_on_the_prisms():
    from asyncnav.envs.nav import scan_points_world

    venv = ForestNavVectorEnv(1, seed=6, density=0.4)
    obs, info = venv.reset(seed=6)
    pts = scan_points_world(obs["image"][0, 0], info["position"][0], obs["state"][0, 3:7])
    assert len(pts) > 10
    world = asyncnav.World.from_boxes(venv.batch.boxes(0))
    # Pixel centres are up to half a pixel (2.5 deg) off the ray that hit: within 0.45 m at 10 m.
    assert np.median(world.distance(pts.astype(np.float32))) < 0.1
    assert np.all(world.distance(pts.astype(np.float32)) < 0.5)


def test_the_lidar_offset_moves_where_the_rays_start():
    """With the grid LiDAR every return lies exactly along its pixel's centre: placed from the
    body's position plus the rotated offset it lies on a prism; from the body's position, not."""
    from asyncnav.envs.nav import scan_points_world
    from asyncnav.geometry import rotate_vectors

    offset = np.array([0.3, -0.2, 0.25])
    venv = ForestNavVectorEnv(1, seed=6, density=0.4, lidar="grid", lidar_offset=tuple(offset))
    obs, info = venv.reset(seed=6)
    quaternion = obs["state"][0, 3:7].astype(np.float64)
    mount = rotate_vectors(quaternion[None], offset[None])[0]
    world = asyncnav.World.from_boxes(venv.batch.boxes(0))
    image = obs["image"][0, 0]
    on_mount = scan_points_world(image, info["position"][0] + mount, quaternion)
    at_body = scan_points_world(image, info["position"][0], quaternion)
    assert len(on_mount) > 10
    assert np.abs(world.distance(on_mount.astype(np.float32))).max() < 1e-3
    assert np.median(np.abs(world.distance(at_body.astype(np.float32)))) > 0.05
    assert NAV_DEFAULTS["lidar_offset"] == (0.0, 0.0, 0.0)  # the body origin by default


def test_reward_weights_and_terminal_rewards_are_configurable():
    venv = ForestNavVectorEnv(
        4, seed=0, reward_weights=(2.0, 0.5, 1.0, 1.0), terminal_rewards=(5.0, -50.0, -1.0)
    )
    venv.reset(seed=0)
    for _ in range(300):
        obs, r, te, tr, info = venv.step(forward(4, 0.9))
        terms = info["reward_terms"]
        expected = terms @ np.array([2.0, 0.5, 1.0, 1.0, 1.0], np.float32)
        np.testing.assert_allclose(r, expected, rtol=1e-5, atol=1e-4)
        if info["collision"].any():
            assert np.all(terms[info["collision"], 4] == -50.0)
    # Lists (as JSON configs give them) work like tuples.
    as_lists = ForestNavVectorEnv(
        1, seed=0, latency=[0.01, 0.02], terminal_rewards=[5.0, -50.0, -1.0]
    )
    as_lists.close()
    with pytest.raises(ValueError, match=r"reward_weights\) must be finite"):
        ForestNavVectorEnv(1, reward_weights=(float("nan"), 1.0, 1.0, 1.0))


def test_a_density_range_is_drawn_per_episode_and_a_fixed_one_deals_the_same_worlds():
    area = NAV_DEFAULTS["path_length"] * NAV_DEFAULTS["width"]
    env = ForestNavVectorEnv(64, seed=8, density=(0.1, 0.3))
    env.reset(seed=8)
    counts = np.array([len(env.batch.boxes(n)) for n in range(64)])
    assert counts.min() >= round(0.1 * area) and counts.max() <= round(0.3 * area)
    assert counts.min() < 0.15 * area and counts.max() > 0.25 * area
    fixed = ForestNavVectorEnv(4, seed=8, density=0.2)
    as_range = ForestNavVectorEnv(4, seed=8, density=(0.2, 0.2))
    fixed.reset(seed=8)
    as_range.reset(seed=8)
    for n in range(4):
        np.testing.assert_array_equal(fixed.batch.boxes(n), as_range.batch.boxes(n))
        assert len(fixed.batch.boxes(n)) == round(0.2 * area)
    with pytest.raises(ValueError, match=r"obstacle density \(density, prisms per m\^2\) must be"):
        ForestNavVectorEnv(1, density=(0.3, 0.1))
