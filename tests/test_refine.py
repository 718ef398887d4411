"""The clearance barrier of the refinement stage: against the Rust shield, and its gradient."""

import dataclasses
import math
import shutil

import numpy as np
import pytest
import torch
from shield_reference import record_shielded_flights
from test_safety import observation, put_return

from asyncnav.learning.refine import (
    RefineConfig,
    barrier_shield,
    clearance_penalty,
    collect_states,
    fine_tune,
    goal_penalty,
    path_clearance,
    refine,
)
from asyncnav.models.io import load_policy
from asyncnav.safety import SafetyShield
from asyncnav.spec import V_MAX

# Two async-only rounds, then one with ideal flights too, each fitted on its own and the
# previous round's states: every path of the loop runs.
TINY = RefineConfig(
    rounds=3,
    num_envs=2,
    steps=60,
    keep=2,
    gradient_steps=4,
    batch_size=16,
    ideal_rounds=1,
    pool_rounds=2,
)


def test_path_clearance_decides_as_the_rust_shield_on_recorded_flights():
    shield = SafetyShield()
    seen = record_shielded_flights(load_policy("pretrained"), shield, envs=16, steps=150)
    rng = np.random.default_rng(0)
    # The policy's own commands and random ones, so that both outcomes occur often.
    actions = np.concatenate([seen["action"], rng.uniform(-1, 1, seen["action"].shape)])
    actions = actions.astype(np.float32)
    image, state, aoi = (np.concatenate([seen[k]] * 2) for k in ("image", "state", "aoi"))
    _, overridden = shield.filter(actions, image, state, aoi)
    got = path_clearance(
        shield,
        torch.from_numpy(actions),
        torch.from_numpy(image),
        torch.from_numpy(state),
        torch.from_numpy(aoi[:, 0]),
    ).numpy()
    assert min(overridden.sum(), (~overridden).sum()) >= 100  # both outcomes are exercised
    np.testing.assert_array_equal(got < shield.radius, overridden)


def test_the_penalty_is_zero_when_clear_and_its_gradient_turns_away_from_a_return():
    shield = SafetyShield(half_width=None)
    image, state, aoi = observation(2, speed=2.0)
    put_return(image[1:], 0.0, 1.5)  # env 1: a return dead ahead
    action = torch.tensor([[0.4, 0.0, 0.0], [0.4, 0.02, 0.0]], requires_grad=True)
    penalty = clearance_penalty(
        shield, action, torch.from_numpy(image), torch.from_numpy(state), torch.from_numpy(aoi)
    )
    assert penalty[0].item() == 0.0 and penalty[1].item() > 0.0
    penalty.sum().backward()
    # Lateral command already slightly left (+y): descending the penalty turns it further left.
    assert action.grad[1, 1].item() < 0.0
    assert torch.all(action.grad[0] == 0)


def test_a_backward_command_and_a_path_behind_the_vehicle_are_penalised_in_an_empty_view():
    shield = SafetyShield(half_width=None)
    image, state, aoi = (torch.from_numpy(x) for x in observation(1, speed=0.0))
    backward = clearance_penalty(shield, torch.tensor([[-0.2, 0.0, 0.0]]), image, state, aoi)
    # relu(-a_x)^2 plus the rear wall: the path ends about 0.6 m behind the start.
    assert backward.item() > 0.2**2
    assert clearance_penalty(shield, torch.tensor([[0.2, 0.0, 0.0]]), image, state, aoi).item() == 0


def test_the_barrier_checks_the_configs_horizon_of_path():
    """At 4 m/s toward a return 2.6 m dead ahead: 0.8 s of path reach it, 0.4 s stop 1 m short."""
    image, state, aoi = (torch.from_numpy(x) for x in observation(1, speed=4.0))
    put_return(image.numpy(), 0.0, 2.6)
    forward = torch.tensor([[4.0 / V_MAX[0], 0.0, 0.0]])
    long, short = RefineConfig(), RefineConfig(barrier_horizon=0.4)
    assert barrier_shield(long).horizon == SafetyShield().horizon == 0.8
    assert barrier_shield(short).horizon == 0.4
    assert barrier_shield(short).radius == short.barrier_radius
    reach = path_clearance(
        barrier_shield(long, SafetyShield(half_width=None)), forward, image, state, aoi
    )
    stop = path_clearance(
        barrier_shield(short, SafetyShield(half_width=None)), forward, image, state, aoi
    )
    assert reach.item() < 0.1 and stop.item() == pytest.approx(2.6 - 0.4 * 4.0, abs=0.05)
    penalty = [
        clearance_penalty(
            barrier_shield(c, SafetyShield(half_width=None)), forward, image, state, aoi
        )
        for c in (long, short)
    ]
    assert penalty[0].item() > 0.1 and penalty[1].item() == 0.0


def test_fine_tune_lowers_the_penalty_on_scenes_with_a_return_ahead():
    """Synthetic states: flying +x at 2.5 m/s, one return 1.2-3 m ahead within +-20 deg."""
    rng = np.random.default_rng(4)
    n = 256
    image, state, aoi = observation(n, speed=2.5)
    for k in range(n):
        put_return(image[k : k + 1], rng.uniform(-0.35, 0.35), rng.uniform(1.2, 3.0))
    data = {"image": image.astype(np.float16), "state": state, "aoi": aoi}
    anchor, student = load_policy("pretrained"), load_policy("pretrained")
    config = RefineConfig(gradient_steps=60, learning_rate=1e-4, batch_size=64)
    history = fine_tune(student, anchor, data, config, log=lambda _: None)
    assert all(math.isfinite(h["kl"]) and math.isfinite(h["penalty"]) for h in history)
    images, states, aois = (torch.from_numpy(x) for x in (image, state, aoi))

    def penalty_of(policy):
        with torch.no_grad():
            action = policy.act(policy.encode(images), states, aois, deterministic=True)[0]
            return clearance_penalty(SafetyShield(radius=0.4), action, images, states, aois)

    before, after = penalty_of(anchor), penalty_of(student)
    assert before.mean() > 0
    assert after.mean() < 0.8 * before.mean()


def test_goal_penalty_matches_its_formula_inside_the_zone_and_is_zero_outside():
    rng = np.random.default_rng(8)
    action = rng.uniform(-1, 1, (200, 3))
    offset = rng.normal(0, 2.0, (200, 3))
    state = np.zeros((200, 17))
    state[:, :3] = offset
    v_max, zone, speed = (5.0, 5.0, 2.0), 3.0, 1.0
    toward = np.einsum("bi,bi->b", action * v_max, offset) / np.linalg.norm(offset, axis=1)
    inside = np.linalg.norm(offset, axis=1) < zone
    expected = np.where(inside, np.maximum(speed - toward, 0.0) ** 2, 0.0)
    got = goal_penalty(torch.from_numpy(action), torch.from_numpy(state), v_max, zone, speed)
    assert 20 < inside.sum() < 180 and (expected[inside] > 0).any()
    np.testing.assert_allclose(got.numpy(), expected, rtol=1e-12, atol=1e-12)


def test_fine_tune_with_the_goal_term_speeds_the_student_up_toward_a_near_goal():
    """Synthetic states at rest 1-2.5 m from the goal in an empty view; a goal speed above
    what the anchor commands there makes the penalty bite."""
    rng = np.random.default_rng(5)
    n = 256
    image, state, aoi = observation(n, speed=0.0)
    bearing = rng.uniform(-0.5, 0.5, n)
    dist = rng.uniform(1.0, 2.5, n)
    state[:, 0], state[:, 1] = dist * np.cos(bearing), dist * np.sin(bearing)
    data = {"image": image.astype(np.float16), "state": state, "aoi": aoi}
    anchor, student = load_policy("pretrained"), load_policy("pretrained")
    config = RefineConfig(
        gradient_steps=60, learning_rate=1e-4, batch_size=64, goal_weight=10.0, goal_speed=4.0
    )
    history = fine_tune(student, anchor, data, config, log=lambda _: None)
    assert all(math.isfinite(h["goal"]) for h in history)
    images, states, aois = (torch.from_numpy(x) for x in (image, state, aoi))

    def goal_of(policy):
        with torch.no_grad():
            action = policy.act(policy.encode(images), states, aois, deterministic=True)[0]
            return goal_penalty(action, states, (5.0, 5.0, 2.0), 3.0, 4.0)

    before, after = goal_of(anchor), goal_of(student)
    assert before.mean() > 0
    assert after.mean() < 0.8 * before.mean()


def test_collect_states_keeps_one_in_keep_of_the_steps_plus_the_flagged_ones():
    policy = load_policy("pretrained")
    every = collect_states(policy, RefineConfig(num_envs=4, steps=300, keep=1), seed=11)
    assert len(every["aoi"]) == 4 * 300  # keep=1: every step of every env
    assert every["image"].shape == (1200, 1, 13, 60) and every["image"].dtype == np.float16
    assert every["state"].shape == (1200, 17) and np.isfinite(every["state"]).all()
    some = collect_states(policy, RefineConfig(num_envs=4, steps=300, keep=4), seed=11)
    assert 0.2 * 1200 < len(some["aoi"]) < 0.6 * 1200
    ideal = collect_states(policy, RefineConfig(num_envs=2, steps=50, keep=1), 3, "ideal")
    assert len(ideal["aoi"]) == 100 and np.all(ideal["aoi"] == 0)
    assert np.any(every["aoi"] > 0)


def test_collect_states_flies_the_configs_timing_and_env():
    policy = load_policy("pretrained")
    config = RefineConfig(num_envs=2, steps=50, keep=1, timing="ideal", env={"density": 0.0})
    ideal = collect_states(policy, config, seed=3)
    assert len(ideal["aoi"]) == 100 and np.all(ideal["aoi"] == 0)
    # No prisms: only the ground is seen. Rows 0-3 look more than 35 deg above the body's
    # horizon (zenith angles below 55 deg), higher than the ground can reach at the vehicle's
    # 35 deg tilt limit.
    dense = collect_states(policy, RefineConfig(num_envs=2, steps=50, keep=1), seed=3)
    far = float(ideal["image"].max())
    assert np.all(ideal["image"][:, :, :4] == far)
    assert np.any(dense["image"][:, :, :4] < far)
    with pytest.raises(ValueError, match="timing"):
        RefineConfig(timing="fast")


def test_refine_config_refuses_bad_values():
    with pytest.raises(ValueError, match="rounds"):
        RefineConfig(rounds=0)
    with pytest.raises(ValueError, match="unsafe_fraction"):
        RefineConfig(unsafe_fraction=1.0)
    with pytest.raises(ValueError, match="ideal_rounds"):
        RefineConfig(ideal_rounds=-1)
    with pytest.raises(ValueError, match="goal_zone"):
        RefineConfig(goal_zone=0.0)
    with pytest.raises(ValueError, match="barrier_horizon"):
        RefineConfig(barrier_horizon=0.0)
    assert RefineConfig(rounds=1, num_envs=2, steps=10).env_steps() == 2 * 2 * 10  # one ideal
    assert TINY.env_steps() == 4 * 2 * 60
    # A sync step is a decision of ten control ticks at 10 Hz; the ideal flights are ticks.
    sync = RefineConfig(rounds=2, num_envs=2, steps=10, timing="sync", ideal_rounds=1)
    assert sync.env_steps() == (2 * 10 + 1) * 2 * 10
    with pytest.raises(ValueError, match="pool_rounds"):
        RefineConfig(pool_rounds=0)
    with pytest.raises(ValueError, match="unknown refine config keys"):
        RefineConfig.from_dict({"round": 3})
    assert RefineConfig.from_dict({"v_des": [2.0, 3.0]}).v_des == (2.0, 3.0)


def _weights(policy):
    return {k: v.clone() for k, v in policy.state_dict().items()}


def test_refine_returns_a_changed_copy_and_a_stopped_run_resumes_to_the_same_student(tmp_path):
    start = load_policy("pretrained")
    before = _weights(start)
    whole = refine(start, TINY, log=lambda _: None, work_dir=tmp_path / "whole")
    assert all(torch.equal(v, start.state_dict()[k]) for k, v in before.items())
    assert any(not torch.equal(v, whole.state_dict()[k]) for k, v in before.items())
    # A run stopped during round 2: round 1's files and the claimed config survive, and
    # round 2's fine-tune needs round 1's states and anchor targets back from them.
    stopped = tmp_path / "stopped"
    stopped.mkdir()
    for name in ("config.json", "round1_states.npz", "round1_student.ckpt"):
        shutil.copy(tmp_path / "whole" / name, stopped / name)
    lines = []
    resumed = refine(start, TINY, log=lines.append, work_dir=stopped)
    assert any("resumed after round 1" in line for line in lines)
    assert sum("states kept" in line for line in lines) == 2  # rounds 2 and 3 flown
    for k, v in whole.state_dict().items():
        torch.testing.assert_close(resumed.state_dict()[k], v, rtol=0, atol=0)


def test_refine_refuses_a_work_dir_of_another_config_or_another_start(tmp_path):
    start = load_policy("pretrained")
    one_round = dataclasses.replace(TINY, rounds=1)
    refine(start, one_round, log=lambda _: None, work_dir=tmp_path)
    with pytest.raises(ValueError, match="rounds"):
        refine(start, TINY, log=lambda _: None, work_dir=tmp_path)
    other = load_policy("pretrained")
    with torch.no_grad():
        next(other.parameters()).add_(0.01)
    with pytest.raises(ValueError, match="anchor_sha256"):
        refine(other, one_round, log=lambda _: None, work_dir=tmp_path)
