"""asyncnav.pilots: the Pilot protocol, the learned pilot's per-frame CNN cache, the shield."""

from __future__ import annotations

import importlib
import sys
import warnings

import numpy as np
import pytest
import torch

from asyncnav.envs.nav import ForestNavVectorEnv
from asyncnav.evaluation import evaluate
from asyncnav.models import TEMPolicy, load_policy
from asyncnav.pilots import (
    ActInPilot,
    CallablePilot,
    ForestPlanner,
    GapFollower,
    LearnedPilot,
    Pilot,
    ShieldedPilot,
    as_pilot,
    make_pilot,
    pilot_description,
)
from asyncnav.safety import SafetyShield

torch.set_num_threads(1)


class _CountingPolicy(TEMPolicy):
    """A TEMPolicy that records which images its CNN encodes."""

    def __init__(self):
        super().__init__(hidden_dims=(16,))
        self.encoded: list[np.ndarray] = []

    def encode(self, image):
        self.encoded.append(image.numpy().copy())
        return super().encode(image)


def _fly(pilot, env, obs, steps):
    """Fly ``steps`` steps; the masks env.new_frame before each act and the actions."""
    masks, actions = [], []
    for _ in range(steps):
        masks.append(env.new_frame)
        action = pilot.act(obs, env)
        actions.append(action)
        obs, *_ = env.step(action)
    return masks, actions


def test_the_env_reports_which_frames_are_new():
    env = ForestNavVectorEnv(3, seed=2, timing="async")
    obs, _ = env.reset(seed=2)
    assert env.new_frame.all()
    images, restarted, restarts = obs["image"], np.zeros(3, bool), 0
    for _ in range(200):  # full speed ahead: episodes end and restart within these steps
        restarts += restarted.sum()
        obs, _, term, trunc, info = env.step(np.ones((3, 3), np.float32))
        np.testing.assert_array_equal(env.new_frame, info["new_frame"])
        # The first frame of every episode is new, after an autoreset too; a frame that is
        # not new is the frame the observation before held.
        assert env.new_frame[restarted].all()
        same = ~env.new_frame
        np.testing.assert_array_equal(obs["image"][same], images[same])
        images, restarted = obs["image"], term | trunc
    assert restarts > 0
    mask = env.new_frame
    mask[:] = ~mask
    assert not np.array_equal(mask, env.new_frame)  # a copy
    env.reset(seed=2)
    assert env.new_frame.all()
    env.close()


def test_the_learned_pilot_encodes_only_new_frames_and_acts_as_on_fresh_features():
    torch.manual_seed(0)
    policy = _CountingPolicy()
    env = ForestNavVectorEnv(4, seed=6, timing="async")
    obs, _ = env.reset(seed=6)
    pilot = LearnedPilot(policy)
    assert isinstance(pilot, Pilot)
    z = torch.zeros(4, policy.cnn.feature_dim)
    for step in range(40):
        fresh = np.ones(4, bool) if step == 0 else env.new_frame
        before = len(policy.encoded)
        action = pilot.act(obs, env)
        # The CNN saw exactly the images of the envs with a new frame, in env order.
        seen = policy.encoded[before:]
        if fresh.any():
            assert len(seen) == 1
            np.testing.assert_array_equal(seen[0], obs["image"][fresh])
        else:
            assert seen == []
        # Independent reference: every env's feature from its own latest frame, one at a time.
        for n in np.flatnonzero(fresh):
            z[n] = TEMPolicy.encode(policy, torch.from_numpy(obs["image"][n : n + 1]))[0]
        expected = policy.act(
            z,
            torch.from_numpy(obs["state"]),
            torch.from_numpy(obs["aoi"][:, 0]),
            deterministic=True,
        )[0].numpy()
        np.testing.assert_allclose(action, expected, atol=1e-6)
        assert action.dtype == np.float32 and action.shape == (4, 3)
        obs, *_ = env.step(action)
    assert 40 * 4 > sum(len(e) for e in policy.encoded) >= 40 * 4 / 10  # 10 Hz of 100 Hz
    env.close()


def test_a_new_env_or_a_reset_encodes_every_env_again():
    policy = _CountingPolicy()
    pilot = LearnedPilot(policy)
    env = ForestNavVectorEnv(3, seed=1)
    obs, _ = env.reset(seed=1)
    obs, *_ = env.step(pilot.act(obs, env))
    env.step(np.zeros((3, 3), np.float32))
    obs, *_ = env.step(np.zeros((3, 3), np.float32))
    new = int(env.new_frame.sum())
    counts = []
    for change in ("nothing", "reset", "other env"):
        if change == "reset":
            pilot.reset()
        if change == "other env":
            env = ForestNavVectorEnv(3, seed=1)
            obs, _ = env.reset(seed=1)
            env.step(np.zeros((3, 3), np.float32))
            obs, *_ = env.step(np.zeros((3, 3), np.float32))
        before = sum(len(e) for e in policy.encoded)
        pilot.act(obs, env)
        counts.append(sum(len(e) for e in policy.encoded) - before)
    assert counts[0] == new < 3
    assert counts[1:] == [3, 3]


def test_sampling_draws_from_the_beta_and_the_mode_is_repeatable():
    torch.manual_seed(1)
    policy = TEMPolicy(hidden_dims=(16,))
    env = ForestNavVectorEnv(8, seed=3)
    obs, _ = env.reset(seed=3)
    mode = [LearnedPilot(policy).act(obs, env) for _ in range(2)]
    np.testing.assert_array_equal(mode[0], mode[1])
    sampled = [LearnedPilot(policy, deterministic=False).act(obs, env) for _ in range(2)]
    assert not np.array_equal(sampled[0], sampled[1])
    assert np.all(np.abs(sampled[0]) <= 1.0)


def test_the_shielded_pilot_filters_with_the_shield_bound_to_the_env_and_counts_overrides():
    env = ForestNavVectorEnv(6, seed=4, density=0.5, v_max=(4.0, 4.0, 2.0))
    obs, _ = env.reset(seed=4)
    full_ahead = np.tile(np.float32([1.0, 0.0, 0.0]), (6, 1))
    shield = SafetyShield()
    pilot = ShieldedPilot(lambda o, e: full_ahead, shield)
    bound = shield.for_env(env)
    assert bound.v_max == (4.0, 4.0, 2.0)
    changed_total = 0
    for _ in range(150):
        expected, changed = bound.filter(full_ahead, obs["image"], obs["state"], obs["aoi"])
        action = pilot.act(obs, env)
        np.testing.assert_array_equal(action, expected)
        np.testing.assert_array_equal(pilot.last_overridden, changed)
        changed_total += int(changed.sum())
        obs, *_ = env.step(action)
    assert changed_total > 0  # full speed into a dense forest: the shield steps in
    assert pilot.overrides == changed_total and pilot.steps == 150 * 6
    assert pilot.override_rate == changed_total / (150 * 6)
    pilot.reset()
    assert pilot.steps == pilot.overrides == 0


def test_evaluate_flies_a_policy_its_pilot_and_the_shield_the_same_way():
    policy = load_policy("pretrained")
    flight = dict(trials=2, num_envs=2, seed=11, timing="async", path_length=5.0)
    plain = evaluate(policy, **flight)
    assert plain == evaluate(LearnedPilot(policy), **flight) and "shield_rate" not in plain
    shielded = evaluate(policy, shield=SafetyShield(), **flight)
    assert shielded == evaluate(ShieldedPilot(LearnedPilot(policy)), **flight)
    assert 0.0 <= shielded["shield_rate"] <= 1.0
    with pytest.raises(ValueError, match="ShieldedPilot"):  # two shields
        evaluate(ShieldedPilot(LearnedPilot(policy)), shield=SafetyShield(), **flight)


def test_as_pilot_adapts_what_callers_hand_in():
    gap = GapFollower()
    assert as_pilot(gap) is gap and isinstance(gap, Pilot)
    assert isinstance(as_pilot(TEMPolicy(hidden_dims=(8,))), LearnedPilot)

    class OldStyle:
        def act_in(self, env, obs):
            return np.zeros((env.num_envs, 3), np.float32)

    with pytest.warns(DeprecationWarning, match="act_in"):
        wrapped = as_pilot(OldStyle())
    assert isinstance(wrapped, ActInPilot)
    assert isinstance(as_pilot(lambda obs, env: obs["state"][:, :3]), CallablePilot)
    with pytest.raises(TypeError, match="pilot"):
        as_pilot("gap")


def test_the_scripted_pilots_act_as_their_old_forms_did():
    env = ForestNavVectorEnv(3, seed=8)
    obs, _ = env.reset(seed=8)
    gap, planner = GapFollower(), ForestPlanner()
    action = gap.act(obs, env)
    np.testing.assert_array_equal(action, gap.actions(obs["image"], obs["state"]))
    with pytest.warns(DeprecationWarning):
        np.testing.assert_array_equal(gap.act(obs["image"], obs["state"]), action)
    with pytest.warns(DeprecationWarning):
        np.testing.assert_array_equal(gap.act_in(env, obs), action)
    planned = planner.act(obs, env)
    with pytest.warns(DeprecationWarning):
        np.testing.assert_array_equal(planner.act_in(env, obs), planned)
    assert planner._plans
    planner.reset()
    assert not planner._plans and not planner._views


def test_act_in_still_calls_a_subclass_that_overrides_the_array_form():
    seen = []

    class Recorder(GapFollower):
        def act(self, image, state):
            seen.append(image)
            return super().actions(image, state)

    env = ForestNavVectorEnv(2, seed=8)
    obs, _ = env.reset(seed=8)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        Recorder().act_in(env, obs)
    assert len(seen) == 1 and seen[0] is obs["image"]


def test_evaluate_flies_a_subclass_that_overrides_the_array_form_through_it():
    calls = []

    class ArrayForm(GapFollower):
        def act(self, image, state):
            calls.append(len(state))
            return super().actions(image, state)

    flight = dict(trials=2, num_envs=2, seed=11, timing="async", path_length=5.0)
    with pytest.warns(DeprecationWarning, match="actions\\(image, state\\)"):
        pilot = as_pilot(ArrayForm())
    assert isinstance(pilot, ActInPilot)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        result = evaluate(ArrayForm(), **flight)
    assert calls and all(n == 2 for n in calls)  # every action came from the override
    assert result == evaluate(GapFollower(), **flight)  # it flies as the pilot it extends


def test_make_pilot_builds_pilots_by_name_and_from_policy_files(tmp_path):
    assert isinstance(make_pilot("gap"), GapFollower)
    assert isinstance(make_pilot("planner"), ForestPlanner)
    assert isinstance(make_pilot("pretrained"), LearnedPilot)
    shielded = make_pilot("planner", shield=True)
    assert isinstance(shielded, ShieldedPilot) and isinstance(shielded.pilot, ForestPlanner)
    assert pilot_description("gap") == "scripted gap follower"
    assert pilot_description("x.pt", shield=True) == "policy x.pt, with the safety shield"
    with pytest.raises(FileNotFoundError):
        make_pilot(str(tmp_path / "missing.pt"))


def test_the_old_flight_demo_path_warns_with_the_new_path_and_gives_the_same_objects():
    sys.modules.pop("asyncnav.flight_demo", None)  # import it afresh: the warning comes with it
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        module = importlib.import_module("asyncnav.flight_demo")
    new = "asyncnav.evaluation.flights"
    assert any(w.category is DeprecationWarning and new in str(w.message) for w in caught)
    assert module.fly is importlib.import_module(new).fly
