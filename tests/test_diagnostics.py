"""The student-against-teacher disagreement on the student's own flights, against pilots whose
gap to the planner is known exactly and against a recomputation from the recorded actions;
the clearance test's rejections of a pilot's commands, against the numpy shield."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch
from shield_reference import shield_filter

from asyncnav.envs.nav import ForestNavVectorEnv
from asyncnav.evaluation import shield_rejections
from asyncnav.evaluation.diagnostics import disagreement
from asyncnav.models import TEMPolicy
from asyncnav.pilots import ForestPlanner
from asyncnav.safety import SafetyShield

CONTROL_DT = 0.01  # s: ForestNav's 100 Hz control
THRESHOLD, BEFORE_COLLISION_S = 0.3, 0.5  # disagreement's defaults


class _Offset:
    """The planner's own action plus a fixed offset (action units): on every state it flies,
    its gap to the planner is exactly that offset."""

    def __init__(self, offset):
        self.planner, self.offset = ForestPlanner(), np.float32(offset)

    def reset(self):
        self.planner.reset()

    def act(self, obs, env):
        return np.clip(self.planner.act(obs, env) + self.offset, -1.0, 1.0)


class _Jittery:
    """The planner's action, pushed forward and jittered by seeded noise (action units): wide
    gaps, lateral reversals and crashes, the same on every flight after ``reset``."""

    def __init__(self, seed=0, forward=0.3, noise=0.4):
        self.planner, self.seed, self.forward, self.noise = ForestPlanner(), seed, forward, noise
        self.reset()

    def reset(self):
        self.planner.reset()
        self.rng = np.random.default_rng(self.seed)

    def act(self, obs, env):
        a = self.planner.act(obs, env) + self.rng.normal(0.0, self.noise, (len(obs["state"]), 3))
        a[:, 0] += self.forward
        return np.clip(a, -1.0, 1.0).astype(np.float32)


class _Recorder:
    """Flies ``inner`` and keeps, per control step, the observation it was given and the
    actions it returned."""

    def __init__(self, inner):
        self.inner, self.obs, self.actions = inner, [], []

    def reset(self):
        self.inner.reset()
        self.obs, self.actions = [], []

    def act(self, obs, env):
        action = np.array(self.inner.act(obs, env), np.float32)
        self.obs.append({k: np.array(v) for k, v in obs.items()})
        self.actions.append(action.copy())
        return action


def replay(actions, seed, density, speed=2.5, **env_kwargs):
    """Fly the recorded actions (T, N, 3) again in the worlds disagreement flies (async 10 Hz
    by default): the observations each step was decided on (T entries), which env crashed at
    each step (T, N) and the outcome codes of the episodes that ended."""
    env = ForestNavVectorEnv(
        actions.shape[1], seed=seed, density=density, v_des=(speed, speed), **env_kwargs
    )
    obs, _ = env.reset(seed=seed)
    seen, crashed, outcomes = [], [], []
    for a in actions:
        seen.append({k: v.copy() for k, v in obs.items()})
        obs, _, term, trunc, info = env.step(a)
        crashed.append(info["collision"] & (term | trunc))
        outcomes += info["outcome"][term | trunc].tolist()
    env.close()
    return seen, np.array(crashed), outcomes


def reference_metrics(actions, labels, crashed):
    """disagreement's figures from the recorded student actions and teacher labels (T, N, 3)
    and crash flags (T, N), by explicit loops over steps and envs."""
    steps, envs = crashed.shape
    gaps = np.zeros((steps, envs))
    reversal = np.zeros((steps, envs), bool)
    for t in range(steps):
        for n in range(envs):
            a, b = actions[t, n].astype(np.float64), labels[t, n].astype(np.float64)
            gaps[t, n] = max(abs(a[0] - b[0]), abs(a[1] - b[1]))
            reversal[t, n] = (a[1] > 0 > b[1]) or (a[1] < 0 < b[1])
    flat = sorted(gaps.ravel())
    pos = 0.99 * (len(flat) - 1)  # the 99th percentile, linear between order statistics
    lo = math.floor(pos)
    p99 = flat[lo] + (pos - lo) * (flat[min(lo + 1, len(flat) - 1)] - flat[lo])
    window = round(BEFORE_COLLISION_S / CONTROL_DT)
    near = set()
    for t, n in zip(*np.nonzero(crashed), strict=True):
        near.update((s, n) for s in range(max(0, t - window), t + 1))
    above = [(t, n) for t in range(steps) for n in range(envs) if gaps[t, n] > THRESHOLD]
    return {
        "steps": steps * envs,
        "mean": sum(flat) / len(flat),
        "p99": p99,
        "fraction_above": len(above) / (steps * envs),
        "reversal_fraction": sum(reversal[k] for k in above) / len(above) if above else math.nan,
        "collisions": int(crashed.sum()),
        "before_collision_mean": (sum(gaps[k] for k in near) / len(near) if near else math.nan),
    }


def assert_metrics(got, want, tol):
    assert got.keys() == want.keys()
    for k, w in want.items():
        if isinstance(w, float) and math.isnan(w):
            assert math.isnan(got[k]), k
        else:
            assert got[k] == pytest.approx(w, abs=tol), k


def test_the_planner_agrees_with_itself():
    result = disagreement(ForestPlanner(), ForestPlanner(), num_envs=4, steps=60, seed=3)
    assert result["steps"] == 240
    assert result["mean"] == 0.0 and result["fraction_above"] == 0.0
    assert math.isnan(result["reversal_fraction"])


def test_a_forward_offset_is_measured_exactly_and_is_no_reversal():
    # Forward labels stay below v_des / 5 m/s = 0.5, so 0.35 more is never clipped. On a 2 m
    # path every env reaches its goal: episodes that end without a crash are no collisions.
    student = _Recorder(_Offset([0.35, 0.0, 0.0]))
    result = disagreement(
        student, ForestPlanner(), num_envs=4, steps=150, seed=3, density=0.0, path_length=2.0
    )
    outcomes = replay(np.array(student.actions), seed=3, density=0.0, path_length=2.0)[2]
    assert len(outcomes) >= 4 and set(outcomes) == {1}  # goals only
    assert result["mean"] == pytest.approx(0.35, abs=1e-6)
    assert result["p99"] == pytest.approx(0.35, abs=1e-6)
    assert result["fraction_above"] == 1.0  # threshold 0.3
    assert result["reversal_fraction"] == 0.0  # the lateral commands are the planner's
    assert result["collisions"] == 0 and math.isnan(result["before_collision_mean"])


def test_every_figure_matches_a_recomputation_from_the_flown_actions():
    """A jittery student in a dense forest: the figures equal the ones recomputed from what the
    student and the teacher returned, with the crashes found by flying those actions again."""
    student, teacher = _Recorder(_Jittery(seed=1)), _Recorder(ForestPlanner())
    result = disagreement(student, teacher, num_envs=4, steps=200, seed=2, density=0.6)
    actions, labels = np.array(student.actions), np.array(teacher.actions)
    assert actions.shape == labels.shape == (200, 4, 3)
    seen, crashed, _ = replay(actions, seed=2, density=0.6)
    # The teacher was asked on the states the student flew into, step by step.
    for t in range(200):
        for k in ("image", "state", "aoi"):
            np.testing.assert_array_equal(teacher.obs[t][k], seen[t][k], err_msg=f"{k} at {t}")
    want = reference_metrics(actions, labels, crashed)
    # The flights exercise every figure: crashes, gaps on either side of the threshold, and
    # reversals among the large ones but not all of them.
    assert want["collisions"] >= 2
    assert 0.05 < want["fraction_above"] < 0.95
    assert 0.0 < want["reversal_fraction"] < 1.0
    assert_metrics(result, want, tol=1e-12)


def test_a_learned_student_is_flown_at_its_mode():
    """An untrained TEMPolicy (its Beta wide, so a sample is far from the mode): the actions
    flown are the mode on each observation, the CNN seeing the frame that observation holds."""
    torch.manual_seed(0)
    policy = TEMPolicy()
    teacher = _Recorder(ForestPlanner())
    result = disagreement(policy, teacher, num_envs=3, steps=40, seed=4)
    assert not policy.training  # flown in eval mode
    labels = np.array(teacher.actions)
    with torch.no_grad():
        mode = np.array(
            [
                policy.act(
                    policy.encode(torch.from_numpy(o["image"])),
                    torch.from_numpy(o["state"]),
                    torch.from_numpy(o["aoi"][:, 0]),
                    deterministic=True,
                )[0].numpy()
                for o in teacher.obs
            ]
        )
    seen, crashed, _ = replay(mode, seed=4, density=0.2)
    for t in range(40):
        np.testing.assert_allclose(teacher.obs[t]["state"], seen[t]["state"], atol=1e-4)
    assert_metrics(result, reference_metrics(mode, labels, crashed), tol=1e-5)


@pytest.mark.parametrize(
    "bad", [dict(num_envs=0), dict(steps=0), dict(threshold=-0.1), dict(before_collision_s=-1)]
)
def test_bad_arguments_are_refused_by_name(bad):
    with pytest.raises(ValueError, match="must be >= "):
        disagreement(ForestPlanner(), ForestPlanner(), **bad)


def _tem_policy(sin_t_weight_scale: float) -> TEMPolicy:
    """A seeded TEM policy whose first layer reads the TEM's sin t (the fourth input from the
    end, the one channel that moves over a few frames' ages) ``sin_t_weight_scale`` times as
    strongly: 30 makes it lean on it."""
    torch.manual_seed(0)
    policy = TEMPolicy(hidden_dims=(32,))
    with torch.no_grad():
        policy.trunk[0].weight[:, -4] *= sin_t_weight_scale
    return policy


def _blind_tem_policy() -> TEMPolicy:
    """A TEM policy whose first layer does not read its four TEM inputs at all."""
    policy = _tem_policy(1.0)
    with torch.no_grad():
        policy.trunk[0].weight[:, -4:] = 0.0
    return policy


SMALL_FLIGHT = {"num_envs": 4, "steps": 40, "probe_ages": (0.0, 0.1)}


@pytest.mark.parametrize(
    "policy", [TEMPolicy(use_tem=False, hidden_dims=(32,)), _blind_tem_policy()]
)
def test_a_policy_blind_to_the_age_does_not_move_when_the_age_is_replaced(policy):
    from asyncnav.evaluation.tem_use import aoi_sensitivity

    result = aoi_sensitivity(policy, **SMALL_FLIGHT)
    assert result["steps"] == 4 * 40
    for age in ("0.0", "0.1"):
        assert result[age] == [0.0, 0.0, 0.0]
    assert all(s > 0 for s in result["action_std"][:2])


def test_a_policy_leaning_on_its_tem_moves_and_the_code_span_is_the_formulas():
    from asyncnav.evaluation.tem_use import aoi_sensitivity

    result = aoi_sensitivity(_tem_policy(30.0), **SMALL_FLIGHT)
    low, _, high = result["aoi_s"]
    assert 0.0 <= low < high <= 0.2  # async 10 Hz: ages within about two frames
    assert all(change > 1e-2 for change in result["0.1"])
    # Channel 0 is sin t, monotone over these ages; channel 2 is sin(t / 100).
    t_low, t_high = round(low / 0.01) * 0.01, round(high / 0.01) * 0.01
    assert result["tem_code_span"][0] == pytest.approx(math.sin(t_high) - math.sin(t_low), 1e-5)
    assert result["tem_code_span"][2] == pytest.approx(
        math.sin(t_high / 100) - math.sin(t_low / 100), rel=1e-3, abs=1e-6
    )


def test_a_fixed_aoi_pilot_acts_as_the_policy_fed_that_age():
    from asyncnav.pilots import LearnedPilot

    policy = _tem_policy(30.0)
    env = ForestNavVectorEnv(num_envs=3, seed=5)
    try:
        obs, _ = env.reset(seed=5)
        for _ in range(7):  # past the first frame, so the true ages are not all 0
            obs, *_ = env.step(np.zeros((3, 3), np.float32))
        got = LearnedPilot(policy, fixed_aoi=0.25).act(obs, env)
        with torch.no_grad():
            z = policy.encode(torch.from_numpy(obs["image"]))
            state = torch.from_numpy(obs["state"])
            want = policy.mode_action(z, state, torch.full((3,), 0.25))
            true_age = policy.mode_action(z, state, torch.from_numpy(obs["aoi"][:, 0]))
        np.testing.assert_allclose(got, want.numpy(), rtol=0, atol=1e-6)
        assert np.abs(got - true_age.numpy()).max() > 1e-2
    finally:
        env.close()


@pytest.mark.parametrize("age", [-0.01, math.nan, math.inf])
def test_a_fixed_aoi_must_be_a_finite_age(age):
    from asyncnav.pilots import LearnedPilot

    with pytest.raises(ValueError, match="fixed_aoi"):
        LearnedPilot(_tem_policy(1.0), fixed_aoi=age)


def test_a_scripted_pilot_takes_no_fixed_aoi():
    from asyncnav.pilots import make_pilot

    with pytest.raises(ValueError, match="no TEM"):
        make_pilot("gap", fixed_aoi=0.0)


def test_shield_rejections_match_the_numpy_shield_on_the_flown_commands():
    """Every tested command of a fast, jittery pilot, recorded and tested again by the numpy
    shield at each horizon: the same shares; a longer path never rejects fewer."""
    horizons = (0.2, 0.4, 0.8)
    pilot = _Recorder(_Jittery(seed=5, forward=0.5, noise=0.3))
    result = shield_rejections(
        pilot, horizons=horizons, num_envs=4, steps=80, density=0.3, speed=4.0, seed=11
    )
    assert result["steps"] == 320
    env = ForestNavVectorEnv(4, seed=11, density=0.3, v_des=(4.0, 4.0))
    width = float(env.batch.flight_half_width)
    env.close()
    want = {}
    for h in horizons:
        shield = dataclasses.replace(SafetyShield(), radius=0.4, horizon=h, half_width=width)
        rejected = [
            shield_filter(shield, a, o["image"], o["state"], o["aoi"])[1]
            for o, a in zip(pilot.obs, pilot.actions, strict=True)
        ]
        want[h] = float(np.mean(rejected))
    assert result["rejected_fraction"] == pytest.approx(want, abs=1e-12)
    shares = [want[h] for h in horizons]
    assert shares == sorted(shares) and 0 < shares[0] < shares[-1] < 1


def test_shield_rejections_refuses_bad_horizons_and_radii():
    for kwargs in ({"horizons": ()}, {"horizons": (0.0,)}, {"radius": -0.1}):
        with pytest.raises(ValueError, match="horizons > 0 s and a radius > 0 m"):
            shield_rejections(ForestPlanner(), num_envs=1, steps=1, **kwargs)
