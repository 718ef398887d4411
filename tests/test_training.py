"""Training infrastructure: checkpoints, resume, evaluation, the CLI's policy loading."""

from __future__ import annotations

import copy
import itertools
import json
from dataclasses import asdict

import numpy as np
import pytest
import torch

from asyncnav.checkpoint import load_checkpoint, save_checkpoint
from asyncnav.envs.nav import ForestNavVectorEnv
from asyncnav.errors import CheckpointError
from asyncnav.evaluation.evaluate import evaluate
from asyncnav.learning.ppo import RunningMeanStd
from asyncnav.learning.rollout import RolloutCollector
from asyncnav.learning.trainer import SuccessWindow, TrainConfig, Trainer, resume_changes
from asyncnav.models import TEMPolicy
from asyncnav.models.io import (
    export_policy,
    load_policy,
    policy_flight_record,
    policy_provenance,
    policy_wall_time,
)
from asyncnav.recipes import PPO_RECIPES


def tiny_config(tmp_path, **kw):
    base = dict(
        out_dir=str(tmp_path / "run"),
        num_envs=4,
        rollout_steps=8,
        stage1_env_steps=64,
        stage2_env_steps=64,
        hidden_dims=(32,),
        env=dict(density=0.1),
        ppo=dict(minibatches=2, epochs=2),
    )
    base.update(kw)
    return TrainConfig.from_dict(base)


def test_checkpoints_round_trip_and_load_weights_only(tmp_path):
    state = {"w": torch.arange(5.0), "nested": {"k": [1, 2.5, "s"]}, "rng": torch.get_rng_state()}
    path = save_checkpoint(tmp_path / "c.pt", state)
    back = load_checkpoint(path)
    torch.testing.assert_close(back["w"], state["w"])
    assert back["nested"] == state["nested"]
    # Written through a temporary file renamed into place: none is left beside it.
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.pt"]


def test_tampered_truncated_and_foreign_files_are_refused(tmp_path):
    path = save_checkpoint(tmp_path / "c.pt", {"w": torch.ones(1000)})
    raw = bytearray(path.read_bytes())
    # Flip one byte inside the payload region (after the header), keeping the file a zip.
    tampered = tmp_path / "t.pt"
    i = raw.find(bytes(np.float32(1.0).tobytes()))
    assert i > 0
    raw[i] ^= 0x01
    tampered.write_bytes(bytes(raw))
    with pytest.raises(CheckpointError):
        load_checkpoint(tampered)
    truncated = tmp_path / "cut.pt"
    truncated.write_bytes(path.read_bytes()[:-100])
    with pytest.raises(CheckpointError):
        load_checkpoint(truncated)
    foreign = tmp_path / "f.pt"
    torch.save({"w": torch.ones(3)}, foreign)
    with pytest.raises(CheckpointError, match="asyncnav-checkpoint"):
        load_checkpoint(foreign)
    with pytest.raises(FileNotFoundError):
        load_checkpoint(tmp_path / "missing.pt")


def assert_identical(got, want, where="state"):
    """Nested dicts, lists and tensors equal bit for bit (same dtypes and shapes)."""
    if isinstance(want, torch.Tensor):
        assert isinstance(got, torch.Tensor), where
        torch.testing.assert_close(got, want, rtol=0, atol=0, msg=where)
    elif isinstance(want, dict):
        assert isinstance(got, dict) and got.keys() == want.keys(), where
        for k in want:
            assert_identical(got[k], want[k], f"{where}[{k!r}]")
    elif isinstance(want, list | tuple):
        assert isinstance(got, list | tuple) and len(got) == len(want), where
        for i, (g, w) in enumerate(zip(got, want, strict=True)):
            assert_identical(g, w, f"{where}[{i}]")
    else:
        assert got == want, where


def differs(a, b) -> bool:
    try:
        assert_identical(a, b)
    except AssertionError:
        return True
    return False


RESUMED_STATE = (
    "model",
    "optimizer",
    "value_normalizer",
    "stage",
    "stage_steps",
    "updates",
    "recent",
    "train_seconds",
    "torch_rng",
    "generator",
)


def test_a_resumed_trainer_holds_the_state_it_was_saved_with(tmp_path):
    fresh = copy.deepcopy(Trainer(tiny_config(tmp_path / "fresh"), log=False).state())
    first = Trainer(tiny_config(tmp_path), log=False)
    first.update_once()
    first.update_once()  # stage I's 64 steps are spent: the curriculum moves on to async
    first.recent.add(2, 3)  # a success window to carry over
    saved = copy.deepcopy(first.state())
    save_checkpoint(first.checkpoint_path, first.state())
    torch.manual_seed(1234)  # another process's RNG state: the resume must restore its own
    resumed = Trainer(tiny_config(tmp_path), resume=True, log=False)
    got = resumed.state()
    for key in RESUMED_STATE:
        # Each part of the saved state differs from a new trainer's, so a resume that left
        # any part at its initial value would fail here.
        assert differs(saved[key], fresh[key]), key
        assert_identical(got[key], saved[key], key)
    assert resumed.stage == 1 and resumed.updates == 2 and resumed.stage_steps == [64, 0]


def test_a_resumed_trainer_makes_the_update_the_saving_one_would_have_made(tmp_path):
    """From the same checkpoint, the resumed trainer's next update is bit for bit the one the
    saving trainer makes: the episodes in flight (the env's state), the action samples
    (torch's RNG), the minibatch order (the trainer's generator), the value normaliser's
    targets and AdamW's moments all carry over."""
    first = Trainer(tiny_config(tmp_path), log=False)
    first.update_once()
    saved_rng = torch.get_rng_state()
    save_checkpoint(first.checkpoint_path, first.state())
    resumed = Trainer(tiny_config(tmp_path), resume=True, log=False)
    resumed.update_once()
    torch.set_rng_state(saved_rng)
    first.update_once()
    # Everything but the wall seconds it took, which the clock decides.
    got, want = resumed.state(), first.state()
    assert got.pop("train_seconds") > 0 and want.pop("train_seconds") > 0
    assert_identical(got, want)
    for p, q in zip(first.policy.parameters(), resumed.policy.parameters(), strict=True):
        torch.testing.assert_close(q, p, rtol=0, atol=0)


def test_training_on_from_a_checkpoint_matches_training_straight_through(tmp_path):
    """Five updates straight through, and three, a checkpoint, a new trainer and two more:
    the same weights and the same env state, bit for bit. The stop falls in stage II, in the
    middle of episodes, so the resumed run must fly on the saved episodes (the checkpoint
    holds the simulator's state), not draw new ones."""
    straight = Trainer(tiny_config(tmp_path / "a"), log=False)
    for _ in range(5):
        straight.update_once()
    first = Trainer(tiny_config(tmp_path / "b"), log=False)
    for _ in range(3):
        first.update_once()
    save_checkpoint(first.checkpoint_path, first.state())
    del first
    resumed = Trainer(tiny_config(tmp_path / "b"), resume=True, log=False)
    assert resumed.stage == 1  # stage I's 64 steps were spent by the second update
    for _ in range(2):
        resumed.update_once()
    assert resumed.updates == straight.updates == 5
    assert resumed.stage_steps == straight.stage_steps
    for p, q in zip(straight.policy.parameters(), resumed.policy.parameters(), strict=True):
        torch.testing.assert_close(q, p, rtol=0, atol=0)
    assert resumed.collector.snapshot() == straight.collector.snapshot()


def test_a_checkpoint_without_env_state_is_refused_by_name(tmp_path):
    trainer = Trainer(tiny_config(tmp_path), log=False)
    state = trainer.state()
    del state["collector"]
    save_checkpoint(trainer.checkpoint_path, state)
    with pytest.raises(ValueError, match="holds no env state"):
        Trainer(tiny_config(tmp_path), resume=True, log=False)


def test_a_vector_env_restored_from_a_snapshot_flies_on_identically():
    kwargs = dict(seed=3, density=0.25)
    env = ForestNavVectorEnv(5, **kwargs)
    env.reset(seed=8)
    rng = np.random.default_rng(0)
    for _ in range(60):
        env.step(rng.uniform(-0.5, 1.0, (5, 3)))
    saved = env.snapshot()
    other = ForestNavVectorEnv(5, **kwargs)
    other.reset(seed=77)
    obs = other.restore(saved)
    for k, v in env._observation().items():
        np.testing.assert_array_equal(obs[k], v)
    for _ in range(120):
        a = rng.uniform(-0.5, 1.0, (5, 3))
        mine, theirs = env.step(a), other.step(a)
        for x, y in zip(mine[1:4], theirs[1:4], strict=True):
            np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(mine[0]["image"], theirs[0]["image"])
    with pytest.raises(ValueError, match="another config"):
        ForestNavVectorEnv(5, seed=4, density=0.25).restore(saved)
    with pytest.raises(ValueError, match="of 5 envs"):
        ForestNavVectorEnv(4, **kwargs).restore(saved)


def test_the_curriculum_moves_from_ideal_to_async(tmp_path):
    trainer = Trainer(tiny_config(tmp_path), log=False)
    timings = []
    while not trainer.done():
        stats = trainer.update_once()
        timings.append(int(stats["stage"]))
    assert timings[0] == 0 and timings[-1] == 1
    assert trainer.stage_steps == [64, 64]
    # With no stage I budget (a warm start straight into async) no ideal update runs at all.
    trainer = Trainer(tiny_config(tmp_path / "b", stage1_env_steps=0), log=False)
    timings = []
    while not trainer.done():
        timings.append(int(trainer.update_once()["stage"]))
    assert set(timings) == {1} and trainer.stage_steps == [0, 64]


def test_each_stage_flies_the_timing_its_config_gives(tmp_path):
    # Two updates a stage: a sync decision is 10 ticks of the budget.
    config = tiny_config(tmp_path, stage_timings=("sync", "ideal"), stage1_env_steps=640)
    trainer = Trainer(config, log=False)
    seen = []
    while not trainer.done():
        seen.append((int(trainer.update_once()["stage"]), trainer.collector.env.step_dt))
    # sync holds each decision for a perception period; ideal decides every control step.
    first = dict(reversed(seen))  # the collector an update of each stage first flew
    assert first == {0: pytest.approx(0.1), 1: pytest.approx(0.01)}
    with pytest.raises(ValueError, match="stage_timings"):
        tiny_config(tmp_path / "b", stage_timings=("ideal", "fast"))


def test_bad_configs_raise(tmp_path):
    with pytest.raises(ValueError, match="unknown training config keys"):
        TrainConfig.from_dict({"numenvs": 3})
    with pytest.raises(ValueError, match="num_envs"):
        tiny_config(tmp_path, num_envs=0)
    with pytest.raises(ValueError, match="clip"):
        tiny_config(tmp_path, ppo={"clip": 2.0})
    # The timing is the curriculum's, stage by stage: an env that sets it is refused by name,
    # by the config and by a Trainer built on it.
    with pytest.raises(ValueError, match="stage_timings"):
        tiny_config(tmp_path, env={"timing": "sync"})
    bypassed = TrainConfig(out_dir=str(tmp_path / "run"), env={"perception_hz": 5.0})
    with pytest.raises(ValueError, match="perception_hz"):
        Trainer(bypassed, log=False)


def test_evaluation_reports_the_rates_and_exports_load(tmp_path):
    trainer = Trainer(tiny_config(tmp_path), log=False)
    trainer.run(progress=False)
    out = export_policy(trainer.checkpoint_path, tmp_path / "policy.pt")
    policy = load_policy(out)
    assert isinstance(policy, TEMPolicy) and not policy.training
    # A PPO policy flies its Beta's mean, from its checkpoint and from its exported file.
    assert policy.default_point_action == "mean"
    assert load_policy(trainer.checkpoint_path).default_point_action == "mean"
    # The file records the run: its budget, its config and the sensor of its last stage.
    assert policy_provenance(out) == (sum(trainer.stage_steps), json.dumps(asdict(trainer.config)))
    assert (
        policy_wall_time(out) == pytest.approx(trainer.train_seconds) and trainer.train_seconds > 0
    )
    sensor = policy_flight_record(out)["sensor"]
    assert (sensor["timing"], sensor["lidar"], sensor["range_noise_std"]) == (
        "async",
        "mid360",
        0.02,
    )
    result = evaluate(policy, trials=6, num_envs=3, density=0.2, speed=2.5, seed=7)
    assert result["trials"] == 6
    rates = ("success_rate", "collision_rate", "limit_rate", "timeout_rate")
    assert sum(result[k] for k in rates) == pytest.approx(1.0)
    assert result["mean_speed"] >= 0
    json.dumps(result)
    shipped = load_policy("pretrained")
    assert set(shipped.state_dict()) == set(TEMPolicy().state_dict())


@pytest.mark.slow
def test_the_pretrained_policy_flies_the_table_i_setting():
    """Opt-in (-m slow): the shipped policy on 128 evaluation worlds; BENCHMARKS.md has 1000."""
    result = evaluate(load_policy("pretrained"), trials=128, timing="ideal", seed=12345)
    # The floor sits about three standard errors (2.5-3.5 points on 128 worlds) below the
    # shipped policy's ideal-timing rate in BENCHMARKS.md.
    assert result["success_rate"] >= 0.84, result


def test_the_same_seed_gives_the_same_worlds_whatever_the_policy():
    def second_worlds(actions):
        """The world of each env's second episode (drawn at the step after its first ends)."""
        venv = ForestNavVectorEnv(2, seed=0, v_des=3.0)
        venv.reset(seed=99)
        worlds = [None, None]
        ended_last = np.zeros(2, bool)
        for _ in range(5000):
            _, _, te, tr, _ = venv.step(actions)
            for i in np.flatnonzero(ended_last):
                if worlds[i] is None:
                    worlds[i] = venv.batch.boxes(i)
            ended_last = te | tr
            if all(w is not None for w in worlds):
                return worlds
        raise AssertionError("episodes did not end")

    climb = np.tile([[0.0, 0.0, 1.0]], (2, 1)).astype(np.float32)
    dash = np.tile([[1.0, 0.2, 0.0]], (2, 1)).astype(np.float32)
    for a, b in zip(second_worlds(climb), second_worlds(dash), strict=True):
        np.testing.assert_array_equal(a, b)


def test_configs_load_from_json_and_toml(tmp_path):
    (tmp_path / "c.json").write_text('{"num_envs": 3, "hidden_dims": [16, 16]}')
    (tmp_path / "c.toml").write_text("num_envs = 5\nrollout_steps = 4\n[ppo]\nclip = 0.2\n")
    j = TrainConfig.from_file(tmp_path / "c.json")
    t = TrainConfig.from_file(tmp_path / "c.toml")
    assert (j.num_envs, j.hidden_dims) == (3, (16, 16))
    assert (t.num_envs, t.rollout_steps, t.ppo) == (5, 4, {"clip": 0.2})


@pytest.mark.slow
def test_a_tiny_run_learns_to_reach_a_goal_in_an_empty_world(tmp_path):
    """PPO end to end on a trivial task: 2 m straight to the goal, no obstacles. The random
    initial policy hovers (timeouts); after 80 updates (82k steps, under a minute on one core)
    the deterministic policy flies to the goal (seeds 0, 1 and 2 all did by update 40).

    The task is made trivial on purpose, each choice measured: with sideways commands of up
    to 2 m/s the speed band's bonus paid for flying sideways and runs flew out of the area;
    with a limit penalty of -20 ending the episode early cost less than hovering slowly until
    the time limit, and runs learned to leave (with a 3 m path, seeds 0-2 failed at update 120).
    """
    env = dict(
        density=0.0,
        path_length=2.0,
        width=4.0,
        lateral=0.0,
        v_des=(1.5, 1.5),
        v_max=(2.0, 0.3, 0.3),
        terminal_rewards=(50.0, -20.0, -100.0),
    )
    cfg = TrainConfig(
        out_dir=str(tmp_path / "tiny"),
        num_envs=16,
        rollout_steps=64,
        stage1_env_steps=10**7,
        stage2_env_steps=0,
        hidden_dims=(32,),
        env=env,
        ppo=dict(minibatches=2, epochs=4, learning_rate=3e-3, gamma=0.995),
        torch_threads=1,
        seed=0,
    )
    trainer = Trainer(cfg, log=False)
    flight = dict(trials=16, num_envs=16, speed=1.5, timing="ideal", seed=5)
    flight.update({k: v for k, v in env.items() if k != "v_des"})
    assert evaluate(trainer.policy, **flight)["success_rate"] == 0.0
    for _ in range(80):
        trainer.update_once()
    assert evaluate(trainer.policy, **flight)["success_rate"] >= 0.5


def test_training_logs_without_tensorboard_name_the_install_command(tmp_path, monkeypatch, capsys):
    import importlib.util

    from asyncnav import cli

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util,
        "find_spec",
        lambda name, *a: None if name == "tensorboard" else real(name, *a),
    )
    with pytest.raises(ImportError, match=r"Trainer\(log=True\).*pip install 'asyncnav\[train\]'"):
        Trainer(tiny_config(tmp_path / "run"), log=True)
    assert not (tmp_path / "run").exists()  # it failed before doing any work
    assert cli.main(["train", "--out", str(tmp_path / "cli")]) == 2
    err = capsys.readouterr().err
    assert "asyncnav train" in err and "pip install 'asyncnav[train]'" in err


def test_a_curriculum_of_any_stages_flies_each_with_its_timing_and_budget(tmp_path):
    stages = [
        {"timing": "ideal", "env_steps": 64},
        # Budgets count control ticks: a 5 Hz sync decision is 20, so 1,280 is two updates.
        {"timing": "sync", "env_steps": 1280, "perception_hz": 5.0},
        {"timing": "async", "env_steps": 32, "success": 0.5, "window": 10},
    ]
    trainer = Trainer(tiny_config(tmp_path, stages=stages), log=False)
    assert [s.timing for s in trainer.stages] == ["ideal", "sync", "async"]
    seen = []
    while not trainer.done():
        seen.append((int(trainer.update_once()["stage"]), trainer.collector.env.step_dt))
    assert trainer.stage_steps == [64, 1280, 32]
    # The collector after each stage's first update (two updates a stage: still its own).
    first = dict(reversed(seen))
    # ideal decides every 10 ms; sync once per frame of its 5 Hz; async every 10 ms
    assert first == {0: pytest.approx(0.01), 1: pytest.approx(0.2), 2: pytest.approx(0.01)}
    # One stage: the sync baseline alone.
    alone = Trainer(tiny_config(tmp_path / "b", stages=[stages[1]]), log=False)
    while not alone.done():
        alone.update_once()
    assert alone.stage_steps == [1280]
    # A checkpoint of another curriculum does not resume into this one.
    alone.config.out_dir = str(tmp_path / "b")
    from asyncnav.checkpoint import save_checkpoint

    save_checkpoint(alone.checkpoint_path, alone.state())
    with pytest.raises(ValueError, match="stages differ"):
        Trainer(tiny_config(tmp_path / "b", stages=stages), resume=True, log=False)
    for bad, rule in [
        ([], "at least one"),
        ([{"timing": "fast", "env_steps": 8}], "stage 0: timing"),
        ([{"timing": "ideal", "env_steps": 8, "success": 1.5}], "stage 0: 0 < success"),
        ([{"timing": "ideal", "env_steps": 8, "env": {"timing": "sync"}}], "stage 0: env sets"),
    ]:
        with pytest.raises(ValueError, match=rule):
            tiny_config(tmp_path / "c", stages=bad)


def test_a_stage_flies_its_own_env_keywords_over_the_configs(tmp_path):
    stages = [
        {"timing": "ideal", "env_steps": 32, "env": {"density": 0.0}},
        {"timing": "async", "env_steps": 32},
    ]
    trainer = Trainer(tiny_config(tmp_path, stages=stages), log=False)  # env density 0.1
    counts = []
    while not trainer.done():
        trainer.update_once()
        counts.append(len(trainer.collector.env.batch.boxes(0)))
    first = Trainer(tiny_config(tmp_path / "b", stages=stages), log=False)
    assert len(first.collector.env.batch.boxes(0)) == 0  # stage I: an empty world
    assert counts[-1] > 0  # stage II: the config's forest


@pytest.mark.parametrize("name", PPO_RECIPES)
def test_each_shipped_ppo_recipe_trains_as_its_command_says(tmp_path, name):
    """``asyncnav train --recipe NAME`` loads the recipe (and, for the fine-tune, the shipped
    policy it starts from) and trains: two updates at 8 envs, through both stages of the
    from-scratch curriculum."""
    from asyncnav.cli import main
    from asyncnav.recipes import ppo_recipe_path

    out = tmp_path / name
    steps = 8 * TrainConfig.from_file(ppo_recipe_path(name)).rollout_steps
    args = ["train", "--recipe", name, "--out", str(out), "--envs", "8", "--max-updates", "2"]
    if name == "ppo-scratch":
        args += ["--stage1-steps", str(steps)]
    assert main(args) == 0
    state = load_checkpoint(out / "checkpoint.pt")
    assert state["updates"] == 2
    expected = [steps, steps] if name == "ppo-scratch" else [2 * steps]
    assert state["stage_steps"] == expected
    if name == "ppo-finetune":
        start = load_policy("proposed").state_dict()
        moved = [not torch.equal(start[k], v) for k, v in state["model"].items()]
        assert any(moved) and all(start[k].shape == v.shape for k, v in state["model"].items())


def test_a_fine_tune_anchored_to_its_start_reports_the_kl_from_zero(tmp_path):
    base = Trainer(tiny_config(tmp_path / "base"), log=False)
    base.update_once()
    save_checkpoint(base.checkpoint_path, base.state())
    start = export_policy(base.checkpoint_path, tmp_path / "start.pt")
    tuned = Trainer(
        tiny_config(tmp_path / "tuned", init_policy=str(start), ppo=dict(anchor_kl=0.5)),
        log=False,
    )
    stats = [tuned.update_once() for _ in range(2)]
    assert 0 <= stats[0]["anchor_kl"] < stats[1]["anchor_kl"]  # the policy moves, the anchor not
    for p, q in zip(tuned.learner.anchor.parameters(), base.policy.parameters(), strict=True):
        torch.testing.assert_close(p, q, rtol=0, atol=0)
    with pytest.raises(ValueError, match="anchors to init_policy"):
        Trainer(tiny_config(tmp_path / "bare", ppo=dict(anchor_kl=0.5)), log=False)


def test_a_stage_may_set_its_own_minibatch_count(tmp_path):
    stages = [
        {"timing": "ideal", "env_steps": 32, "minibatches": 4},
        {"timing": "async", "env_steps": 32},
    ]
    trainer = Trainer(tiny_config(tmp_path, stages=stages), log=False)  # ppo: 2 x 2
    assert trainer.update_once()["steps"] == 2 * 4
    assert trainer.update_once()["steps"] == 2 * 2


def test_a_stage_without_the_tem_shows_the_network_a_fresh_frames_code(tmp_path):
    stages = [
        {"timing": "async", "env_steps": 32, "use_tem": False},
        {"timing": "async", "env_steps": 32},
    ]
    trainer = Trainer(tiny_config(tmp_path, stages=stages), log=False)
    batch, _ = trainer.collector.collect(16, trainer.learner.value_normalizer, 0.99, 0.95)
    assert batch.aoi.abs().max() == 0  # async frames are 10-130 ms old; shown as 0
    trainer.update_once()
    trainer.update_once()  # on to stage II: the true ages
    batch, _ = trainer.collector.collect(16, trainer.learner.value_normalizer, 0.99, 0.95)
    assert batch.aoi.max() > 0.01
    with pytest.raises(ValueError, match="use_tem true needs a network with a TEM"):
        tiny_config(tmp_path / "b", use_tem=False, stages=[{**stages[1], "use_tem": True}])


def test_a_run_trains_and_saves_the_tem_frequency_its_config_names(tmp_path):
    from asyncnav.models.io import export_policy, load_policy

    trainer = Trainer(tiny_config(tmp_path, tem_frequency=10.0), log=False)
    assert trainer.policy.tem_frequency == 10.0
    trainer.run(progress=False, max_updates=1)
    checkpoint = tmp_path / "run" / "checkpoint.pt"
    assert load_policy(checkpoint).tem_frequency == 10.0
    assert load_policy(export_policy(checkpoint, tmp_path / "p.pt")).tem_frequency == 10.0
    with pytest.raises(ValueError, match="tem_frequency"):
        tiny_config(tmp_path / "b", tem_frequency=0.0)


def test_the_learner_device_resolves_and_refuses_a_missing_gpu(tmp_path, monkeypatch):
    from asyncnav.learning.trainer import resolve_device

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert resolve_device("auto") == torch.device("cpu")
    with pytest.raises(ValueError, match="no CUDA device"):
        resolve_device("cuda")
    with pytest.raises(ValueError, match="device cpu, cuda"):
        tiny_config(tmp_path, device="tpu")
    trainer = Trainer(tiny_config(tmp_path, device="auto"), log=False)
    assert next(trainer.policy.parameters()).device.type == "cpu"


def test_a_rollouts_reward_terms_are_the_sums_of_the_steps_it_trains_on():
    torch.manual_seed(0)
    env = ForestNavVectorEnv(num_envs=4, density=0.3, v_des=4.0, path_length=3.0)
    policy = TEMPolicy(hidden_dims=(16,))
    collector = RolloutCollector(env, policy, seed=3)
    seen = []  # (reward_terms, trained) of each step, reference bookkeeping beside the log's
    step = env.step
    resetting = np.zeros(4, bool)

    def recording_step(action):
        nonlocal resetting
        out = step(action)
        seen.append((out[4]["reward_terms"].copy(), ~resetting))
        resetting = out[2] | out[3]
        return out

    env.step = recording_step
    batch, log = collector.collect(1500, RunningMeanStd(), 0.99, 0.95)
    expected = sum(terms[trained].sum(0, dtype=np.float64) for terms, trained in seen)
    assert log.reward_steps == len(batch.states) == sum(int(t.sum()) for _, t in seen)
    np.testing.assert_allclose(log.reward_term_sums, expected, rtol=1e-9)
    assert log.episodes > 0  # short flights: some episodes ended, and their next steps were cut
    assert log.reward_steps < 1500 * 4


def test_the_success_window_counts_the_last_episodes_pro_rata():
    window = SuccessWindow(10)
    window.add(8, 8)  # eight successes
    assert not window.full and window.rate == 1.0
    window.add(0, 4)  # four failures: the window holds the last 10, 6 of the first update's
    assert window.full and window.rate == pytest.approx((6 + 0) / 10)
    window.add(10, 20)  # an update alone fills it: the older ones drop out
    assert window.rate == pytest.approx(0.5) and len(window.counts) == 1
    window.add(5, 0)  # an update in which nothing ended changes nothing
    assert window.rate == pytest.approx(0.5)
    back = SuccessWindow.from_state(10, window.state())
    assert back.rate == window.rate and back.counts == window.counts
    # A window saved as 0/1 outcomes (older checkpoints) comes back as their count.
    assert SuccessWindow.from_state(4, [1, 0, 1, 1]).rate == pytest.approx(0.75)
    # Brute force: the pro-rata rate is the mean over every order of the oldest update.
    counts = [(3, 5), (1, 4), (2, 3)]
    window = SuccessWindow(9, counts)
    outcomes = [[1] * s + [0] * (e - s) for s, e in counts]
    oldest = outcomes[0]
    orders = set(itertools.permutations(oldest))
    means = [np.mean((list(order) + outcomes[1] + outcomes[2])[-9:]) for order in orders]
    assert window.rate == pytest.approx(np.mean(means))


def test_a_stage_with_a_success_rule_ends_once_its_window_reaches_it(tmp_path):
    stages = [
        {"timing": "ideal", "env_steps": 10_000, "success": 0.01, "window": 1},
        {"timing": "async", "env_steps": 32},
    ]
    trainer = Trainer(tiny_config(tmp_path, stages=stages), log=False)
    trainer.recent.add(1, 1)  # as if an episode had just succeeded
    stats = trainer.update_once()
    assert stats["episodes"] == 0  # 80 ms of flight from hover: no episode ends
    # A window of one success reaches the rule: the stage ends long before its budget.
    assert trainer.stage == 1 and trainer.stage_steps == [32, 0]
    never = Trainer(
        tiny_config(
            tmp_path / "b", stages=[{**stages[0], "success": 1.0, "env_steps": 64}, stages[1]]
        ),
        log=False,
    )
    while never.stage == 0:
        never.update_once()
    assert never.stage_steps[0] == 64  # a rate never reached: the budget ends the stage


def test_a_resume_with_another_config_is_refused_by_its_fields(tmp_path):
    first = Trainer(tiny_config(tmp_path), log=False)
    first.update_once()
    save_checkpoint(first.checkpoint_path, first.state())
    record = (tmp_path / "run" / "config.json").read_text()
    with pytest.raises(ValueError, match="num_envs, seed"):
        Trainer(tiny_config(tmp_path, num_envs=8, seed=3), resume=True, log=False)
    # Where it runs, its threads and its budgets may change; its record stays the first's.
    longer = Trainer(
        tiny_config(tmp_path, stage2_env_steps=640, torch_threads=1), resume=True, log=False
    )
    assert longer.updates == 1 and longer.budget(1) == 640
    assert (tmp_path / "run" / "config.json").read_text() == record
    assert resume_changes({"hidden_dims": [32]}, {"hidden_dims": (32,), "later_field": 1}) == []


def test_a_sync_stage_counts_its_budget_in_control_ticks(tmp_path):
    stages = [{"timing": "sync", "env_steps": 640}]
    trainer = Trainer(tiny_config(tmp_path, stages=stages), log=False)
    assert trainer.ticks_per_step == 10
    stats = trainer.update_once()  # 4 envs x 8 decisions of 10 ticks
    assert trainer.stage_steps == [320] and stats["env_steps"] == 320


def test_a_snapshot_with_a_non_finite_vehicle_state_is_refused_and_changes_nothing():
    env = ForestNavVectorEnv(2, seed=3)
    env.reset(seed=3)
    env.step(np.full((2, 3), 0.5))
    saved = env.snapshot()
    words = np.frombuffer(saved["simulator"], np.uint8).copy()
    # The first vehicle state word follows the header (version, env count, seed, episodes).
    state = env._batch.snapshot()
    assert state == saved["simulator"]
    before = env._observation()
    damaged = None
    for offset in range(0, 128, 4):  # the first float32 word that is a vehicle state's
        trial = words.copy()
        trial[offset : offset + 4] = np.frombuffer(np.float32(np.nan).tobytes(), np.uint8)
        try:
            ForestNavVectorEnv(2, seed=3).restore({**saved, "simulator": trial.tobytes()})
        except ValueError as e:
            if "must be finite" in str(e):
                damaged = trial
                break
    assert damaged is not None, "no word of the snapshot's head is refused as non-finite"
    with pytest.raises(ValueError, match="vehicle state words must be finite"):
        env.restore({**saved, "simulator": damaged.tobytes()})
    after = env._observation()
    for k in before:
        np.testing.assert_array_equal(after[k], before[k], err_msg=k)
    env.step(np.full((2, 3), 0.5))  # and it flies on
