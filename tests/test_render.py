"""The top-down renderer: shapes land where the world frame puts them; files round-trip."""

import numpy as np
import pytest
from PIL import Image

from asyncnav.envs.render import (
    BACKGROUND,
    BAND,
    GOAL,
    OBSTACLE,
    SCAN,
    TRAJECTORY,
    VEHICLE,
    render_topdown,
    write_gif,
    write_png,
)

BOUNDS = (0.0, 20.0, -5.0, 5.0)


def pixel(img, x, y, ppm=20.0):
    return tuple(img[int((BOUNDS[3] - y) * ppm), int((x - BOUNDS[0]) * ppm)])


def test_a_yawed_box_covers_its_footprint_only():
    box = [[10.0, 1.0, 2.0, 2.0, 0.5, 4.0, np.pi / 4]]
    img = render_topdown(boxes=box, bounds=BOUNDS)
    assert img.shape == (200, 400, 3) and img.dtype == np.uint8
    assert pixel(img, 10.0, 1.0) == OBSTACLE
    along = np.array([np.cos(np.pi / 4), np.sin(np.pi / 4)])
    assert pixel(img, *(np.array([10.0, 1.0]) + 0.9 * along)) == OBSTACLE  # inside, long axis
    assert pixel(img, *(np.array([10.0, 1.0]) + 0.9 * along[::-1] * [-1, 1])) == BACKGROUND
    footprint = (img == OBSTACLE).all(-1).sum() / 400.0  # pixels -> m^2 at 20 px/m
    assert footprint == pytest.approx(2.0 * 0.5, rel=0.1)  # edge pixels: +-1 px


def test_vehicle_goal_trajectory_and_scan_are_drawn():
    img = render_topdown(
        boxes=np.zeros((0, 7)),
        bounds=BOUNDS,
        position=[3.0, -2.0, 1.5],
        trajectory=[[0.5, 0.0], [2.0, -1.0]],
        goal=[19.0, 0.0],
        goal_radius=0.5,
        scan=[[15.0, 4.0, 1.0]],
        band=(-4.0, 3.5),
    )
    assert pixel(img, 3.0, -2.0) == VEHICLE
    assert pixel(img, 8.0, -4.0) == BAND and pixel(img, 12.0, 3.5) == BAND
    assert pixel(img, 8.0, -3.5) == BACKGROUND
    assert pixel(img, 1.25, -0.5) == TRAJECTORY
    assert pixel(img, 19.5, 0.0) == GOAL and pixel(img, 19.0, 0.0) == BACKGROUND
    assert pixel(img, 15.0, 4.0) == SCAN


def test_files_round_trip(tmp_path):
    frames = [render_topdown(boxes=[[5, 0, 1, 1, 1, 2, 0.1 * k]], bounds=BOUNDS) for k in range(3)]
    png = write_png(frames[0], tmp_path / "a.png")
    np.testing.assert_array_equal(np.asarray(Image.open(png).convert("RGB")), frames[0])
    gif = write_gif(frames, tmp_path / "a.gif", fps=10)
    with Image.open(gif) as g:
        assert g.n_frames == 3
    with pytest.raises(ValueError):
        write_gif([], tmp_path / "b.gif")
    with pytest.raises(ValueError, match="bounds"):
        render_topdown(boxes=[], bounds=(1, 0, 0, 1))


@pytest.mark.parametrize("goal_radius", [1.0, 2.0])
def test_the_env_pictures_its_own_goal_radius(goal_radius):
    from asyncnav.envs.nav import ForestNavVectorEnv

    env = ForestNavVectorEnv(
        1, render_mode="rgb_array", seed=3, density=0.0, goal_radius=goal_radius
    )
    env.reset(seed=3)
    img = env.render()
    _, goal = env.batch.start_goal(0)
    half = env.batch.forest_width / 2 + 1.0
    ppm = 20.0

    def at(x, y):
        return tuple(img[int((half - y) * ppm), int((x + 2.0) * ppm)])

    assert at(goal[0] - goal_radius, goal[1]) == GOAL  # the ring lies at the env's radius
    other = 2.0 if goal_radius == 1.0 else 1.0
    assert at(goal[0] - other, goal[1]) == BACKGROUND
    env.close()
