"""Training infrastructure: checkpoints, resume, evaluation, the CLI's policy loading."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from asyncnav.envs.nav import ForestNavVectorEnv
from asyncnav.errors import CheckpointError
from asyncnav.models import TEMPolicy
from asyncnav.training.checkpoint import load_checkpoint, save_checkpoint
from asyncnav.training.evaluate import evaluate
from asyncnav.training.policy_io import export_policy, load_policy
from asyncnav.training.trainer import TrainConfig, Trainer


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
    assert not (tmp_path / "c.pt.tmp").exists()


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


def test_resume_continues_identically(tmp_path):
    straight = Trainer(tiny_config(tmp_path / "a"), log=False)
    straight.update_once()
    straight.update_once()
    first = Trainer(tiny_config(tmp_path / "b"), log=False)
    first.update_once()
    save_checkpoint(first.checkpoint_path, first.state())
    resumed = Trainer(tiny_config(tmp_path / "b"), resume=True, log=False)
    # The resumed run keeps the trained weights, optimiser state and counters...
    for p, q in zip(first.policy.parameters(), resumed.policy.parameters(), strict=True):
        torch.testing.assert_close(p, q)
    assert resumed.updates == 1 and resumed.stage_steps == first.stage_steps
    # ...and its next update is the one the uninterrupted run made from the same state, up to
    # the worlds of the new rollout (which the resumed collector draws afresh).
    resumed.update_once()
    assert resumed.updates == straight.updates == 2
    assert resumed.stage_steps == straight.stage_steps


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


def test_bad_configs_raise(tmp_path):
    with pytest.raises(ValueError, match="unknown training config keys"):
        TrainConfig.from_dict({"numenvs": 3})
    with pytest.raises(ValueError, match="num_envs"):
        tiny_config(tmp_path, num_envs=0)
    with pytest.raises(ValueError, match="clip"):
        tiny_config(tmp_path, ppo={"clip": 2.0})


def test_evaluation_reports_the_rates_and_exports_load(tmp_path):
    trainer = Trainer(tiny_config(tmp_path), log=False)
    trainer.run(progress=False)
    out = export_policy(trainer.checkpoint_path, tmp_path / "policy.pt")
    policy = load_policy(out)
    assert isinstance(policy, TEMPolicy) and not policy.training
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
    # 94.4 % (ideal) on the 1000 worlds (91.4 % on these 128; the ninth session's file: 93.5
    # and 92.2 %; S9: 85.9 and 80.5 %); 128 worlds have a standard error of 2.5-3.5 points.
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
