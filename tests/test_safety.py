"""The safety shield: its pieces against brute force and the simulator, and its behaviour."""

import math
import pickle

import numpy as np
import pytest
from shield_reference import clearance, predict_paths, record_shielded_flights, shield_filter

import asyncnav
from asyncnav.envs.nav import ForestNavVectorEnv
from asyncnav.evaluation.evaluate import evaluate
from asyncnav.safety import SafetyShield
from asyncnav.spec import STATE

N_PHI, N_THETA, R_MAX = 13, 60, 10.0
THETA = -math.pi / 2 + (np.arange(N_THETA) + 0.5) * math.pi / 60


def observation(n=1, speed=0.0, lateral=0.0):
    """ForestNav-shaped (image, state, aoi): an empty view, level, yaw 0, flying +x at speed,
    at y - y_goal = lateral, the goal 20 m ahead."""
    image = np.full((n, 1, N_PHI, N_THETA), R_MAX, dtype=np.float32)
    state = np.zeros((n, 17), dtype=np.float32)
    state[:, 0], state[:, 1] = 20.0, -lateral  # p_rel: the goal in the body frame
    state[:, 3] = 1.0  # q = identity, scalar first
    state[:, 7] = speed
    state[:, 16] = 2.5
    return image, state, np.zeros(n, dtype=np.float32)


def put_return(image, azimuth, r):
    """Put a return at range r (m) in the column nearest ``azimuth`` (rad), in every row."""
    column = int(np.argmin(np.abs(THETA - azimuth)))
    image[:, 0, :, column] = np.minimum(image[:, 0, :, column], r)


def brute_force_clearance(path, points):
    """Least distance from any of a path's positions (T, 2) to any point (M, 2), by loops."""
    return min(math.dist(p, q) for p in path for q in points)


def test_an_empty_view_passes_every_action_unchanged():
    rng = np.random.default_rng(0)
    image, state, aoi = observation(32, speed=2.5)
    action = rng.uniform(-1, 1, (32, 3)).astype(np.float32)
    out, overridden = SafetyShield(half_width=None).filter(action, image, state, aoi)
    assert not overridden.any()
    np.testing.assert_array_equal(out, action)


def test_the_references_clearance_matches_brute_force():
    rng = np.random.default_rng(1)
    paths = rng.uniform(-2, 2, (3, 4, 16, 2))
    points = rng.uniform(-3, 3, (3, 7, 2))
    got = clearance(SafetyShield(), paths, points)
    for b in range(3):
        for k in range(4):
            assert got[b, k] == pytest.approx(brute_force_clearance(paths[b, k], points[b]))


def test_the_band_edge_counts_as_an_obstacle():
    shield = SafetyShield(half_width=5.0)
    # One path along +y in the heading frame from y - y_goal = 4.0: it reaches y = 4.8.
    path = np.zeros((1, 1, 16, 2))
    path[0, 0, :, 1] = np.linspace(0.05, 0.8, 16)
    far = np.full((1, 1, 2), 1e6)
    for yaw, expected in ((0.0, 0.2), (math.pi / 2, 1.0)):  # yaw 90 deg: +y of heading is -x
        got = clearance(shield, path, far, np.array([4.0]), np.array([yaw]))
        assert got[0, 0] == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize("command", [(0.0, 0.5), (0.5, 0.0), (0.25, 0.25), (0.0, -0.5)])
def test_the_tracking_model_follows_the_simulator(command):
    """From steady flight at 2.5 m/s, a new command: the model's path (0.8 s) within 0.2 m of
    the one the simulator's Lee controller flies (fitted to within 0.15 m on these)."""
    env = ForestNavVectorEnv(1, seed=3, density=0.0)
    obs, _ = env.reset(seed=3)
    for _ in range(150):
        obs, *_ = env.step(np.array([[0.5, 0.0, 0.0]], np.float32))
    shield = SafetyShield()
    v0 = obs["state"][:, 7:9].astype(np.float64)
    predicted = predict_paths(shield, v0, np.array([[command]]) * 5.0)[0, 0]
    flown, p = [], np.zeros(2)
    for t in range(80):
        obs, *_ = env.step(np.array([[command[0], command[1], 0.0]], np.float32))
        p = p + obs["state"][0, 7:9] * env.batch.control_dt
        if (t + 1) % 5 == 0:
            flown.append(p.copy())
    env.close()
    assert np.abs(np.array(flown) - predicted).max() < 0.2


def test_an_obstacle_ahead_turns_the_command_onto_a_safe_path():
    shield = SafetyShield(half_width=None)
    image, state, aoi = observation(speed=2.5)
    put_return(image, 0.0, 1.6)
    action = np.array([[0.5, 0.0, 0.1]], np.float32)  # straight at it, 2.5 m/s
    out, overridden = shield.filter(action, image, state, aoi)
    assert overridden[0]
    assert out[0, 2] == action[0, 2]  # the vertical command is the policy's
    points = np.array([[1.6 * math.cos(THETA[29]), 1.6 * math.sin(THETA[29])]])
    chosen = out[:, :2].astype(np.float64) * 5.0
    path = predict_paths(shield, state[:, 7:9].astype(np.float64), chosen[:, None])[0, 0]
    assert brute_force_clearance(path, points) >= shield.radius
    # The same return 8 m away is beyond the horizon's reach: the action passes.
    image, state, aoi = observation(speed=2.5)
    put_return(image, 0.0, 8.0)
    out, overridden = shield.filter(action, image, state, aoi)
    assert not overridden[0] and np.array_equal(out, action)


def test_the_frame_is_moved_by_the_flight_since_it_was_taken():
    """A return 2.7 m ahead is out of reach of 0.8 s at 2.5 m/s (2 m) in a fresh frame, but
    seen 0.25 s ago it is now about 2.1 m ahead."""
    shield = SafetyShield(half_width=None)
    image, state, _ = observation(speed=2.5)
    put_return(image, 0.0, 2.7)
    action = np.array([[0.5, 0.0, 0.0]], np.float32)
    fresh = shield.filter(action, image, state, np.array([0.0]))[1]
    stale = shield.filter(action, image, state, np.array([0.25]))[1]
    assert not fresh[0] and stale[0]


def test_a_stop_only_when_nothing_that_moves_is_safe():
    shield = SafetyShield(half_width=None)
    image, state, aoi = observation(speed=0.0)
    image[:] = 0.6  # a wall all round the field of view, 0.6 m away
    out, overridden = shield.filter(np.array([[0.5, 0.0, 0.0]], np.float32), image, state, aoi)
    assert overridden[0] and np.array_equal(out[0, :2], [0.0, 0.0])
    # Free only well to the left: the safe candidates there are farther from the command
    # (2.5 m/s ahead) than the stop is, and the filter still flies one of them.
    image, state, aoi = observation(speed=0.0)
    image[..., THETA < math.radians(50)] = 0.6
    command = np.array([[0.5, 0.0, 0.0]], np.float32)
    out, _ = shield.filter(command, image, state, aoi)
    moved = out[0, :2].astype(np.float64) * 5.0
    assert np.hypot(*moved) > 0 and math.atan2(moved[1], moved[0]) > math.radians(60)
    assert np.sum((moved - [2.5, 0.0]) ** 2) > 2.5**2  # the stop would have been nearer


def test_what_flies_is_what_was_checked_even_beyond_the_action_box():
    """A command of (5, 3) m/s makes candidates faster than 5 m/s on an axis; they are clipped
    to the box before their paths are checked, so the filter passes its own output."""
    shield = SafetyShield(half_width=None)
    image, state, aoi = observation(speed=2.5)
    for azimuth in range(20, 41, 3):  # a row of returns 2 m off, across the command's way
        put_return(image, math.radians(azimuth), 2.0)
    out, overridden = shield.filter(np.array([[1.0, 0.6, 0.0]], np.float32), image, state, aoi)
    assert overridden[0]
    again, overridden_again = shield.filter(out, image, state, aoi)
    assert not overridden_again[0] and np.array_equal(again, out)
    # An action beyond the box is read as the simulator flies it: clipped.
    beyond = shield.filter(np.array([[1.6, 0.6, 0.0]], np.float32), image, state, aoi)[0]
    np.testing.assert_array_equal(beyond, out)


@pytest.mark.parametrize(
    "envs, steps",
    [(6, 300), pytest.param(16, 400, marks=pytest.mark.slow)],
    ids=["6x300", "16x400"],
)
def test_the_rust_filter_matches_the_numpy_reference_on_real_flights(envs, steps):
    shield = SafetyShield()
    data = record_shielded_flights(asyncnav.load_policy("pretrained"), shield, envs, steps)
    # The policy's own commands, and the same perturbed, so that the search runs often.
    noise = np.random.default_rng(3).normal(0.0, 0.3, data["action"].shape)
    perturbed = np.clip(data["action"] + noise, -1, 1).astype(np.float32)
    args = (np.concatenate([data["action"], perturbed]),) + tuple(
        np.concatenate([data[k]] * 2) for k in ("image", "state", "aoi")
    )
    got, got_over = shield.filter(*args)
    want, want_over = shield_filter(shield, *args)
    assert 0.02 < want_over.mean() < 0.5  # the flights do test the search
    np.testing.assert_array_equal(got_over, want_over)
    np.testing.assert_allclose(got, want, atol=1e-6)


@pytest.mark.parametrize("half_width", [5.0, None])
def test_the_rust_filter_matches_the_numpy_reference_on_random_scenes(half_width):
    rng = np.random.default_rng(2)
    n = 400
    image = np.full((n, 1, N_PHI, N_THETA), R_MAX, dtype=np.float32)
    hits = rng.random((n, 1, N_PHI, N_THETA)) < 0.03
    image[hits] = rng.uniform(0.3, 4.0, hits.sum())
    state = np.zeros((n, 17), dtype=np.float32)
    state[:, 0:3] = rng.uniform([-2, -4, -1], [8, 4, 1], (n, 3))  # mostly inside the band
    q = rng.normal(size=(n, 4)) * [1, 0.05, 0.05, 0.5] + [3, 0, 0, 0]
    state[:, 3:7] = q / np.linalg.norm(q, axis=1, keepdims=True)
    state[:, 7:10] = rng.uniform(-3, 3, (n, 3))
    action = rng.uniform(-1, 1, (n, 3)).astype(np.float32)  # candidates beyond the box too
    aoi = rng.uniform(0, 0.13, n).astype(np.float32)
    shield = SafetyShield(half_width=half_width)
    got, got_over = shield.filter(action, image, state, aoi)
    want, want_over = shield_filter(shield, action, image, state, aoi)
    assert 0.1 < want_over.mean() < 0.9
    np.testing.assert_array_equal(got_over, want_over)
    np.testing.assert_allclose(got, want, atol=1e-6)


def test_bad_input_is_a_clear_error():
    shield = SafetyShield()
    image, state, aoi = observation(2)
    action = np.zeros((2, 3), np.float32)
    with pytest.raises(ValueError, match="expected action"):
        shield.filter(action[:1], image, state, aoi)
    with pytest.raises(ValueError, match="60 columns"):
        shield.filter(action, image[..., :30], state, aoi)
    with pytest.raises(ValueError, match="action of env 0 holds non-finite"):
        shield.filter(np.full((2, 3), np.nan, np.float32), image, state, aoi)
    image[1, 0, 3, 7] = np.nan
    with pytest.raises(ValueError, match="image of env 1 holds non-finite"):
        shield.filter(action, image, state, aoi)
    assert pickle.loads(pickle.dumps(SafetyShield(radius=0.4))) == SafetyShield(radius=0.4)
    with pytest.raises(ValueError, match="radius > 0"):
        SafetyShield(radius=0.0)
    with pytest.raises(ValueError, match="speed_fractions"):
        SafetyShield(speed_fractions=(1.5,))
    with pytest.raises(ValueError, match="dt <= tau"):
        SafetyShield(dt=0.1, tau=0.05)
    with pytest.raises(ValueError, match="every parameter finite"):
        SafetyShield(horizon=math.inf)
    with pytest.raises(ValueError, match="every parameter finite"):
        SafetyShield(theta_min=math.nan)
    with pytest.raises(ValueError, match="horizon / dt <= 10000"):
        SafetyShield(horizon=1e4)
    with pytest.raises(ValueError, match="n_phi, n_theta >= 1"):
        shield.filter(action, image[:, :, :0], state, aoi)


def collisions(result):
    return round(result["collision_rate"] * result["trials"])


def assert_the_shield_helps(plain, shielded):
    """Shielded and unshielded runs on the same worlds (the simulation is deterministic): the
    shield never adds collisions, removes some wherever there are any, and reports how often
    it stepped in (only when asked for). A shield that never changed an action flies the
    unshielded run exactly."""
    assert "shield_rate" not in plain and 0.0 <= shielded["shield_rate"] <= 1.0
    assert collisions(shielded) <= collisions(plain)
    if collisions(plain):
        assert collisions(shielded) < collisions(plain)
    if shielded["shield_rate"] == 0.0:
        assert {k: v for k, v in shielded.items() if k != "shield_rate"} == plain


class _StraightAtTheGoal:
    """A pilot blind to the forest: straight at the goal at the desired speed."""

    def reset(self):
        pass

    def act(self, obs, env):
        p_rel = obs["state"][:, STATE.goal_offset].astype(np.float64)
        speed = obs["state"][:, STATE.desired_speed]  # (N, 1), m/s
        command = p_rel / np.linalg.norm(p_rel, axis=1, keepdims=True) * speed
        return np.clip(command / env.batch.v_max, -1.0, 1.0).astype(np.float32)


def test_the_shield_cuts_a_blind_pilots_collisions():
    plain = evaluate(_StraightAtTheGoal(), trials=8, seed=777)
    shielded = evaluate(_StraightAtTheGoal(), trials=8, seed=777, shield=SafetyShield())
    assert collisions(plain) >= 4  # the straight line meets a prism in most worlds
    assert_the_shield_helps(plain, shielded)
    assert collisions(shielded) <= collisions(plain) // 2
    assert shielded["shield_rate"] > 0.0


@pytest.mark.slow
def test_the_shield_cuts_the_pretrained_policys_collisions():
    """The shipped policy on 128 selection worlds, with and without the shield."""
    policy = asyncnav.load_policy("pretrained")
    plain = evaluate(policy, trials=128, seed=777, timing="async")
    shielded = evaluate(policy, trials=128, seed=777, timing="async", shield=SafetyShield())
    assert_the_shield_helps(plain, shielded)
    # A competent policy needs the shield seldom.
    assert shielded["shield_rate"] < 0.3


def test_a_shielded_pilot_that_has_flown_still_travels_to_a_worker():
    from asyncnav.pilots import GapFollower, ShieldedPilot

    pilot = ShieldedPilot(GapFollower(), SafetyShield())
    here = evaluate(pilot, trials=4, seed=2, num_envs=4, path_length=4.0)
    copy = pickle.loads(pickle.dumps(pilot))  # bound to a local env by the flight above
    assert evaluate(copy, trials=4, seed=2, num_envs=4, path_length=4.0) == here
