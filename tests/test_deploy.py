"""ONNX export and the flight runtime, against torch and the simulator's own numbers."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

pytest.importorskip("onnxruntime")
pytest.importorskip("onnxscript")

from asyncnav import _core  # noqa: E402
from asyncnav.deploy import OnnxPolicy, export_onnx, read_metadata  # noqa: E402
from asyncnav.deploy.log import read_decision_log  # noqa: E402
from asyncnav.deploy.runtime import FlightRuntime, Mount, Odometry, RuntimeConfig  # noqa: E402
from asyncnav.envs.nav import ForestNavVectorEnv  # noqa: E402
from asyncnav.models.io import load_policy, save_policy  # noqa: E402
from asyncnav.models.policy import TEMPolicy  # noqa: E402
from asyncnav.spec import STATE, V_MAX  # noqa: E402


@pytest.fixture(scope="module")
def flown():
    """Observations (64 envs) and positions of a forest flown 30 steps with random actions."""
    env = ForestNavVectorEnv(64, seed=3)
    obs, info = env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(30):
        obs, _, _, _, info = env.step(rng.uniform(-1, 1, (64, 3)).astype(np.float32))
    goals = np.array([env.batch.start_goal(i)[1] for i in range(64)])
    return obs, info["position"].astype(np.float64), goals


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("export")
    export_onnx("proposed", out)
    return out


@pytest.fixture(scope="module")
def no_tem_file(tmp_path_factory):
    torch.manual_seed(1)
    policy = TEMPolicy(use_tem=False, hidden_dims=(64, 64), feature_frame="heading_offset")
    env = {"lidar": "mid360", "lidar_offset": (0.05, 0.0, 0.1)}
    path = tmp_path_factory.mktemp("no_tem") / "p.pt"
    return save_policy(policy, path, trained_env_steps=1000, env=env)


@pytest.fixture(scope="module")
def fast_tem_file(tmp_path_factory):
    """A TEM policy whose code turns ten times faster than the paper's, its TEM read strongly
    (so a runtime that fed it the paper's code would act differently)."""
    torch.manual_seed(2)
    policy = TEMPolicy(hidden_dims=(64, 64), feature_frame="heading_offset", tem_frequency=10.0)
    with torch.no_grad():
        policy.trunk[0].weight[:, -4:] *= 20.0
    path = tmp_path_factory.mktemp("fast_tem") / "p.pt"
    return save_policy(policy, path, trained_env_steps=1000)


@pytest.fixture(scope="module")
def mean_file(tmp_path_factory):
    """A policy file that flies its Beta's mean, as one exported from a PPO run does."""
    torch.manual_seed(3)
    policy = TEMPolicy(hidden_dims=(64, 64), feature_frame="heading_offset")
    policy.default_point_action = "mean"
    path = tmp_path_factory.mktemp("mean") / "p.pt"
    return save_policy(policy, path, trained_env_steps=1000)


def _torch_outputs(policy, obs):
    """(z, the action of the policy's point action, alpha, beta); the mean from the Beta's
    concentrations by its formula, alpha / (alpha + beta), mapped to [-1, 1]."""
    image, state = torch.from_numpy(obs["image"]), torch.from_numpy(obs["state"])
    aoi = torch.from_numpy(obs["aoi"][:, 0])
    with torch.no_grad():
        z = policy.encode(image)
        alpha, beta = policy.actor.concentrations(policy.hidden(z, state, aoi))
        a, b = alpha.double().numpy(), beta.double().numpy()
        if policy.default_point_action == "mean":
            action = (2 * a / (a + b) - 1).astype(np.float32)
        else:
            action = policy.mode_action(z, state, aoi).numpy()
        return z.numpy(), action, alpha.numpy(), beta.numpy()


@pytest.mark.parametrize("batch", [1, 64])
@pytest.mark.parametrize("source", ["proposed", "no-tem-file", "fast-tem-file", "mean-file"])
def test_onnx_graphs_match_torch(
    flown, exported, no_tem_file, fast_tem_file, mean_file, tmp_path, source, batch
):
    obs = {k: v[:batch] for k, v in flown[0].items()}
    folder = exported
    files = {"no-tem-file": no_tem_file, "fast-tem-file": fast_tem_file, "mean-file": mean_file}
    if source in files:
        folder = tmp_path / source
        export_onnx(files[source], folder)
    policy = load_policy(files.get(source, source))
    onnx = OnnxPolicy(folder)
    assert onnx.use_tem == policy.use_tem
    assert onnx.tem_frequency == policy.tem_frequency
    z, action, alpha, beta = _torch_outputs(policy, obs)
    z_onnx = onnx.encode(obs["image"])
    action_onnx, alpha_onnx, beta_onnx = onnx.control(z, obs["state"], obs["aoi"][:, 0])
    assert z_onnx.shape == z.shape and action_onnx.shape == (batch, 3)
    assert np.abs(z_onnx - z).max() <= 1e-5
    assert np.abs(action_onnx - action).max() <= 1e-5
    # The concentrations reach 1e4 for a confident policy, where a float32 ulp is 1e-3: their
    # error is measured against the largest of them, the scale of the last layer's rounding.
    for ours, theirs in ((alpha_onnx, alpha), (beta_onnx, beta)):
        assert np.abs(ours - theirs).max() <= 1e-5 * max(1.0, np.abs(theirs).max())


def test_export_metadata_describes_the_policy(exported, no_tem_file, tmp_path):
    meta = read_metadata(exported)
    assert meta["pillar_grid"]["n_phi"] == 13 and meta["pillar_grid"]["n_theta"] == 60
    assert meta["state_layout"]["desired_speed"] == [16, 17]
    assert meta["action"]["scale_m_s"] == list(V_MAX)
    assert meta["tem"]["used"] is True and meta["tem"]["resolution_s"] == 0.01
    assert meta["tem"]["frequency_rad_s"] == 1.0  # the paper's code
    assert meta["action"]["point_action"] == "mode"  # an imitation student's
    assert list(meta["graphs"]["control"]["inputs"]) == ["z", "state", "tem"]
    assert meta["provenance"]["trained_env_steps"] > 0
    export_onnx(no_tem_file, tmp_path)
    meta = read_metadata(tmp_path)
    assert list(meta["graphs"]["control"]["inputs"]) == ["z", "state"]
    assert meta["flown_with"]["sensor"]["lidar"] == "mid360"
    assert meta["provenance"]["trained_env_steps"] == 1000
    # The runtime moves clouds to where the policy's LiDAR was in training.
    assert FlightRuntime(tmp_path).backend.lidar_offset == (0.05, 0.0, 0.1)
    assert FlightRuntime(no_tem_file).backend.lidar_offset == (0.05, 0.0, 0.1)


def test_loading_refuses_a_changed_graph_or_metadata(exported, tmp_path):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(exported, copy)
    graph = copy / "control.onnx"
    data = bytearray(graph.read_bytes())
    data[-1] ^= 0xFF
    graph.write_bytes(bytes(data))
    with pytest.raises(ValueError, match="SHA-256 differs"):
        OnnxPolicy(copy)
    shutil.copy(exported / "control.onnx", graph)
    meta = json.loads((copy / "policy.json").read_text())
    meta["pillar_grid"]["n_theta"] = 72
    (copy / "policy.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="another pillar grid"):
        OnnxPolicy(copy)
    meta["pillar_grid"]["n_theta"] = 60
    for bad in (0.0, "fast", None):
        meta["tem"]["frequency_rad_s"] = bad
        (copy / "policy.json").write_text(json.dumps(meta))
        with pytest.raises(ValueError, match="TEM frequency"):
            OnnxPolicy(copy)
    (copy / "policy.json").unlink()
    with pytest.raises(FileNotFoundError, match="interrupted export"):
        OnnxPolicy(copy)
    (copy / "policy.json").write_text("{not json")
    with pytest.raises(ValueError, match="not JSON"):
        OnnxPolicy(copy)


def _odometry(obs, positions, i, stamp):
    s = obs["state"][i]
    return Odometry.checked(
        stamp, positions[i], s[STATE.quaternion], s[STATE.velocity], s[STATE.angular_velocity]
    )


@pytest.mark.parametrize("backend", ["torch", "onnx"])
def test_runtime_state_and_action_are_the_envs(flown, exported, backend):
    """Odometry of an env's vehicle and its goal give the env's own state, and the runtime's
    action is the policy's on that state, the same feature and the same AoI."""
    obs, positions, goals = flown
    policy = load_policy("proposed")
    runtime = FlightRuntime(exported if backend == "onnx" else "proposed")
    z, action, _, _ = _torch_outputs(policy, obs)
    for i in range(8):
        state = obs["state"][i]
        config = RuntimeConfig(desired_speed=float(state[STATE.desired_speed][0]))
        runtime.config = config
        runtime.set_goal(goals[i])
        runtime._previous_action = state[STATE.previous_action].astype(np.float64)
        odom = _odometry(obs, positions, i, stamp=1.0)
        built = runtime._state(
            odom, (runtime_rotation(odom).T @ (goals[i] - positions[i])), runtime._previous_action
        )
        np.testing.assert_allclose(built, state, atol=2e-5)
        got = runtime.backend.action(z[i : i + 1], state[None], obs["aoi"][i])
        np.testing.assert_allclose(got[0], action[i], atol=1e-5)


def runtime_rotation(odom):
    from asyncnav.geometry import quaternion_matrix

    return quaternion_matrix(odom.quaternion)


def test_runtime_pseudo_image_is_the_simulated_sensors():
    """Points of a simulated Mid-360 frame, through a mount, give the image the simulator
    fuses from the same rays: pillarising the cloud is Eq. 1-2 of the sensor's frame."""
    world = _core.World.forest(density=0.3, seed=4)
    lidar = _core.Lidar("mid360")
    position, q = np.array([0.0, 0.0, 1.5]), np.array([0.98, 0.02, -0.05, 0.19])
    q = q / np.linalg.norm(q)
    points = lidar.scan(world, position, q, 0.3)
    expected = lidar.scan_image(world, position, q, 0.3)
    runtime = FlightRuntime("proposed")
    assert runtime.on_cloud(points, stamp=0.3, now=0.31)
    image = runtime._feature.image[0]
    agree = np.isclose(image, expected, atol=1e-4)
    assert agree.mean() > 0.99, f"{(~agree).sum()} of {agree.size} pillars differ"
    # A LiDAR mounted upside down (rolled 180 deg) reports the same points mirrored: with the
    # mount given, the image is the same.
    flipped = points * np.array([1.0, -1.0, -1.0], np.float32)
    upside_down = FlightRuntime("proposed", RuntimeConfig(mount=Mount(rotation=(0, 1, 0, 0))))
    assert upside_down.on_cloud(flipped, stamp=0.3, now=0.31)
    np.testing.assert_allclose(upside_down._feature.image[0], image, atol=1e-4)


def _flying_runtime(tmp_path=None, **config):
    runtime = FlightRuntime(
        "proposed", RuntimeConfig(**config), log=None if tmp_path is None else tmp_path / "log.csv"
    )
    runtime.set_goal([20.0, 0.0, 1.5])
    level = Odometry.checked(0.0, [0, 0, 1.5], [1, 0, 0, 0], [0, 0, 0], [0, 0, 0])
    return runtime, level


def _cloud(n=2000, distance=6.0):
    rng = np.random.default_rng(0)
    theta = rng.uniform(-1.5, 1.5, n)
    return np.column_stack(
        [distance * np.cos(theta), distance * np.sin(theta), rng.uniform(-0.5, 1.5, n)]
    ).astype(np.float32)


def test_runtime_fail_safes(tmp_path):
    runtime, level = _flying_runtime(tmp_path, max_perception_age_s=0.3)
    assert runtime.step(0.0).override == "no_odometry"
    runtime.on_odometry(level)
    assert runtime.step(0.0).override == "no_perception"
    assert runtime.on_cloud(_cloud(), stamp=0.0, now=0.01)
    d = runtime.step(0.01)
    assert d.override == "" and np.isfinite(d.action).all() and abs(d.aoi - 0.01) < 1e-12
    assert np.linalg.norm(d.velocity_heading) > 0.1
    # Odometry that stops: the command holds at zero once it is older than the limit.
    d = runtime.step(0.2)
    assert d.override == "stale_odometry" and not d.velocity_heading.any()
    runtime.on_odometry(Odometry.checked(0.35, [0, 0, 1.5], [1, 0, 0, 0], [0] * 3, [0] * 3))
    d = runtime.step(0.35)
    assert d.override == "stale_perception" and not d.velocity_world.any()
    # Clouds that cannot be used are skipped and counted, never raised.
    for bad, reason in [
        (np.empty((0, 3)), "cloud_empty"),
        (np.full((50, 3), np.nan), "cloud_empty"),
        (np.zeros((10, 2)), "cloud_malformed"),
        ("not a cloud", "cloud_malformed"),
        ([[1, 2, "x"]], "cloud_malformed"),
    ]:
        assert not runtime.on_cloud(bad, stamp=0.34, now=0.35)
        assert runtime.counters[reason] >= 1
    assert not runtime.on_cloud(_cloud(), stamp=0.5, now=0.35)  # from the future
    assert runtime.counters["cloud_from_future"] == 1
    assert not runtime.on_cloud(_cloud(), stamp=0.0, now=0.35)  # not after the kept frame
    assert runtime.counters["cloud_out_of_order"] == 1
    # A cloud with some NaN rows keeps its finite points.
    partial = _cloud()
    partial[::2] = np.nan
    assert runtime.on_cloud(partial, stamp=0.34, now=0.35)
    assert runtime.step(0.35).override == ""
    # The clock going back (a restarted simulation) drops the old time line.
    assert runtime.step(0.1).override == "no_odometry"
    assert runtime.counters["clock_jumps"] == 1
    runtime.close()
    log = read_decision_log(tmp_path / "log.csv")
    assert len(log["stamp"]) == runtime.counters["decisions"]
    assert list(log["override"][:3]) == ["no_odometry", "no_perception", ""]
    assert np.isnan(log["aoi"][0]) and abs(log["aoi"][2] - 0.01) < 1e-6


def test_runtime_hovers_at_the_goal_and_turns_commands_into_the_world_frame():
    runtime, _ = _flying_runtime()
    yaw = np.pi / 2  # facing +y
    q = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
    runtime.on_odometry(Odometry.checked(0.0, [0, 0, 1.5], q, [0] * 3, [0] * 3))
    runtime.on_cloud(_cloud(), stamp=0.0, now=0.0)
    d = runtime.step(0.0)
    np.testing.assert_allclose(
        d.velocity_world[:2], [-d.velocity_heading[1], d.velocity_heading[0]], atol=1e-9
    )
    runtime.on_odometry(Odometry.checked(0.01, [19.8, 0, 1.5], q, [0] * 3, [0] * 3))
    d = runtime.step(0.01)
    assert d.override == "goal_reached" and not d.velocity_heading.any()


def test_runtime_refuses_bad_configuration_and_odometry():
    with pytest.raises(ValueError, match="max_perception_age_s"):
        RuntimeConfig(max_perception_age_s=0)
    with pytest.raises(ValueError, match="mount rotation"):
        Mount(rotation=(0, 0, 0, 0))
    with pytest.raises(ValueError, match="odometry velocity"):
        Odometry.checked(0.0, [0, 0, 1], [1, 0, 0, 0], [np.nan, 0, 0], [0, 0, 0])
    runtime, _ = _flying_runtime()
    with pytest.raises(ValueError, match="goal must be"):
        runtime.set_goal([1.0, 2.0])


def test_export_command_writes_a_checked_export(tmp_path, capsys):
    from asyncnav.cli import main

    assert main(["export", "--policy", "proposed", "--out", str(tmp_path / "x")]) == 0
    out = capsys.readouterr().out
    assert "action_b64" in out
    assert OnnxPolicy(tmp_path / "x").use_tem
    assert main(["export", "--policy", str(tmp_path / "none.pt"), "--out", str(tmp_path)]) == 2
    assert "no policy file" in capsys.readouterr().err


def test_real_time_loop_acts_on_each_new_frame_and_stops():
    import time

    from asyncnav.deploy.loop import RealTimeLoop

    runtime, _ = _flying_runtime()
    decisions = []

    def hover_here():
        now = time.monotonic()
        runtime.on_odometry(Odometry.checked(now, [0, 0, 1.5], [1, 0, 0, 0], [0] * 3, [0] * 3))

    def keep(decision):
        decisions.append(decision)
        hover_here()

    hover_here()
    with RealTimeLoop(runtime, hz=100.0, on_decision=keep) as loop:
        for _ in range(3):
            loop.submit_cloud(_cloud(), time.monotonic())
            time.sleep(0.1)
    stats = loop.stats
    assert len(stats.tick_times) >= 10 and stats.triggered >= 1
    assert len(stats.frame_to_command) == runtime.counters["frames"] >= 1
    used = [d for d in decisions if d.override == ""]
    assert used and all(np.isfinite(d.action).all() and 0 <= d.aoi < 0.3 for d in used)
