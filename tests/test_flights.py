"""Recorded flights and their figures: the record holds what the env reported step by step,
the pictures state it, and the files decode with the frames the animation promises."""

import numpy as np
import pytest
from matplotlib.colors import to_rgb
from PIL import Image

from asyncnav import _core
from asyncnav.envs.nav import ForestNavEnv, scan_points_world
from asyncnav.evaluation.figures import (
    GROUND_HIT_HEIGHT,
    LIDAR,
    _Animation,
    box_corners,
    flight_figure,
    flights_figure,
    gif_steps,
    lamp_lit,
    title_lines,
)
from asyncnav.evaluation.flights import flights_picture, fly, record_flight
from asyncnav.pilots import GapFollower
from asyncnav.spec import NAV_DEFAULTS, OUTCOME_NAMES, STATE

#: A short flight: 6 m through a sparse forest at a fixed desired speed.
SHORT = dict(density=0.2, path_length=6.0, v_des=3.0)


class Fixed:
    """A pilot that always gives one action (heading frame, / v_max)."""

    def __init__(self, action):
        self.action = np.asarray([action], dtype=np.float32)

    def reset(self):
        pass

    def act(self, obs, env):
        return self.action


def fly_by_hand(pilot, seed, **env_kwargs):
    """The env's own observations and infos of one episode, step 0 = reset."""
    env = ForestNavEnv(**env_kwargs)
    obs, info = env.reset(seed=seed)
    pilot.reset()
    observations, infos = [obs], [info]
    while True:
        obs, _, terminated, truncated, info = env.step(
            pilot.act({k: v[None] for k, v in obs.items()}, env.vector)[0]
        )
        observations.append(obs)
        infos.append(info)
        if terminated or truncated:
            break
    env.close()
    return observations, infos


@pytest.fixture(scope="module")
def short_async():
    return record_flight(GapFollower(), seed=3, lidar="grid", **SHORT)


@pytest.mark.parametrize("timing", ["async", "ideal"])
def test_the_record_holds_what_the_env_reported(timing):
    record = record_flight(GapFollower(), seed=3, timing=timing, **SHORT)
    observations, infos = fly_by_hand(GapFollower(), 3, timing=timing, **SHORT)
    assert record.steps == len(infos) - 1 and record.outcome == "goal"
    np.testing.assert_array_equal(record.new_frame, [bool(i["new_frame"]) for i in infos])
    np.testing.assert_array_equal(record.aoi, [float(o["aoi"][0]) for o in observations])
    np.testing.assert_array_equal(record.position, [i["position"] for i in infos])
    speed = [np.linalg.norm(o["state"][STATE.velocity].astype(np.float64)) for o in observations]
    np.testing.assert_allclose(record.speed, speed, rtol=1e-12)
    # The env's episode means run over the steps after reset.
    last = infos[-1]
    assert record.mean_speed == pytest.approx(float(last["mean_speed"]))
    assert np.mean(record.speed[1:]) == pytest.approx(record.mean_speed, rel=1e-5)
    assert np.mean(record.aoi[1:]) == pytest.approx(float(last["mean_aoi"]), rel=1e-5, abs=1e-9)
    assert record.outcome == OUTCOME_NAMES[int(last["outcome"])]
    assert record.step_dt == pytest.approx(1.0 / NAV_DEFAULTS["control_hz"])
    # Times are float32 seconds: a 0.01 s step is exact to a few ulps of the clock.
    np.testing.assert_allclose(np.diff(record.time), record.step_dt, atol=1e-6)


def test_a_sync_flight_is_timed_by_its_perception_period():
    # One decision per frame at 10 Hz: a step is 0.1 s, and the flight's clock ends at the
    # episode's duration as the env reported it (no frame is dropped by default).
    record = record_flight(GapFollower(), seed=3, timing="sync", perception_hz=10.0, **SHORT)
    assert record.step_dt == pytest.approx(0.1)
    assert record.time[-1] == pytest.approx(record.duration, abs=1e-6)
    np.testing.assert_allclose(np.diff(record.time)[:-1], 0.1)


def test_the_aoi_grows_by_one_step_and_resets_exactly_where_a_frame_arrived(short_async):
    r = short_async
    dt = r.step_dt
    growth = np.diff(r.aoi)
    arrived = r.new_frame[1:]
    np.testing.assert_allclose(growth[~arrived], dt, atol=1e-6)
    assert (growth[arrived] < 0).all()  # a frame arrived: the age falls
    # ... to its latency, measured from a control tick, seen at the first tick after.
    lo, hi = NAV_DEFAULTS["latency"]
    assert (r.aoi[1:][arrived] >= lo - 1e-6).all() and (r.aoi[1:][arrived] <= hi + dt).all()
    period = 1.0 / NAV_DEFAULTS["perception_hz"]
    assert arrived.sum() == pytest.approx(r.duration / period, abs=2)


def test_lidar_hits_are_placed_with_the_pose_the_frame_was_measured_at(short_async):
    """Each pixel's range is exact along its centre direction (the grid LiDAR): placed from
    the pose at capture time, every hit lies on a surface; from the pose of the step it is
    seen at, the frame's age shows as an offset."""
    r = short_async
    world = _core.World.from_boxes(r.boxes.astype(np.float32))
    stale = [k for k in range(1, r.steps + 1) if r.aoi[k] > 0.05 and r.speed[k] > 1.0]
    assert len(stale) > 20
    for k in stale:
        c = r.capture_index(k)
        assert (k - c) * r.step_dt == pytest.approx(r.aoi[k], abs=1e-6)
        assert np.abs(world.distance(r.scan(k).astype(np.float32))).max() < 1e-3
    seen_now = [
        np.abs(
            world.distance(
                scan_points_world(r.image[k, 0], r.position[k], r.quaternion[k]).astype(np.float32)
            )
        ).mean()
        for k in stale
    ]
    assert np.mean(seen_now) > 0.02


def test_box_footprints_have_their_corners_on_the_prisms():
    boxes = np.array([[3.0, -1.0, 2.0, 1.0, 0.4, 4.0, 0.3], [0.0, 2.0, 2.0, 0.5, 0.5, 4.0, -1.2]])
    corners = box_corners(boxes)
    assert corners.shape == (2, 4, 2)
    world = _core.World.from_boxes(boxes.astype(np.float32))
    points = np.concatenate([corners.reshape(-1, 2), np.full((8, 1), 2.0)], axis=1)
    np.testing.assert_allclose(world.distance(points.astype(np.float32)), 0.0, atol=1e-5)
    edges = np.linalg.norm(np.diff(corners, axis=1, append=corners[:, :1]), axis=-1)
    np.testing.assert_allclose(edges, [[1.0, 0.4, 1.0, 0.4], [0.5, 0.5, 0.5, 0.5]])


def test_titles_state_the_outcome_the_env_reported():
    """A goal and a collision (full speed into a dense forest): each figure's title, and each
    tile's of the tiled figure, names the env's own outcome."""
    crash = dict(density=0.6, path_length=8.0)
    goal = record_flight(GapFollower(), seed=3, **SHORT)
    crashed = record_flight(Fixed([0.8, 0.0, 0.0]), seed=0, **crash)
    for record, kwargs, pilot in ((goal, SHORT, GapFollower()), (crashed, crash, None)):
        _, infos = fly_by_hand(pilot or Fixed([0.8, 0.0, 0.0]), record.seed, **kwargs)
        reported = OUTCOME_NAMES[int(infos[-1]["outcome"])]
        title = flight_figure(record).get_suptitle()
        assert title.startswith(f"Outcome: {reported} ") and title == "\n".join(title_lines(record))
        assert f"after {float(infos[-1]['duration']):.2f} s" in title
        assert f"mean AoI {float(infos[-1]['mean_aoi']) * 1e3:.0f} ms" in title
    assert (goal.outcome, crashed.outcome) == ("goal", "collision")
    tiled = flights_figure([goal, crashed], columns=2)
    titles = [ax.get_title() for ax in tiled.axes if ax.get_title()]
    assert titles[0].startswith("seed 3: goal after") and titles[1].startswith("seed 0: collision")


def test_gif_steps_cover_the_flight_once():
    np.testing.assert_array_equal(gif_steps(12, 5), [0, 5, 10, 12])
    np.testing.assert_array_equal(gif_steps(10, 5), [0, 5, 10])
    np.testing.assert_array_equal(gif_steps(3, 5), [0, 3])
    with pytest.raises(ValueError, match="every"):
        gif_steps(10, 0)


def test_the_lamp_is_lit_when_a_frame_arrived_since_the_picture_before():
    new_frame = np.zeros(21, dtype=bool)
    new_frame[[0, 3, 12, 13]] = True
    shown = gif_steps(20, 5)  # 0, 5, 10, 15, 20
    brute = [new_frame[0]] + [
        new_frame[a + 1 : b + 1].any() for a, b in zip(shown, shown[1:], strict=False)
    ]
    np.testing.assert_array_equal(lamp_lit(new_frame, shown), brute)
    np.testing.assert_array_equal(brute, [True, True, False, True, False])


def test_the_animation_lights_its_lamp_on_arrivals(short_async):
    """The lamp's pixel in each picture: the LiDAR colour exactly where a frame arrived
    since the picture before, white elsewhere; at 10 Hz frames and a picture every 5 steps
    it blinks."""
    r = short_async
    animation = _Animation(r, (7.4, 7.2), 80.0)
    frames = animation.frames(every=5)
    shown = gif_steps(r.steps, 5)
    assert len(frames) == len(shown)
    row, col = animation.lamp_pixel()
    lidar = tuple(round(c * 255) for c in to_rgb(LIDAR))
    colours = [tuple(int(v) for v in f[row, col]) for f in frames]
    lit = lamp_lit(r.new_frame, shown)
    assert 0.3 < lit.mean() < 0.7
    for on, colour in zip(lit, colours, strict=True):
        assert colour == (lidar if on else (255, 255, 255))


def test_fly_writes_a_png_and_a_gif_of_the_expected_frames(tmp_path):
    result = fly(GapFollower(), seed=3, out_dir=tmp_path, gif_every=10, **SHORT)
    record = record_flight(GapFollower(), seed=3, **SHORT)
    assert {k: result[k] for k in record.summary()} == record.summary()
    with Image.open(tmp_path / "flight.png") as png:
        assert png.format == "PNG" and png.size == result["frame"].shape[1::-1]
        np.testing.assert_array_equal(np.asarray(png.convert("RGB")), result["frame"])
    with Image.open(tmp_path / "flight.gif") as gif:
        assert gif.format == "GIF"
        assert gif.n_frames == len(gif_steps(result["steps"], 10))
        gif.seek(0)
        assert gif.info["duration"] == 100  # 10 steps of 10 ms: real time
    assert not list(tmp_path.glob(".*partial"))
    with pytest.raises(ValueError, match="gif_every"):
        fly(GapFollower(), out_dir=None, gif_every=0)


def test_flights_picture_tiles_the_flights_and_returns_their_summaries(tmp_path):
    results = flights_picture(GapFollower(), seeds=[3, 4, 5], out=tmp_path / "f.png", **SHORT)
    expected = [record_flight(GapFollower(), seed=s, **SHORT).summary() for s in (3, 4, 5)]
    assert results == expected
    with Image.open(tmp_path / "f.png") as png:
        assert png.format == "PNG" and png.size[0] > png.size[1] > 300
    with pytest.raises(ValueError, match="at least one seed"):
        flights_picture(GapFollower(), seeds=[], out=tmp_path / "g.png")


def test_ground_hits_are_told_apart_from_prism_hits(short_async):
    r = short_async
    hits = np.concatenate([r.scan(k) for k in range(0, r.steps, 10)])
    world = _core.World.from_boxes(r.boxes.astype(np.float32))
    ground = hits[:, 2] < GROUND_HIT_HEIGHT
    assert ground.any() and (~ground).any()
    # The prisms stand on the ground: a hit above the threshold is off the ground plane.
    assert (hits[~ground, 2] >= GROUND_HIT_HEIGHT).all()
    assert np.abs(world.distance(hits.astype(np.float32))).max() < 1e-3
