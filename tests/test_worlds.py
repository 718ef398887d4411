"""Worlds a user brings: shape dicts, mesh files, world files, and flying them.

The references are numpy geometry written here: distances to a sphere, a segment, an upright
cylinder and a turned box, and the ray-sphere quadratic. Every shape's ray cast and distance
is checked against brute force in the world crate's tests; these check what the Python layer
adds (the dicts' conventions, mesh files, the route) and that the env, the LiDAR and the
oracle see the shapes."""

from __future__ import annotations

import copy
import json
import math
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from reference import rotation_matrix

from asyncnav import Lidar, World
from asyncnav.envs.nav import ForestNavVectorEnv
from asyncnav.evaluation import evaluate
from asyncnav.pilots import make_pilot
from asyncnav.pilots.planner import world_clearance
from asyncnav.worlds import WorldFileError, load_world, read_mesh, shape_from_dict

RNG = np.random.default_rng(0)


def _box_distance(p, center, size, q) -> np.ndarray:
    local = (np.asarray(p) - center) @ rotation_matrix(q)  # R^T (p - c), row-wise
    excess = np.maximum(np.abs(local) - 0.5 * np.asarray(size), 0.0)
    return np.linalg.norm(excess, axis=1)


def _segment_distance(p, a, b) -> np.ndarray:
    a, b = np.asarray(a, float), np.asarray(b, float)
    t = np.clip(((p - a) @ (b - a)) / ((b - a) @ (b - a)), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * (b - a)), axis=1)


def _points(n: int, lo, hi) -> np.ndarray:
    return RNG.uniform(lo, hi, size=(n, 3))


def test_shape_dicts_place_each_shape_where_the_dict_says():
    turned = [math.cos(0.4), math.sin(0.4) * 0.6, 0.0, math.sin(0.4) * 0.8]
    world = World.from_shapes(
        [
            {"type": "sphere", "center": [3, 1, 2], "radius": 0.7},
            {"type": "capsule", "a": [8, -2, 1], "b": [9, 1, 3], "radius": 0.3},
            {"type": "cylinder", "center": [13, 0, 2], "radius": 0.5, "height": 3},
            {"type": "box", "center": [18, 1, 2], "size": [1, 2, 0.5], "rotation": turned},
        ]
    )
    assert [s[0] for s in world.shapes] == ["sphere", "capsule", "cylinder", "box"]
    assert len(world.boxes) == 0
    p = _points(3000, [-1, -4, 0.5], [22, 4, 4])
    want = np.minimum.reduce(
        [
            np.linalg.norm(p - [3, 1, 2], axis=1) - 0.7,
            _segment_distance(p, [8, -2, 1], [9, 1, 3]) - 0.3,
            np.hypot(
                np.maximum(np.hypot(p[:, 0] - 13, p[:, 1]) - 0.5, 0),
                np.maximum(np.abs(p[:, 2] - 2) - 1.5, 0),
            ),
            _box_distance(p, [18, 1, 2], [1, 2, 0.5], turned),
        ]
    )
    got = world.distance(p, ground=False)
    inside = want <= 0
    assert 0 < inside.sum() < len(p)
    np.testing.assert_allclose(got[~inside], want[~inside], atol=1e-4)
    assert np.all(got[inside] <= 1e-5)
    # A ray at the sphere: the quadratic's nearer root.
    o, d = np.array([0.0, 0.3, 1.8]), np.array([1.0, 0.2, 0.1]) / np.linalg.norm([1, 0.2, 0.1])
    rel = o - [3, 1, 2]
    b, c = rel @ d, rel @ rel - 0.49
    t = -b - math.sqrt(b * b - c)
    assert world.cast_rays(o, d[None], 30.0)[0] == pytest.approx(t, abs=1e-5)


def test_boxes_turned_about_z_only_go_to_the_prism_kernels():
    upright = {"type": "box", "center": [5, 0, 1], "size": [1, 2, 2], "yaw": 0.3}
    assert shape_from_dict(upright)[0] == "prism"
    world = World.from_shapes([upright], boxes=[[9, 0, 1, 1, 1, 2, 0]])
    np.testing.assert_allclose(world.boxes[:, 6], [0.0, 0.3], atol=1e-6)
    assert world.shapes == []
    tilted = {**upright, "rotation": [math.cos(0.2), math.sin(0.2), 0, 0]}
    del tilted["yaw"]
    assert shape_from_dict(tilted)[0] == "box"


@pytest.mark.parametrize("suffix", ["obj", "ply", "stl"])
def test_mesh_files_are_read_and_placed(tmp_path, suffix):
    trimesh = pytest.importorskip("trimesh")
    path = tmp_path / f"crate.{suffix}"
    trimesh.creation.box(extents=(2.0, 1.0, 1.0)).export(path)
    yaw = 0.5
    q = [math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]
    world = World.from_mesh(path, scale=1.5, translation=(6.0, 0.0, 1.0), rotation=q)
    assert world.num_triangles == 12
    p = _points(2000, [2, -4, 0.2], [10, 4, 3])
    want = _box_distance(p, [6, 0, 1], [3.0, 1.5, 1.5], q)
    outside = want > 1e-3
    got = world.distance(p, ground=False)
    np.testing.assert_allclose(got[outside], want[outside], atol=1e-4)
    # A mesh is a surface: from inside, the distance is to the nearest wall.
    assert world.distance([6.0, 0.0, 1.0], ground=False)[0] == pytest.approx(0.75, abs=1e-5)
    vertices, triangles = read_mesh(path)
    assert vertices.shape[1] == 3 and triangles.shape == (12, 3)


def _write_world(tmp_path, fmt: str, **extra) -> str:
    data = {
        "start": [0, 0, 1.5],
        "goal": [20, 0.5, 1.5],
        "obstacles": [
            {"type": "sphere", "center": [10, 0, 1.5], "radius": 1.5},
            {"type": "cylinder", "center": [5, 2, 2], "radius": 0.3, "height": 4},
        ],
        **extra,
    }
    path = tmp_path / f"world.{fmt}"
    if fmt == "json":
        path.write_text(json.dumps(data))
    else:
        lines = [f"start = {data['start']}", f"goal = {data['goal']}"]
        for o in data["obstacles"]:
            lines.append("[[obstacles]]")
            lines += [f"{k} = {json.dumps(v)}" for k, v in o.items()]
        path.write_text("\n".join(lines) + "\n")
    return str(path)


@pytest.mark.parametrize("fmt", ["toml", "json"])
def test_world_files_fly_in_the_env(tmp_path, fmt):
    path = _write_world(tmp_path, fmt)
    wf = load_world(path)
    assert wf.start == (0.0, 0.0, 1.5) and wf.goal == (20.0, 0.5, 1.5)
    env = gym.make("asyncnav/ForestNav-v0", world=path)
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=3)
    np.testing.assert_allclose(info["position"], wf.start, atol=1e-6)
    world = env.unwrapped.vector.batch.world(0)
    assert [s[0] for s in world.shapes] == ["sphere", "cylinder"]
    # Flown straight at the sphere, the vehicle collides with it (not with anything else).
    for _ in range(2000):
        obs, _, terminated, truncated, info = env.step(np.array([0.4, 0.0, 0.0], np.float32))
        if terminated or truncated:
            break
    assert info["collision"], info
    assert np.linalg.norm(info["position"] - [10, 0, 1.5]) < 1.5 + 0.3 + 0.05


def test_the_oracle_plans_round_shapes_it_cannot_see_as_boxes(tmp_path):
    path = _write_world(tmp_path, "toml")
    env = ForestNavVectorEnv(1, world=path)
    env.reset(seed=0)
    batch = env.batch
    origin, cell = np.array([0.0, -5.0]), 0.1
    clearance = world_clearance(batch, 0, origin, cell, (101, 201), 2.0)
    # The cell at the sphere's centre (10, 0): inside it, clearance 0; 2 m off its side,
    # 0.5 m.
    assert clearance[50, 100] == 0.0
    assert clearance[50 + 20, 100] == pytest.approx(0.5, abs=1e-4)
    result = evaluate(make_pilot("kinodynamic"), trials=4, seed=1, world=path)
    assert result["success_rate"] == 1.0, result


def _everything_world() -> World:
    """A box, a cylinder, a room mesh, a walker and a moving box, 0.73 s into its clock."""
    verts = np.array([[x, y, z] for x in (-2, 30) for y in (-9, 9) for z in (0, 6)], np.float32)
    tris = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1]])
    world = World(
        np.array([[5.0, 0.0, 1.0, 1.0, 1.0, 2.0, 0.3]]),
        shapes=[("cylinder", (8.0, 2.0, 1.0), (1.0, 0.0, 0.0, 0.0), [0.3, 2.0])],
        meshes=[(verts, tris)],
    )
    world.add_mover(
        ("capsule", (10.0, -3.0, 1.0), (1.0, 0.0, 0.0, 0.0), [0.25, 1.2]),
        "straight",
        [0.0, 1.0, 0.0],
    )
    world.add_mover(
        ("sphere", (14.0, 0.0, 2.0), (1.0, 0.0, 0.0, 0.0), [0.3]), "hanging", [14.0, 0.8, 3.0]
    )
    world.add_moving(np.array([12.0, 3.0, 1.0, 1.0, 1.0, 2.0, 0.0]), np.array([0.0, -0.5, 0.0]))
    world.step(0.73)
    return world


def test_a_world_pickles_and_copies_with_everything_it_holds():
    world = _everything_world()
    dirs = RNG.normal(size=(4000, 3))
    origin = np.array([3.0, 0.5, 1.5])
    for twin in (pickle.loads(pickle.dumps(world)), copy.deepcopy(world)):
        assert twin.time == world.time and len(twin) == len(world)
        np.testing.assert_array_equal(twin.boxes, world.boxes)
        assert twin.shapes == world.shapes
        for (v, t), (v0, t0) in zip(twin.meshes, world.meshes, strict=True):
            np.testing.assert_array_equal(v, v0)
            np.testing.assert_array_equal(t, t0)
        for m, m0 in zip(twin.movers, world.movers, strict=True):
            assert m[1:] == m0[1:] and m[0][0] == m0[0][0]
            np.testing.assert_allclose(m[0][1], m0[0][1], atol=1e-5)  # restepped from 0
        np.testing.assert_allclose(
            twin.cast_rays(origin, dirs, 20.0), world.cast_rays(origin, dirs, 20.0), atol=1e-4
        )


def test_an_env_of_a_world_object_passes_gymnasiums_checker():
    env = gym.make(
        "asyncnav/ForestNav-v0",
        world=_everything_world().without_movers(),
        start=(0.0, 0.0, 1.5),
        goal=(20.0, 0.0, 1.5),
    )
    check_env(env.unwrapped, skip_render_check=True)


def test_the_lidar_sees_shapes_where_they_are():
    world = World.from_shapes([{"type": "sphere", "center": [4, 0.5, 1.5], "radius": 1.0}])
    lidar = Lidar()
    position = np.array([0.0, 0.0, 1.5], np.float32)
    ranges = lidar.scan_ranges(world, position, np.array([1, 0, 0, 0], np.float32), 0.0)
    d = lidar.directions(0.0).astype(np.float64)
    rel = position - np.array([4, 0.5, 1.5])
    b = d @ rel
    disc = b * b - (rel @ rel - 1.0)
    near = -b - np.sqrt(np.maximum(disc, 0))
    t_sphere = np.where((disc >= 0) & (near >= 0), near, np.inf)
    t_ground = np.where(d[:, 2] < 0, -1.5 / np.where(d[:, 2] < 0, d[:, 2], -1), np.inf)
    want = np.minimum(t_sphere, t_ground)
    want[want > 40.0] = np.inf  # the sensor's range
    hit = np.isfinite(want) & (np.abs(disc) > 1e-4)  # leave out the sphere's grazes
    assert np.isfinite(t_sphere).sum() > 100
    np.testing.assert_allclose(ranges[hit], want[hit], rtol=1e-4, atol=1e-4)


def test_cylinder_trunks_from_the_env_keyword():
    env = ForestNavVectorEnv(1, trunk="cylinder", density=0.2)
    env.reset(seed=5)
    world = env.batch.world(0)
    assert len(env.batch.boxes(0)) == 0
    assert len(world.shapes) == 0.2 * 20 * 16 and {s[0] for s in world.shapes} == {"cylinder"}


@pytest.mark.parametrize(
    ("shape", "message"),
    [
        ({"type": "cone"}, "'type' must be one of"),
        ({"type": "sphere", "center": [1, 2]}, "'center' must be 3 finite numbers"),
        ({"type": "sphere", "center": [1, 2, 3]}, "'radius' is missing"),
        ({"type": "sphere", "center": [1, 2, 3], "radius": -1}, "radius must be finite and > 0"),
        (
            {"type": "box", "center": [0, 0, 1], "size": [1, 1, 1], "rotation": [1, 1, 0, 0]},
            "unit quaternion (w, x, y, z)",
        ),
        ({"type": "mesh", "path": "nowhere.obj"}, "mesh file 'nowhere.obj' does not exist"),
        ({"type": "sphere", "center": [1, 2, 3], "radius": math.inf}, "'radius' must be a finite"),
        ({"type": "box", "center": [0, 0, 1], "size": [1, 1, 1], "yaw": math.nan}, "'yaw' must be"),
        (
            {"type": "box", "center": [0, 0, 1], "size": [1, 1, 1], "rotaton": [1, 0, 0, 0]},
            "unknown keys ['rotaton'] (this shape takes ['center', 'rotation', 'size', 'type',",
        ),
    ],
)
def test_bad_shapes_name_what_was_expected(shape, message):
    with pytest.raises(ValueError) as e:
        World.from_shapes([shape])
    assert message in str(e.value)


def test_bad_routes_and_files_name_what_was_expected(tmp_path):
    inside = _write_world(tmp_path, "json", start=[10, 0, 1.5])
    with pytest.raises(ValueError, match="the start .* within the vehicle radius"):
        ForestNavVectorEnv(1, world=inside)
    with pytest.raises(ValueError, match=r"goal.x > start.x"):
        ForestNavVectorEnv(1, world=_write_world(tmp_path, "toml"), goal=(-5.0, 0.0, 1.5))
    with pytest.raises(ValueError, match="must come with start and goal"):
        ForestNavVectorEnv(1, world=World())
    odd = tmp_path / "odd.toml"
    odd.write_text("start = [0, 0, 1.5]\ngoal = [20, 0, 1.5]\nobstacle = []\n")
    with pytest.raises(WorldFileError, match=r"unknown keys \['obstacle'\]"):
        load_world(odd)
    yaml = tmp_path / "world.yaml"
    yaml.write_text("start: [0, 0, 1.5]\n")
    with pytest.raises(WorldFileError, match="expected a .toml or .json file"):
        load_world(yaml)
    binary = tmp_path / "world.toml"
    binary.write_bytes(bytes(range(128, 256)))
    with pytest.raises(WorldFileError, match="world.toml' is not valid toml"):
        load_world(binary)
    # Boxes of another shape are refused, not cut into rows of seven.
    with pytest.raises(WorldFileError, match=r"rows of 7 finite numbers .* shape \(7, 2\)"):
        World.from_shapes([], boxes=np.zeros((7, 2)))


def test_eval_flies_a_world_file(tmp_path, capsys):
    from asyncnav.cli import main

    path = _write_world(tmp_path, "toml")
    assert main(["eval", "--policy", "kinodynamic", "--world", path, "--trials", "2"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["trials"] == 2 and out["world"] == path and out["success_rate"] == 1.0
