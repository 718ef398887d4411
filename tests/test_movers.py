"""Moving obstacles from Python: World.add_mover, movers in world files, the walkers of
``dynamic_obstacles`` and the env's determinism with them. Their physics (paths, free fall, a
pendulum's period) is checked against analytic motion in the world crate's tests."""

from __future__ import annotations

import json

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import asyncnav
from asyncnav import World
from asyncnav.envs.nav import ForestNavEnv, ForestNavVectorEnv
from asyncnav.worlds import WorldFileError, load_world


def test_a_mover_follows_its_path_as_the_clock_runs():
    world = World()
    world.add_mover(
        ("sphere", [5.0, -2.0, 1.5], [1.0, 0.0, 0.0, 0.0], [0.4]), "straight", [0, 2, 0]
    )
    world.add_mover(
        ("box", [8.0, 0.0, 1.0], [1.0, 0.0, 0.0, 0.0], [0.5, 0.5, 0.5]),
        "back_and_forth",
        [8.0, 3.0, 1.0, 1.5],
    )
    for _ in range(150):
        world.step(0.01)
    (ball, motion, values), (box, *_) = world.movers
    assert motion == "straight" and values == [0.0, 2.0, 0.0]
    np.testing.assert_allclose(ball[1], [5.0, 1.0, 1.5], atol=1e-4)
    # 2.25 m along a 3 m leg at 1.5 m/s.
    np.testing.assert_allclose(box[1], [8.0, 2.25, 1.0], atol=1e-4)
    # The queries see them there: the ball's surface 0.4 m from its centre.
    assert world.distance([5.0, 2.0, 1.5], ground=False)[0] == pytest.approx(0.6, abs=1e-4)
    assert world.without_movers().distance([5.0, 1.0, 1.5], ground=False)[0] == np.inf


def test_bad_movers_name_what_was_expected():
    shape = ("sphere", [0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 0.0], [0.3])
    with pytest.raises(ValueError, match="motion must be 'straight'"):
        World().add_mover(shape, "teleport", [])
    with pytest.raises(ValueError, match=r"values must be the velocity \(vx, vy, vz\)"):
        World().add_mover(shape, "straight", [1.0])
    with pytest.raises(ValueError, match="speed must be finite and > 0"):
        World().add_mover(shape, "back_and_forth", [1.0, 0.0, 1.0, -1.0])
    world = World()
    world.add_mover(shape, "falling", [])
    world.step(0.1)
    with pytest.raises(ValueError, match="placed at time 0"):
        world.add_mover(shape, "falling", [])
    with pytest.raises(ValueError, match="runs forward only"):
        world.time = 0.0


def test_movers_in_world_files(tmp_path):
    path = tmp_path / "walk.json"
    walker = {"type": "capsule", "center": [10, -3, 0.85], "radius": 0.25, "height": 1.2}
    path.write_text(
        json.dumps(
            {
                "start": [0, 0, 1.5],
                "goal": [20, 0, 1.5],
                "obstacles": [{**walker, "motion": {"type": "straight", "velocity": [0, 1, 0]}}],
            }
        )
    )
    wf = load_world(path)
    assert [m[1] for m in wf.world.movers] == ["straight"]
    # Hovering where the walker crosses: it walks into the vehicle after about 3 - 0.55 s.
    env = ForestNavVectorEnv(1, world=str(path), start=(10.0, 0.0, 1.5))
    env.reset(seed=0)
    steps = 0
    while steps < 400:
        _, _, terminated, _, info = env.step(np.zeros((1, 3), np.float32))
        steps += 1
        if terminated[0]:
            break
    assert info["collision"][0], info
    assert 2.2 < steps * 0.01 < 2.7, steps
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"start": [0, 0, 1.5], "goal": [20, 0, 1.5],
                               "obstacles": [{**walker, "motion": {"type": "fly"}}]}))  # fmt: skip
    with pytest.raises(WorldFileError, match="'motion' must be a table with a 'type'"):
        load_world(bad)


def test_walkers_cross_the_route_in_each_episode():
    env = ForestNavEnv(dynamic_obstacles=3, v_des=2.5, dynamic_speed=(1.0, 1.0))
    check_env(env, skip_render_check=True)
    env.reset(seed=2)
    batch = env.vector.batch
    start, goal = batch.start_goal(0)
    movers = batch.world(0).movers
    assert len(movers) == 3
    for (kind, centre, _, dims), motion, velocity in movers:
        assert (kind, motion, dims) == ("capsule", "straight", pytest.approx([0.25, 1.2]))
        assert abs(velocity[1]) == pytest.approx(1.0) and velocity[0] == velocity[2] == 0.0
        along = (centre[0] - start[0]) / (goal[0] - start[0])
        assert 0.2 <= along <= 0.8
        # It reaches the route line when a vehicle at 2.5 m/s would, within 30 %.
        y_route = start[1] + along * (goal[1] - start[1])
        arrival = (y_route - centre[1]) / velocity[1]
        assert 0.7 - 1e-4 <= arrival / ((centre[0] - start[0]) / 2.5) <= 1.3 + 1e-4
    # Without walkers the same seed deals the same forest as before they existed.
    plain = ForestNavVectorEnv(1, v_des=2.5)
    plain.reset(seed=2)
    np.testing.assert_array_equal(plain.batch.boxes(0), batch.boxes(0))


def _rollout(threads: int) -> np.ndarray:
    asyncnav.set_num_threads(threads)
    env = ForestNavVectorEnv(16, dynamic_obstacles=5, seed=4)
    obs, _ = env.reset(seed=4)
    rng = np.random.default_rng(0)
    images = []
    for _ in range(60):
        obs, *_ = env.step(rng.uniform(-1, 1, (16, 3)).astype(np.float32))
        images.append(obs["image"])
    return np.stack(images)


def test_walkers_are_deterministic_across_thread_counts():
    previous = asyncnav.get_num_threads()
    try:
        one, two = _rollout(1), _rollout(2)
    finally:
        asyncnav.set_num_threads(previous)
    np.testing.assert_array_equal(one, two)


def test_the_shipped_indoor_world_flies_past_its_walker(tmp_path):
    """The counterpart of the paper's Fig. 5(b): a cluttered room and a person crossing the
    route. The flight's record tracks the walker and the figure draws it."""
    from asyncnav.evaluation.figures import flight_figure
    from asyncnav.evaluation.flights import record_flight, shape_footprint
    from asyncnav.pilots import make_pilot
    from asyncnav.worlds import shipped_worlds

    assert "indoor-dynamic" in shipped_worlds()
    wf = load_world("indoor-dynamic")
    assert len(wf.world.boxes) == 4 + 12 and [m[1] for m in wf.world.movers] == ["straight"]
    record = record_flight(make_pilot("kinodynamic"), seed=0, world="indoor-dynamic", v_des=2.0)
    assert record.outcome == "goal"
    assert record.movers.shape == (record.steps + 1, 1, 2)
    # The walker crosses at x = 5 m at 1 m/s: its track is the recorded one.
    np.testing.assert_allclose(record.movers[:, 0, 0], 5.0, atol=1e-5)
    np.testing.assert_allclose(np.diff(record.movers[:, 0, 1]), 0.01, atol=1e-4)
    assert record.mover_radius[0] == pytest.approx(0.25, abs=1e-3)
    flight_figure(record).savefig(tmp_path / "flight.png")
    # A cylinder seen from above is its circle; a turned box the hull of its corners.
    circle = shape_footprint(("cylinder", [1.0, 2.0, 1.0], [1.0, 0.0, 0.0, 0.0], [0.5, 2.0]))
    np.testing.assert_allclose(np.linalg.norm(circle - [1.0, 2.0], axis=1), 0.5, atol=1e-9)


def test_a_clock_step_longer_than_the_movers_physics_can_run_at_once_is_refused():
    world = World()
    world.add_mover(("sphere", [5.0, 0.0, 3.0], [1.0, 0.0, 0.0, 0.0], [0.3]), "falling", [])
    with pytest.raises(
        ValueError, match=r"dt = 1000000000 s is 100000000000 steps .* at most 1000000 \(10000 s\)"
    ):
        world.step(1e9)
    world.step(0.05)  # refused without moving: the world goes on
    assert world.movers[0][0][1][2] < 3.0
