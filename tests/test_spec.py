"""asyncnav.spec: the named state layout, outcomes and defaults agree with what the env does."""

from __future__ import annotations

import numpy as np
import pytest

from asyncnav import _core
from asyncnav.envs.nav import ForestNavVectorEnv
from asyncnav.spec import (
    CONTROL_DT,
    DEFAULT_GRID,
    DESIRED_SPEED,
    IMAGE_SHAPE,
    NAV_DEFAULTS,
    OUTCOME_CODES,
    OUTCOME_NAMES,
    REWARD_TERM_NAMES,
    STATE,
    STATE_DIM,
    V_MAX,
    Outcome,
    StateLayout,
)


def test_the_layout_tiles_the_state_vector_in_order():
    spans = [(s.start, s.stop) for _, s in STATE.items()]
    assert spans[0][0] == 0 and spans[-1][1] == STATE_DIM
    assert all(a[1] == b[0] for a, b in zip(spans, spans[1:], strict=False))
    widths = {name: STATE.width(name) for name, _ in STATE.items()}
    assert widths == {
        "goal_offset": 3,
        "quaternion": 4,
        "velocity": 3,
        "angular_velocity": 3,
        "previous_action": 3,
        "desired_speed": 1,
    }
    assert DESIRED_SPEED == STATE.desired_speed.start


@pytest.mark.parametrize(
    "table",
    [
        {"goal_offset": (0, 3)},  # names missing
        {**dict(STATE.items()), "extra": (17, 18)},  # a name too many
        {"goal_offset": (0, 3), "quaternion": (4, 7), "velocity": (7, 10),
         "angular_velocity": (10, 13), "previous_action": (13, 16), "desired_speed": (16, 17)},
        {"goal_offset": (0, 3), "quaternion": (2, 7), "velocity": (7, 10),
         "angular_velocity": (10, 13), "previous_action": (13, 16), "desired_speed": (16, 17)},
        {"goal_offset": (0, 3), "quaternion": (3, 7), "velocity": (7, 10),
         "angular_velocity": (10, 13), "previous_action": (13, 16), "desired_speed": (16, 18)},
    ],
)  # fmt: skip
def test_a_layout_with_gaps_overlaps_or_other_names_is_refused(table):
    table = {k: (v.start, v.stop) if isinstance(v, slice) else v for k, v in table.items()}
    with pytest.raises(ValueError):
        StateLayout.from_table(table, STATE_DIM)


def test_the_named_slices_read_what_the_env_writes():
    env = ForestNavVectorEnv(4, seed=3, v_des=(1.0, 4.0))
    obs, info = env.reset(seed=3)
    s = obs["state"]
    assert s.shape == (4, STATE_DIM)
    np.testing.assert_array_equal(s[:, DESIRED_SPEED], info["v_des"])
    np.testing.assert_allclose(np.linalg.norm(s[:, STATE.quaternion], axis=1), 1.0, atol=1e-6)
    # A rotation keeps lengths: the body-frame goal offset is as long as goal - position.
    for n in range(4):
        _, goal = env.batch.start_goal(n)
        distance = np.linalg.norm(np.subtract(goal, info["position"][n]))
        assert np.linalg.norm(s[n, STATE.goal_offset]) == pytest.approx(distance, rel=1e-5)
    np.testing.assert_array_equal(s[:, STATE.previous_action], 0.0)
    np.testing.assert_array_equal(s[:, STATE.velocity], 0.0)  # at rest at the start
    action = np.float32([[0.5, -0.25, 0.1], [2.0, 0.0, -3.0], [0, 0, 0], [-1, 1, 0.5]])
    obs, *_ = env.step(action)
    np.testing.assert_array_equal(obs["state"][:, STATE.previous_action], np.clip(action, -1, 1))
    # A command forward makes the vehicle move forward (body x) in its first step.
    assert obs["state"][0, STATE.velocity][0] > 0.0
    env.close()


def test_the_outcomes_name_how_episodes_end():
    assert OUTCOME_CODES == (1, 2, 3, 4)
    assert [o.name for o in Outcome] == ["GOAL", "COLLISION", "LIMIT", "TIMEOUT"]
    assert OUTCOME_NAMES == {1: "goal", 2: "collision", 3: "limit", 4: "timeout"}
    assert OUTCOME_NAMES == dict(_core.OUTCOMES)  # the mirror matches the simulator's table
    # In an empty world a pilot that veers sideways leaves the flight band: a limit violation.
    env = ForestNavVectorEnv(2, seed=1, density=0.0, lateral=0.0)
    env.reset(seed=1)
    sideways = np.tile(np.float32([0.3, 0.6, 0.0]), (2, 1))
    for _ in range(3000):
        _, _, term, trunc, info = env.step(sideways)
        if (term | trunc).any():
            break
    assert (term | trunc).all()
    assert list(info["outcome"]) == [Outcome.LIMIT] * 2 and info["limit"].all()
    env.close()


def test_the_defaults_are_those_of_the_env():
    env = ForestNavVectorEnv(2)
    assert tuple(env.batch.v_max) == V_MAX
    assert env.batch.control_dt == CONTROL_DT
    assert env.batch.flight_half_width == NAV_DEFAULTS["flight_half_width"]
    assert env.single_observation_space["image"].shape == IMAGE_SHAPE
    assert IMAGE_SHAPE == (1, DEFAULT_GRID.n_phi, DEFAULT_GRID.n_theta)
    _, info = env.reset(seed=0)
    assert info["reward_terms"].shape == (2, len(REWARD_TERM_NAMES))
    env.close()
    # Every default passed explicitly gives the batch the defaults give.
    plain, explicit = _core.NavBatch(3, seed=4), _core.NavBatch(3, **{**NAV_DEFAULTS, "seed": 4})
    for a, b in zip(plain.observation(), explicit.observation(), strict=True):
        np.testing.assert_array_equal(a, b)
    # ... and they fly the same: rewards, terminations, truncations and info, step by step.
    rng = np.random.default_rng(4)
    ended = 0
    for _ in range(200):
        actions = rng.uniform(-1.0, 1.0, (3, 3)).astype(np.float32)
        actions[:, 0] = 1.0  # full speed ahead, so that episodes end within the steps
        plain.step(actions)
        explicit.step(actions)
        for a, b in zip(plain.observation(), explicit.observation(), strict=True):
            np.testing.assert_array_equal(a, b)
        for a, b in zip(plain.transition(), explicit.transition(), strict=True):
            np.testing.assert_array_equal(a, b)
        info_plain, info_explicit = plain.info(), explicit.info()
        assert info_plain.keys() == info_explicit.keys()
        for key in info_plain:
            np.testing.assert_array_equal(info_plain[key], info_explicit[key], err_msg=key)
        ended += int(plain.transition()[1].sum() + plain.transition()[2].sum())
    assert ended > 0  # the comparison covers episodes that end and restart
    with pytest.raises(TypeError):
        NAV_DEFAULTS["seed"] = 1  # read-only


def test_importing_the_spec_fails_where_outcome_differs_from_the_simulator():
    from asyncnav.spec import _check_outcomes

    _check_outcomes(_core.OUTCOMES)
    with pytest.raises(ImportError, match="_core.OUTCOMES"):
        _check_outcomes({**_core.OUTCOMES, 5: "stalled"})
    with pytest.raises(ImportError, match="_core.OUTCOMES"):
        _check_outcomes({1: "goal", 2: "limit", 3: "collision", 4: "timeout"})
