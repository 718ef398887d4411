"""The gap-following pilot against hand-worked scenes, DAgger (both teachers), the mirror
augmentation, and the PPO warm start."""

from __future__ import annotations

import dataclasses
import json
import queue
import threading

import numpy as np
import pytest
import torch
from reference import rotation_matrix

from asyncnav.cli import main
from asyncnav.learning import PPOConfig, PPOLearner
from asyncnav.learning.imitation import (
    Dataset,
    ImitationConfig,
    Rollout,
    behaviour_loss,
    collect_in_workers,
    collect_worker,
    fit,
    imitate,
    make_teacher,
    mirror_samples,
    mode_error,
)
from asyncnav.learning.trainer import TrainConfig, Trainer
from asyncnav.models import TEMPolicy
from asyncnav.models.io import load_policy, save_policy
from asyncnav.pilots import GapFollower
from asyncnav.workers import Channel

from test_ppo import fixed_batch
from test_training import tiny_config

N_THETA = 60
THETA = -np.pi / 2 + (np.arange(N_THETA) + 0.5) * np.pi / N_THETA  # column azimuths


def scene(ranges_per_column, goal=(20.0, 0.0, 0.0), v_des=2.5, a_prev=(0.0, 0.0, 0.0)):
    """One observation: every row of column c reads ranges_per_column[c]."""
    image = np.broadcast_to(np.asarray(ranges_per_column, np.float32), (1, 1, 13, N_THETA))
    state = np.zeros((1, 17), np.float32)
    state[0, :3] = goal
    state[0, 3] = 1.0  # identity quaternion
    state[0, 13:16] = a_prev
    state[0, 16] = v_des
    return image.copy(), state


def heading_and_speed(action):
    v = action[0, :2] * 5.0
    return np.arctan2(v[1], v[0]), np.hypot(v[0], v[1])


def test_open_space_flies_at_the_goal_bearing_at_the_desired_speed():
    pilot = GapFollower()
    for bearing in (0.0, 0.4, -0.9):
        goal = (15 * np.cos(bearing), 15 * np.sin(bearing), 0.0)
        heading, speed = heading_and_speed(pilot.actions(*scene(np.full(N_THETA, 10.0), goal)))
        # The nearest column centre to the bearing (3 deg columns).
        assert abs(heading - bearing) <= np.pi / 120 + 1e-6
        assert speed == pytest.approx(2.5, rel=1e-5)


def test_a_tree_ahead_is_passed_with_the_clearance_radius():
    pilot = GapFollower()
    ranges = np.full(N_THETA, 10.0)
    ranges[29:31] = 3.0  # a trunk 3 m straight ahead (columns at -1.5 and +1.5 deg)
    heading, speed = heading_and_speed(pilot.actions(*scene(ranges)))
    # Brute force: the smallest |theta| whose distance to both returns exceeds the blocked
    # half-width asin(0.75 / 3) plus half a column.
    blocked = np.arcsin(0.75 / 3.0) + 0.5 * np.pi / 60
    free = [t for t in THETA if all(abs(t - THETA[c]) > blocked for c in (29, 30))]
    assert abs(heading) == pytest.approx(min(abs(t) for t in free), abs=1e-6)
    assert speed == pytest.approx(2.5, rel=1e-5)


def test_hysteresis_keeps_the_side_it_turned_to():
    pilot = GapFollower()
    ranges = np.full(N_THETA, 10.0)
    ranges[29:31] = 3.0  # symmetric: either side is as near the goal
    left = heading_and_speed(pilot.actions(*scene(ranges, a_prev=(0.3, 0.2, 0.0))))[0]
    right = heading_and_speed(pilot.actions(*scene(ranges, a_prev=(0.3, -0.2, 0.0))))[0]
    assert left > 0 > right


def brute_force_free(ranges, radius=0.75):
    """free[c] = min range over the returns whose blocked half-width covers column c."""
    free = []
    for t in THETA:
        hits = [
            r
            for tc, r in zip(THETA, ranges, strict=True)
            if abs(t - tc) <= np.arcsin(min(1.0, radius / r)) + 0.5 * np.pi / N_THETA
        ]
        free.append(min(hits, default=np.inf))
    return np.array(free)


def test_blocked_everywhere_takes_the_freest_direction_slowly_and_follows_the_height():
    pilot = GapFollower()
    rng = np.random.default_rng(3)
    for _ in range(5):
        ranges = rng.uniform(0.6, 1.8, N_THETA)  # nothing free for half the 3.75 m look-ahead
        free = brute_force_free(ranges)
        assert free.max() < 0.5 * 3.75
        action = pilot.actions(*scene(ranges, goal=(20.0, 0.0, 0.5)))
        heading, speed = heading_and_speed(action)
        assert heading == pytest.approx(THETA[free.argmax()], abs=1e-6)
        assert speed == pytest.approx(2.5 * max(0.25, free.max() / 3.75), rel=1e-5)
        assert action[0, 2] == pytest.approx(1.5 * 0.5 / 2.0, rel=1e-5)


def test_bad_observations_raise():
    pilot = GapFollower()
    image, state = scene(np.full(N_THETA, 10.0))
    with pytest.raises(ValueError, match="state \\(N, 17\\)"):
        pilot.actions(image, state[:, :10])
    with pytest.raises(ValueError, match="image \\(N, 1, n_phi, n_theta\\)"):
        pilot.actions(image[0], state)


def test_behaviour_loss_falls_on_fixed_labels():
    torch.manual_seed(0)
    policy = TEMPolicy(hidden_dims=(64,))
    g = torch.Generator().manual_seed(0)
    image = torch.rand(64, 1, 13, 60, generator=g) * 10
    state = torch.randn(64, 17, generator=g)
    aoi = torch.zeros(64)
    # Labels that depend on the input: the sign of the goal offset's y picks one of two actions.
    label = torch.where(
        state[:, 1:2] > 0, torch.tensor([0.6, 0.4, 0.0]), torch.tensor([0.6, -0.4, 0.0])
    )
    opt = torch.optim.Adam(policy.parameters(), lr=1e-3)
    before = behaviour_loss(policy, image, state, aoi, label).item()
    for _ in range(150):
        opt.zero_grad()
        behaviour_loss(policy, image, state, aoi, label).backward()
        opt.step()
    after = behaviour_loss(policy, image, state, aoi, label).item()
    # Uniform actions score 3 ln 2 = 2.08; a sharp fit of the two labels scores far below 0.
    assert after < -1.0 < before, (before, after)


def test_mode_error_and_the_mode_loss_use_the_beta_mode():
    torch.manual_seed(1)
    policy = TEMPolicy(hidden_dims=(16,)).eval()
    image, state = torch.rand(8, 1, 13, 60) * 10, torch.randn(8, 17)
    aoi, label = torch.zeros(8), torch.rand(8, 3) * 2 - 1
    with torch.no_grad():
        dist, _ = policy(policy.encode(image), state, aoi)
        a, b = dist.concentration1, dist.concentration0
        mode = 2 * (a - 1) / (a + b - 2) - 1  # the Beta's mode, mapped to [-1, 1]
        nll = behaviour_loss(policy, image, state, aoi, label)
        with_mode = behaviour_loss(policy, image, state, aoi, label, mode_weight=2.0)
    assert mode_error(policy, image, state, aoi, label, batch=3) == pytest.approx(
        float((mode - label).abs().mean()), rel=1e-5
    )
    expected = nll + 2.0 * (mode - label).pow(2).sum(-1).mean()
    assert float(with_mode) == pytest.approx(float(expected), rel=1e-5)


@pytest.mark.parametrize("teacher, channels", [("planner", (4, 8, 16)), ("gap", (8, 16, 32))])
def test_dagger_runs_and_its_policy_round_trips(tmp_path, teacher, channels):
    cfg = ImitationConfig(
        num_envs=4,
        iterations=2,
        steps_per_iteration=20,
        gradient_steps=5,
        hidden_dims=(32,),
        teacher=teacher,
        cnn_channels=channels,
        mode_loss_weight=1.0,
    )
    policy, history = imitate(cfg, log=lambda _: None)
    assert [h["iteration"] for h in history] == [0, 1]
    assert history[0]["p_expert"] == 1.0 and history[1]["p_expert"] == 0.5
    assert history[-1]["samples"] == 2 * 4 * 10 and history[-1]["env_steps"] == 160
    assert all(0 <= h["fresh_mode_error"] <= 2 for h in history)
    path = save_policy(policy, tmp_path / "bc.pt", trained_env_steps=160, recipe="test")
    back = load_policy(path)
    assert back.cnn.channels == channels
    for a, b in zip(policy.state_dict().values(), back.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b)
    with pytest.raises(ValueError, match="iterations >= 1"):
        imitate(ImitationConfig(iterations=0))
    with pytest.raises(ValueError, match="final_gradient_steps >= 0"):
        imitate(ImitationConfig(final_gradient_steps=-1))
    with pytest.raises(ValueError, match="teacher in planner/kinodynamic/gap"):
        imitate(ImitationConfig(teacher="oracle"))
    with pytest.raises(ValueError, match="unknown imitation config keys"):
        ImitationConfig.from_dict({"iterations": 1, "typo": 3})


def test_trainer_starts_from_a_policy_file_and_warms_up_the_critic_alone(tmp_path):
    source = TEMPolicy(hidden_dims=(32,))
    path = save_policy(source, tmp_path / "init.pt", trained_env_steps=0)
    cfg = tiny_config(
        tmp_path,
        stage2_env_steps=0,
        ppo=dict(minibatches=2, epochs=1),
        init_policy=str(path),
        critic_warmup_updates=1,
    )
    trainer = Trainer(cfg, log=False)
    for a, b in zip(
        source.state_dict().values(), trainer.policy.state_dict().values(), strict=True
    ):
        torch.testing.assert_close(a, b)
    before = {k: v.clone() for k, v in trainer.policy.state_dict().items()}
    trainer.update_once()  # a critic-only update
    after = trainer.policy.state_dict()
    changed = {k for k in before if not torch.equal(before[k], after[k])}
    assert changed == {"critic.weight", "critic.bias"}
    trainer.update_once()  # a full update moves the actor too
    assert not torch.equal(after["actor.linear.weight"], before["actor.linear.weight"])
    no_tem = TEMPolicy(hidden_dims=(32,), use_tem=False)
    mismatch = save_policy(no_tem, tmp_path / "x.pt", trained_env_steps=0)
    with pytest.raises(ValueError, match="use_tem"):
        Trainer(TrainConfig.from_dict({**cfg.__dict__, "init_policy": str(mismatch)}), log=False)
    wider = save_policy(TEMPolicy(hidden_dims=(64,)), tmp_path / "w.pt", trained_env_steps=0)
    with pytest.raises(ValueError, match="does not fit"):
        Trainer(TrainConfig.from_dict({**cfg.__dict__, "init_policy": str(wider)}), log=False)


def test_critic_only_update_moves_only_the_critic_head():
    torch.manual_seed(0)
    policy = TEMPolicy(hidden_dims=(32,))
    learner = PPOLearner(policy, PPOConfig(epochs=1, minibatches=1))
    batch = fixed_batch(policy, m=64, frames=8)
    before = {k: v.clone() for k, v in policy.state_dict().items()}
    learner.update(batch, critic_only=True)
    changed = {k for k, v in policy.state_dict().items() if not torch.equal(before[k], v)}
    assert changed == {"critic.weight", "critic.bias"}


def test_cli_imitate_writes_a_loadable_policy_and_its_history(tmp_path, capsys):
    config = tmp_path / "bc.json"
    config.write_text(
        json.dumps(dict(num_envs=2, steps_per_iteration=10, gradient_steps=2, hidden_dims=[16]))
    )
    out = tmp_path / "bc.pt"
    assert main(["imitate", "--config", str(config), "--out", str(out), "--iterations", "1"]) == 0
    assert "policy:" in capsys.readouterr().out
    assert load_policy(out).use_tem
    history = json.loads(out.with_suffix(".history.json").read_text())
    assert len(history) == 1 and history[0]["samples"] == 2 * 5
    assert main(["imitate", "--config", str(config), "--out", str(out), "--iterations", "0"]) == 2
    work = tmp_path / "work"
    args = ["imitate", "--config", str(config), "--out", str(out), "--iterations", "1"]
    assert main([*args, "--work-dir", str(work)]) == 0
    assert json.loads((work / "config.json").read_text())["num_envs"] == 2


def test_the_packaged_recipes_parse():
    from importlib import resources

    from asyncnav.learning.config_files import read_config_file

    recipes = resources.files("asyncnav") / "data" / "recipes"
    ImitationConfig.from_dict(read_config_file(str(recipes / "imitate.json")))
    cfg = TrainConfig.from_file(str(recipes / "ppo-finetune.json"))
    assert cfg.init_policy and cfg.critic_warmup_updates > 0


def test_the_four_models_recipes_differ_only_in_what_the_paper_varies():
    from asyncnav.learning.config_files import read_config_file
    from asyncnav.recipes import FIG4_MODELS, recipe_path

    configs = {name: read_config_file(recipe_path(name)) for name in FIG4_MODELS}
    for data in configs.values():
        ImitationConfig.from_dict(data)
    proposed = configs["proposed"]
    assert (proposed["timing"], proposed["use_tem"]) == ("async", True)
    assert proposed["env"]["v_des"] == [1.0, 4.0] and proposed["env"]["density"] == [0.1, 0.3]
    assert proposed["env"]["lidar"] == "mid360"

    def differences(name):
        return {
            k
            for k in proposed.keys() | configs[name].keys()
            if proposed.get(k) != configs[name].get(k)
        }

    assert differences("ideal") == {"timing"} and configs["ideal"]["timing"] == "ideal"
    assert differences("no-tem") == {"use_tem"} and not configs["no-tem"]["use_tem"]
    # The baseline decides once per 10 Hz frame: a tenth of the steps, each kept, the noise
    # correlated over a decision as over ten control steps.
    sync = configs["sync"]
    assert differences("sync") == {
        "timing",
        "use_tem",
        "steps_per_iteration",
        "keep_every",
        "noise_correlation",
    }
    assert sync["steps_per_iteration"] * 10 == proposed["steps_per_iteration"]
    assert sync["keep_every"] == 1 and (sync["timing"], sync["use_tem"]) == ("sync", False)
    with pytest.raises(ValueError, match="recipe must be one of"):
        recipe_path("fast")


def test_the_four_models_refinements_differ_only_in_timing_and_fly_the_same_ticks():
    from asyncnav.learning.config_files import read_config_file
    from asyncnav.learning.refine import RefineConfig
    from asyncnav.recipes import FIG4_MODELS, refine_recipe_path

    configs = {
        n: RefineConfig.from_dict(read_config_file(refine_recipe_path(n))) for n in FIG4_MODELS
    }
    proposed = configs["proposed"]
    assert proposed.v_des == (1.0, 4.0) and proposed.env == {"density": [0.1, 0.3]}
    assert configs["no-tem"] == proposed
    assert configs["ideal"] == dataclasses.replace(proposed, timing="ideal")
    sync = configs["sync"]
    assert dataclasses.replace(sync, timing="async", steps=proposed.steps, ideal_rounds=4) == (
        proposed
    )
    # env_steps counts control ticks: a sync decision spans ten, so both fly the same budget.
    assert sync.env_steps() == proposed.env_steps() == 8 * 256 * 4000 + 4 * 256 * 4000


def test_a_privileged_teacher_sees_every_frame_while_the_async_student_flies():
    class Recorder(GapFollower):
        def actions(self, image, state):
            seen.append(image[0].copy())
            return super().actions(image, state)

    seen: list[np.ndarray] = []
    cfg = ImitationConfig(
        num_envs=2,
        iterations=1,
        steps_per_iteration=60,
        gradient_steps=1,
        timing="async",
        teacher_timing="ideal",
        hidden_dims=(16,),
    )
    imitate(cfg, Recorder(), log=lambda _: None)
    changed = sum(not np.array_equal(a, b) for a, b in zip(seen[:-1], seen[1:], strict=True))
    # An ideal frame every 10 ms step (a moving vehicle sees a new image each time); the async
    # student's own image would change about 6 times in 60 steps.
    assert changed >= 50, changed
    with pytest.raises(ValueError, match="teacher_timing"):
        imitate(ImitationConfig(teacher_timing="sometimes"))


def test_the_mirror_reflects_attitude_and_commutes_with_the_gap_follower():
    rng = np.random.default_rng(4)
    n = 64
    # Open space with three trunks each: the pilot's choice is then a unique argmin (in a
    # cluttered image equal free distances tie, and argmax keeps the first of a tie).
    image = np.full((n, 1, 13, N_THETA), 10.0, np.float32)
    for k in range(n):
        for c in rng.choice(N_THETA - 1, 3, replace=False):
            image[k, 0, :, c : c + 2] = rng.uniform(2.0, 8.0)
    state = rng.normal(size=(n, 17)).astype(np.float32)
    state[:, 0] = np.abs(state[:, 0]) * 5 + 1  # goals ahead
    q = rng.normal(size=(n, 4))
    state[:, 3:7] = q / np.linalg.norm(q, axis=1, keepdims=True)
    state[:, 16] = rng.uniform(1, 4, n)
    pilot = GapFollower()
    label = torch.from_numpy(pilot.actions(image, state))
    flip = torch.ones(n, dtype=torch.bool)
    m_image, m_state, m_label = mirror_samples(
        torch.from_numpy(image), torch.from_numpy(state), label, flip
    )
    # The pilot in the mirrored world does the mirror of what it does in the world.
    mirrored_action = pilot.actions(m_image.numpy(), m_state.numpy())
    np.testing.assert_allclose(mirrored_action, m_label.numpy(), atol=1e-6)
    # The mirrored quaternion is the reflected rotation S R S, S = diag(1, -1, 1).
    s = np.diag([1.0, -1.0, 1.0])
    for k in range(4):
        np.testing.assert_allclose(
            rotation_matrix(m_state[k, 3:7].numpy()),
            s @ rotation_matrix(state[k, 3:7]) @ s,
            atol=1e-6,
        )
    # Rows where flip is False are left as they are.
    keep = torch.zeros(n, dtype=torch.bool)
    same = mirror_samples(torch.from_numpy(image), torch.from_numpy(state), label, keep)
    assert torch.equal(same[0], torch.from_numpy(image)) and torch.equal(same[2], label)


class ConstantTeacher:
    """A teacher that always commands ``ACTION`` and records the actions flown."""

    ACTION = np.float32([0.3, 0.0, 0.0])

    def __init__(self):
        self.flown: list[np.ndarray] = []

    def reset(self):
        pass

    def act(self, obs, env):
        self.flown.append(obs["state"][:, 13:16].copy())  # a_prev: the action flown last step
        return np.tile(self.ACTION, (env.num_envs, 1))


def test_noise_injection_perturbs_the_flown_action_per_env_and_keeps_the_labels_clean():
    teacher = ConstantTeacher()
    cfg = ImitationConfig(
        num_envs=3,
        iterations=1,
        steps_per_iteration=300,
        gradient_steps=1,
        expert_decay=1.0,
        action_noise=0.2,
        hidden_dims=(16,),
        env={"density": 0.0, "v_des": 1.0},
    )
    assert cfg.method() == "DART" and ImitationConfig().method() == "DAgger"
    imitate(cfg, teacher, log=lambda _: None)
    a = np.stack(teacher.flown[1:])  # (T, N, 3); the first observation holds no previous action
    a = a[np.all(np.abs(a).sum(axis=2) > 0, axis=1)]  # skip resets (a_prev = 0 exactly)
    deviation = a - ConstantTeacher.ACTION
    # Env 0 has no noise, env 1 half of it, env 2 all of it (0.2 action units).
    np.testing.assert_allclose(deviation[:, 0], 0.0, atol=1e-6)
    spread = deviation[:, 1:].std(axis=(0, 2))
    assert 0.04 < spread[0] < 0.16 and 0.1 < spread[1] < 0.3 and spread[1] > spread[0]
    # Correlated from step to step (rho = 0.95), not white.
    d = deviation[:, 2, 1]
    assert np.corrcoef(d[:-1], d[1:])[0, 1] > 0.8
    with pytest.raises(ValueError, match="action_noise >= 0"):
        imitate(ImitationConfig(action_noise=-0.1))


def test_the_noise_shrinks_with_the_square_of_the_desired_speed_above_its_reference():
    runs = []
    for reference in (None, 2.0, 5.0):
        teacher = ConstantTeacher()
        cfg = ImitationConfig(
            num_envs=3,
            iterations=1,
            steps_per_iteration=200,
            gradient_steps=1,
            expert_decay=1.0,
            action_noise=0.2,
            noise_reference_speed=reference,
            hidden_dims=(16,),
            env={"density": 0.0, "v_des": 4.0},
        )
        imitate(cfg, teacher, log=lambda _: None)
        runs.append(np.stack(teacher.flown[1:50]) - ConstantTeacher.ACTION)
    full, slowed, above = runs
    # The same shocks (the teacher never draws): at 4 m/s a 2 m/s reference scales the noise
    # by (2 / 4)^2; a reference above v_des leaves it whole.
    assert np.abs(full).max() > 0.05
    np.testing.assert_allclose(slowed, 0.25 * full, atol=1e-6)
    np.testing.assert_allclose(above, full, atol=1e-6)
    with pytest.raises(ValueError, match="noise_reference_speed"):
        ImitationConfig(noise_reference_speed=0.0).validate()


def test_the_final_fit_decays_the_learning_rate_to_zero_and_keeps_the_policy_finite():
    cfg = ImitationConfig(
        num_envs=4,
        iterations=1,
        steps_per_iteration=20,
        gradient_steps=0,
        final_gradient_steps=30,
        hidden_dims=(16,),
        cnn_channels=(4, 8, 8),
        feature_frame="heading_offset",
        learning_rate=3e-3,
    )
    seen = []
    policy, history = imitate(cfg, log=seen.append)
    assert history[-1]["loss"] is None  # no per-iteration gradient steps
    assert np.isfinite(history[-1]["final_loss"]) and history[-1]["final_train_s"] >= 0
    assert any(line.startswith("final fit: 30 steps") for line in seen)
    assert all(torch.isfinite(p).all() for p in policy.parameters())
    # fit() with a cosine schedule ends at a learning rate of zero.
    arrays = {
        "image": torch.full((8, 1, 13, 60), 5.0, dtype=torch.float16),
        "state": torch.zeros(8, 17),
        "aoi": torch.zeros(8),
        "label": torch.zeros(8, 3),
    }
    arrays["state"][:, 3] = 1.0
    opt = torch.optim.AdamW(policy.parameters(), lr=1e-3)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=10)
    losses = fit(policy, opt, arrays, 10, cfg, np.random.default_rng(0), sched)
    assert len(losses) == 10 and opt.param_groups[0]["lr"] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.slow
def test_parallel_collection_joins_the_data_of_one_worker_per_seed():
    cfg = ImitationConfig(
        seed=5,
        num_envs=3,
        iterations=2,
        steps_per_iteration=40,
        keep_every=4,
        expert_decay=1.0,
        action_noise=0.2,
        gradient_steps=0,
        final_gradient_steps=1,
        # More workers than the 2 cores of CI: the third waits its turn; the order holds.
        collect_workers=3,
        # A 1 m flight, so that episodes end within an iteration.
        env={"density": 0.2, "v_des": 2.0, "path_length": 1.0},
    )
    arrays, history = collect_in_workers(cfg, make_teacher(cfg), log=lambda _: None)
    # The reference: each worker's flights flown here, one after the other, with seed + k
    # and one teacher per worker.
    expected, episodes = [], np.zeros(2, dtype=np.int64)
    for k in range(3):
        worker_cfg = dataclasses.replace(cfg, seed=cfg.seed + k, collect_workers=1)
        rollout, data = Rollout(worker_cfg, np.random.default_rng(worker_cfg.seed)), Dataset()
        teacher = make_teacher(cfg)
        for it in range(cfg.iterations):
            episodes[it] += rollout.run(40, teacher, None, 1.0, data)[1:].sum()
        expected.append(data.arrays())
    for key in ("image", "state", "aoi", "label"):
        torch.testing.assert_close(arrays[key], torch.cat([e[key] for e in expected]))
    assert len(arrays["state"]) == 3 * 2 * 3 * 10  # workers x iterations x envs x kept steps
    assert episodes.min() > 0 and [h["episodes"] for h in history] == episodes.tolist()
    assert [h["samples"] for h in history] == [90, 180]  # running totals over the workers
    assert [h["env_steps"] for h in history] == [360, 720]  # 3 workers x 3 envs x 40 steps


class FailingTeacher:
    """A teacher whose every call fails: a worker's error must reach the caller."""

    def reset(self):
        pass

    def act(self, obs, env):
        raise RuntimeError("this teacher fails on purpose")


def test_a_failing_collection_worker_raises_its_error_and_stops_the_others(tmp_path):
    cfg = ImitationConfig(
        num_envs=2,
        iterations=2,
        steps_per_iteration=8,
        expert_decay=1.0,
        gradient_steps=0,
        final_gradient_steps=1,
        collect_workers=3,
    )
    with pytest.raises(RuntimeError, match="this teacher fails on purpose"):
        collect_in_workers(cfg, FailingTeacher(), log=lambda _: None)

    # A worker told to stop flies nothing more and saves nothing.
    stop = threading.Event()
    stop.set()
    worker_cfg = dataclasses.replace(cfg, collect_workers=1)
    channel = Channel(queue.Queue(), stop)
    stopped = collect_worker(worker_cfg, make_teacher(cfg), 0, str(tmp_path), channel)
    assert stopped is None
    assert list(tmp_path.iterdir()) == []


def test_parallel_collection_trains_a_student_and_refuses_per_iteration_fitting():
    cfg = ImitationConfig(
        num_envs=2,
        iterations=1,
        steps_per_iteration=8,
        expert_decay=1.0,
        action_noise=0.1,
        gradient_steps=0,
        final_gradient_steps=5,
        collect_workers=2,
        hidden_dims=(16,),
        cnn_channels=(4, 8, 8),
    )
    seen = []
    policy, history = imitate(cfg, log=seen.append)
    assert any(line.startswith("worker 1: iteration 0") for line in seen)
    # 2 workers x 2 envs x 4 of the 8 steps (keep_every 2, the default).
    assert history[-1]["samples"] == 2 * 2 * 4 and np.isfinite(history[-1]["final_loss"])
    assert all(torch.isfinite(p).all() for p in policy.parameters())
    for change in ({"gradient_steps": 10}, {"expert_decay": 0.5}, {"final_gradient_steps": 0}):
        with pytest.raises(ValueError, match="collect_workers > 1 needs expert_decay 1"):
            imitate(dataclasses.replace(cfg, **change))
    with pytest.raises(ValueError, match="collect_workers >= 1"):
        imitate(dataclasses.replace(cfg, collect_workers=0))


class StopAfter(Exception):
    """Raised by a log callback to stop a run the way a killed process would."""


def _stop_at(line_start: str):
    def log(line: str) -> None:
        if line.startswith(line_start):
            raise StopAfter(line)

    return log


def _weights_equal(a: TEMPolicy, b: TEMPolicy) -> bool:
    sa, sb = a.state_dict(), b.state_dict()
    return all(torch.equal(sa[k], sb[k]) for k in sa)


def _tiny_dart(**fields) -> ImitationConfig:
    """A DART run of seconds: one short iteration, fitted only at the end."""
    base = dict(num_envs=2, iterations=1, steps_per_iteration=8, expert_decay=1.0)
    base.update(action_noise=0.1, gradient_steps=0, hidden_dims=(16,), cnn_channels=(4, 8, 8))
    return ImitationConfig(**{**base, **fields})


def test_a_stopped_final_fit_resumes_from_its_work_dir_exactly(tmp_path):
    cfg = _tiny_dart(final_gradient_steps=6)
    reference, _ = imitate(cfg, log=lambda _: None)
    with pytest.raises(StopAfter):
        imitate(cfg, log=_stop_at("final fit: 4 of 6"), work_dir=tmp_path, checkpoint_every=2)
    seen = []
    resumed, history = imitate(cfg, log=seen.append, work_dir=tmp_path, checkpoint_every=2)
    assert "final fit: resumed at step 4 of 6" in seen
    assert _weights_equal(resumed, reference)
    assert np.isfinite(history[-1]["final_loss"])
    # The same directory refuses another config, naming the field.
    with pytest.raises(ValueError, match="differs in final_gradient_steps"):
        imitate(dataclasses.replace(cfg, final_gradient_steps=7), work_dir=tmp_path)
    with pytest.raises(ValueError, match="checkpoint_every must be >= 1"):
        imitate(cfg, work_dir=tmp_path, checkpoint_every=0)


@pytest.mark.slow
def test_finished_collection_workers_are_not_flown_again(tmp_path):
    cfg = _tiny_dart(final_gradient_steps=3, collect_workers=2)
    reference, ref_history = imitate(cfg, log=lambda _: None, work_dir=tmp_path)
    data = tmp_path / "data"
    assert sorted(p.name for p in data.glob("*_runs.json")) == ["0_runs.json", "1_runs.json"]
    # Worker 1's data lost (a run stopped before it saved): only it flies again, the
    # final fit starts over, and the student is the same.
    for p in data.glob("1_*"):
        p.unlink()
    (tmp_path / "final_fit.ckpt").unlink()
    seen = []
    again, history = imitate(cfg, log=seen.append, work_dir=tmp_path)
    assert "workers [0]: data already flown in " + str(data) in seen
    assert not any(line.startswith("worker 0:") for line in seen)
    assert any(line.startswith("worker 1: iteration 0") for line in seen)
    assert _weights_equal(again, reference)
    assert [h["episodes"] for h in history] == [h["episodes"] for h in ref_history]
    # Everything done: a teacher that would fail is never asked, the fit is not redone.
    done, _ = imitate(cfg, FailingTeacher(), log=lambda _: None, work_dir=tmp_path)
    assert _weights_equal(done, reference)


def test_imitate_gives_the_callers_torch_thread_count_back(monkeypatch):
    # torch's thread count is process-wide; a run may set its own but must restore the caller's.
    calls: list[int] = []
    monkeypatch.setattr(torch, "get_num_threads", lambda: 7)
    monkeypatch.setattr(torch, "set_num_threads", calls.append)
    cfg = ImitationConfig(
        num_envs=2,
        iterations=1,
        steps_per_iteration=20,
        gradient_steps=1,
        hidden_dims=(16,),
        torch_threads=2,
        env={"density": 0.0, "v_des": 1.0},
    )
    imitate(cfg, log=lambda _: None)
    assert calls[0] == 2 and calls[-1] == 7
    calls.clear()

    class Failing:
        def reset(self):
            pass

        def act(self, obs, env):
            raise RuntimeError("teacher failed")

    with pytest.raises(RuntimeError, match="teacher failed"):
        imitate(cfg, Failing(), log=lambda _: None)
    assert calls[-1] == 7


def test_a_sync_run_counts_its_budget_in_control_ticks():
    from asyncnav.envs.nav import ForestNavVectorEnv, control_ticks_per_step

    cfg = ImitationConfig(
        num_envs=2, iterations=1, steps_per_iteration=3, gradient_steps=1, hidden_dims=(16,)
    )
    for timing, ticks in (("sync", 10), ("async", 1), ("ideal", 1)):
        _, history = imitate(dataclasses.replace(cfg, timing=timing), log=lambda _: None)
        assert history[-1]["env_steps"] == 2 * 3 * ticks
        env = ForestNavVectorEnv(1, timing=timing)
        assert env.step_dt == pytest.approx(ticks * env.batch.control_dt)
        assert control_ticks_per_step({"timing": timing}) == ticks
    assert control_ticks_per_step({"timing": "sync", "perception_hz": 20.0}) == 5


def test_the_student_has_the_tem_frequency_its_config_names(tmp_path):
    from asyncnav.learning.imitation.fit import make_student

    assert make_student(ImitationConfig(hidden_dims=(16,), tem_frequency=10.0)).tem_frequency == 10
    paper = save_policy(TEMPolicy(hidden_dims=(16,)), tmp_path / "p.pt", trained_env_steps=1)
    with pytest.raises(ValueError, match="tem_frequency"):
        make_student(ImitationConfig(hidden_dims=(16,), tem_frequency=10.0, init_policy=str(paper)))
    with pytest.raises(ValueError, match="tem_frequency"):
        ImitationConfig(tem_frequency=-1.0).validate()
