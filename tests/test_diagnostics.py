"""The student-against-teacher disagreement on the student's own flights, against pilots whose
gap to the planner is known exactly."""

from __future__ import annotations

import math

import numpy as np
import pytest

from asyncnav.models.policy import TEMPolicy
from asyncnav.training.diagnostics import disagreement
from asyncnav.training.planner import ForestPlanner


class _Offset:
    """The planner's own action plus a fixed offset (action units): on every state it flies,
    its gap to the planner is exactly that offset."""

    def __init__(self, offset):
        self.planner, self.offset = ForestPlanner(), np.float32(offset)

    def act_in(self, env, obs):
        return np.clip(self.planner.act_in(env, obs) + self.offset, -1.0, 1.0)


def test_the_planner_agrees_with_itself():
    result = disagreement(ForestPlanner(), ForestPlanner(), num_envs=4, steps=60, seed=3)
    assert result["steps"] == 240
    assert result["mean"] == 0.0 and result["fraction_above"] == 0.0
    assert math.isnan(result["reversal_fraction"])


def test_a_forward_offset_is_measured_exactly_and_is_no_reversal():
    # Forward labels stay below v_des / 5 m/s = 0.5, so 0.35 more is never clipped.
    result = disagreement(
        _Offset([0.35, 0.0, 0.0]), ForestPlanner(), num_envs=4, steps=60, seed=3, density=0.0
    )
    assert result["mean"] == pytest.approx(0.35, abs=1e-6)
    assert result["p99"] == pytest.approx(0.35, abs=1e-6)
    assert result["fraction_above"] == 1.0  # threshold 0.3
    assert result["reversal_fraction"] == 0.0  # the lateral commands are the planner's
    assert result["collisions"] == 0 and math.isnan(result["before_collision_mean"])


def test_a_learned_student_is_flown_at_its_mode_and_measured_in_range():
    result = disagreement(TEMPolicy(), ForestPlanner(), num_envs=3, steps=40, seed=4)
    assert result["steps"] == 120
    assert 0.0 <= result["mean"] <= result["p99"] <= 2.0
    assert 0.0 <= result["fraction_above"] <= 1.0


def test_crashes_are_found_and_the_steps_before_them_measured():
    # Full speed forward (clipped to 1: 0.5 above the planner's forward label) into a dense
    # forest: every env crashes within the 200 steps.
    result = disagreement(
        _Offset([1.0, 0.0, 0.0]), ForestPlanner(), num_envs=4, steps=200, seed=2, density=0.6
    )
    assert result["collisions"] >= 4
    assert result["before_collision_mean"] > 0.3


@pytest.mark.parametrize(
    "bad", [dict(num_envs=0), dict(steps=0), dict(threshold=-0.1), dict(before_collision_s=-1)]
)
def test_bad_arguments_are_refused_by_name(bad):
    with pytest.raises(ValueError, match="must be >= "):
        disagreement(ForestPlanner(), ForestPlanner(), **bad)
