"""Bad input gets a message in the user's terms: the keyword, its meaning, the value given.

Env keywords (asyncnav.envs.keywords), non-finite actions, num_envs, unreadable policy files
(asyncnav.models.io.load_policy) and flights outside the conditions a policy was trained in
(asyncnav.models.io.check_envelope). Each refusal is paired with a value on the right side of
the rule it states, which must work: the message's rule is the one the simulator applies.
"""

import json
import math
import pickle
import re
import warnings

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

import asyncnav
from asyncnav import World
from asyncnav.checkpoint import save_checkpoint
from asyncnav.cli import main
from asyncnav.envs.keywords import KEYWORDS, label
from asyncnav.envs.nav import ForestNavEnv, ForestNavVectorEnv
from asyncnav.errors import CheckpointError, OutsideTrainingWarning, PolicyFileError
from asyncnav.models.io import (
    DOCUMENTED_DENSITY,
    DOCUMENTED_SPEED,
    check_envelope,
    load_policy,
    policy_provenance,
    save_policy,
    training_envelope,
)
from asyncnav.models.policy import TEMPolicy
from asyncnav.worlds import WorldFile

NAN, INF = math.nan, math.inf

# (keyword, bad value, the value as the message shows it, words of the rule, a good value
# on the other side of that rule).
#: An empty world with a route along x, and a World with none.
_OPEN_WORLD = WorldFile(World(), (0.0, 0.0, 1.5), (20.0, 0.0, 1.5))
_BARE_WORLD = World()

REFUSED = [
    ("seed", -1, "-1", "must be >= 0", 0),
    ("seed", 2.5, "2.5", "must be an integer", 3),
    ("timing", "fast", "'fast'", "must be 'ideal', 'async' or 'sync'", "sync"),
    ("control_hz", 0.0, "0", "must be > 0", 50.0),
    ("control_hz", NAN, "nan", "must be finite", 100.0),
    ("control_hz", 1e9, "1e+09", "must be <= 100000", 1e5),
    ("perception_hz", 0.0, "0", "must be in (0, control_hz = 100]", 100.0),
    ("perception_hz", 200.0, "200", "must be in (0, control_hz = 100]", 5.0),
    ("perception_hz", 1e-4, "0.0001", "must be >= control_hz / 100000 = 0.001", 1e-3),
    ("latency", (0.2, 0.1), "(0.2, 0.1)", "must be (min, max) with 0 <= min <= max", (0.1, 0.1)),
    ("latency", (-0.01, 0.1), "(-0.01, 0.1)", "0 <= min <= max", (0.0, 0.1)),
    ("latency", (0.0, 5.0), "(0, 5)", "holds 51 frames of 10 Hz in flight", (0.0, 0.5)),
    ("latency", (1e30, 1e31), "(1e+30, 1e+31)", "frames of 10 Hz in flight", (0.0, 0.5)),
    ("latency", [0.0, 0.1, 0.2], "(0, 0.1, 0.2)", "must be 2 numbers", [0.0, 0.1]),
    ("latency_distribution", "gauss", "'gauss'", "must be 'uniform' or 'normal'", "normal"),
    ("drop_prob", 1.0, "1", "must be in [0, 1)", 0.99),
    ("path_length", 0.0, "0", "must be > 0", 0.5),
    ("path_length", INF, "inf", "must be finite", 40.0),
    ("width", 2.0, "2", "must be >= 2 lateral = 4", 4.0),
    ("density", -0.1, "-0.1", "must be >= 0", 0.0),
    ("density", NAN, "nan", "must be finite", 0.3),
    ("density", "dense", "'dense'", "must be a number or a range (low, high)", 0.3),
    ("density", (0.3, 0.1), "(0.3, 0.1)", "0 <= low <= high", (0.1, 0.3)),
    ("side", (0.6, 0.4), "(0.6, 0.4)", "must be (low, high) with 0 < low <= high", (0.4, 0.4)),
    ("height", (0.0, 1.0), "(0, 1)", "must be (low, high) with 0 < low <= high", (3.0, 3.0)),
    ("v_des", 0.0, "0", "must be > 0", 0.1),
    ("v_des", (3.0, 1.0), "(3, 1)", "(low, high) with 0 < low <= high", (1.0, 3.0)),
    ("v_des", (INF, INF), "(inf, inf)", "must be finite", (4.0, 4.0)),
    ("v_des", 1e30, "(1e+30, 1e+30)", "must be <= 100 m/s", 100.0),
    ("lidar", "velodyne", "'velodyne'", "must be 'grid' or 'mid360'", "mid360"),
    ("range_noise_std", -1.0, "-1", "must be finite and >= 0", 0.0),
    ("dropout", 1.5, "1.5", "must lie in [0, 1]", 1.0),
    ("lidar_offset", (0.0, 0.0, NAN), "(0, 0, nan)", "must be finite", (0.0, 0.0, 0.1)),
    ("lidar_offset", (0.0, 0.1), "(0, 0.1)", "must be 3 numbers", [0.1, 0.0, 0.1]),
    ("physics_dt", 0.0, "0", "must be finite and > 0", 0.01),
    ("physics_dt", 1e-6, "1e-06", "must be >= control step / 1000 = 0.00001 s", 1e-5),
    ("v_max", (5.0, 5.0, -2.0), "(5, 5, -2)", "must be finite and > 0", (5.0, 5.0, 0.5)),
    ("goal_radius", 0.0, "0", "must be > 0", 0.1),
    ("goal_radius", 1e39, "1e+39", "must lie within float32's range", 3e38),
    ("vehicle_radius", 0.0, "0", "must be > 0", 0.1),
    ("vehicle_radius", 2.0, "2", "smaller than the height the vehicle starts", 0.5),
    ("vehicle_body", (0.5, 0.0, 0.1), "(0.5, 0, 0.1)", "have three sides > 0", (0.5, 0.5, 0.1)),
    ("vehicle_body", (0.5, NAN, 0.1), "(0.5, nan, 0.1)", "must be finite", (0.5, 0.5, 0.1)),
    ("vehicle_body", (0.5, 0.5), "(0.5, 0.5)", "must be 3 numbers", (0.5, 0.5, 0.1)),
    ("vehicle_body", (0.0, 0.0, 0.0), "(0, 0, 0)", "have three sides > 0", (0.1, 0.1, 0.1)),
    ("lateral", 9.0, "9", "must lie in [0, width / 2] = [0, 8]", 0.0),
    ("lateral", 3.0, "3", "must be < flight_half_width / 2 = 2.5", 2.4),
    ("flight_half_width", 3.0, "3", "must be > 2 lateral = 4", 4.5),
    ("reward_weights", (NAN, 1.0, 1.0, 1.0), "(nan, 1, 1, 1)", "must be finite", (0, 1, 1, 1)),
    ("terminal_rewards", (INF, 0.0, 0.0), "(inf, 0, 0)", "must be finite", (1.0, 0.0, 0.0)),
    ("randomize_vehicle", "yes", "'yes'", "must be True or False", True),
    ("trial_streams", (-1, 4), "(-1, 4)", "must be 2 integers >= 0", (0, 4)),
    ("trial_streams", (0.5, 4), "(0.5, 4)", "must be 2 integers >= 0", (3, 4)),
    ("vehicle", {"max_tilts": 0.5}, "{'max_tilts': 0.5}", "has no parameter 'max_tilts'", {}),
    ("vehicle", {"max_tilt": 3.0}, "3", "max_tilt must be in (0, 1.5) rad", {"max_tilt": 1.0}),
    ("vehicle", {"mass": NAN}, "nan", "mass must be finite", {"mass": 1.0}),
    ("vehicle", 0.5, "0.5", "must be an asyncnav.QuadrotorParams or a mapping", {}),
    ("trunk", "cone", "'cone'", "must be one of", "cylinder"),
    ("world", "nowhere.toml", "'nowhere.toml'", "does not exist", _OPEN_WORLD),
    ("world", _BARE_WORLD, repr(_BARE_WORLD), "must come with start and goal", _OPEN_WORLD),
    ("start", (0.0, 0.0, 1.5), "(0, 0, 1.5)", "must come with world", None),
    ("goal", (20.0, 0.0, 1.5), "(20, 0, 1.5)", "must come with world", None),
    ("dynamic_obstacles", 101, "101", "must be <= 100", 2),
    ("dynamic_obstacles", -1, "-1", "must be >= 0", 0),
    ("dynamic_speed", 0.0, "0", "must be > 0", 1.0),
    ("dynamic_speed", (2.0, 1.0), "(2, 1)", "0 < low <= high", (1.0, 2.0)),
]


@pytest.mark.parametrize(("keyword", "bad", "shown", "rule", "good"), REFUSED)
def test_a_refused_keyword_is_named_with_its_words_rule_and_value(keyword, bad, shown, rule, good):
    with pytest.raises((ValueError, TypeError)) as refused:
        ForestNavVectorEnv(1, **{keyword: bad})
    message = str(refused.value)
    assert message.startswith(label(keyword)) and keyword in message
    assert rule in message
    assert f"got {shown}" in message or f"= {shown} is refused" in message
    assert "is violated" not in message and "invalid simulator configuration" not in message
    ForestNavVectorEnv(1, **{keyword: good}).close()


def test_every_keyword_has_words_and_a_refusal():
    """A keyword of the simulator without words in KEYWORDS, or without a case above, fails."""
    assert set(asyncnav.spec.NAV_DEFAULTS) | {"num_envs"} == set(KEYWORDS)
    assert set(asyncnav.spec.NAV_DEFAULTS) == {case[0] for case in REFUSED}


def test_a_rule_of_two_keywords_names_the_one_given():
    with pytest.raises(ValueError, match=r"^half-width .*\(flight_half_width, m\).* got 3$"):
        ForestNavVectorEnv(1, flight_half_width=3.0)
    with pytest.raises(ValueError, match=r"^lateral spread .*\(lateral, m\).* got 3$"):
        ForestNavVectorEnv(1, lateral=3.0)


def test_an_unknown_keyword_is_named_by_the_simulator():
    with pytest.raises(TypeError, match="densty"):
        ForestNavVectorEnv(1, densty=0.2)


@pytest.mark.parametrize(
    "make", [ForestNavVectorEnv, lambda n: gymnasium.make_vec("asyncnav/ForestNav-v0", num_envs=n)]
)
def test_num_envs_below_one_is_a_value_error(make):
    for n in (-1, 0):
        with pytest.raises(ValueError, match=rf"^num_envs must be >= 1, got {n}$"):
            make(n)
    for n in (2.5, True):
        with pytest.raises(TypeError, match="num_envs must be an integer"):
            make(n)
    # More envs than any memory holds: a message, not a failed allocation inside Rust.
    with pytest.raises(ValueError, match=r"num_envs must be <= 1,048,576"):
        make(2**45)
    make(2).close()


def test_actions_that_are_not_real_numbers_are_refused_by_their_dtype():
    env = ForestNavVectorEnv(2, seed=1)
    env.reset(seed=1)
    for bad in (np.array([["1", "0", "0"]] * 2), np.array([[1j, 0, 0]] * 2)):
        with pytest.raises(TypeError, match=f"actions must be real numbers.*{bad.dtype}"):
            env.step(bad)
    env.step(np.zeros((2, 3), dtype=np.int64))  # integers are real numbers
    env.close()


def test_eval_with_speed_zero_says_so_in_the_users_terms(capsys):
    code = main(["eval", "--policy", "gap", "--trials", "1", "--speed", "0"])
    err = capsys.readouterr().err
    assert code == 2
    assert "desired speed (v_des, m/s) must be > 0" in err and "got 0" in err
    assert "is violated" not in err


def _twins(n):
    a, b = ForestNavVectorEnv(n, seed=3), ForestNavVectorEnv(n, seed=3)
    a.reset(seed=3)
    b.reset(seed=3)
    return a, b


def _assert_same_step(got, want):
    for k in ("image", "state", "aoi"):
        np.testing.assert_array_equal(got[0][k], want[0][k], err_msg=k)
    for g, w in zip(got[1:4], want[1:4], strict=True):
        np.testing.assert_array_equal(g, w)
    for k in want[4]:
        np.testing.assert_array_equal(got[4][k], want[4][k], err_msg=k)


def test_non_finite_actions_name_the_envs_and_the_range_and_lose_nothing():
    env, twin = _twins(4)
    good = np.tile(np.float32([0.6, 0.1, 0.0]), (4, 1))
    for _ in range(3):
        _assert_same_step(env.step(good), twin.step(good))
    bad = good.copy()
    bad[1, 2], bad[3, 0] = np.nan, -np.inf
    with pytest.raises(ValueError) as refused:
        env.step(bad)
    message = str(refused.value)
    assert "actions must be finite numbers in [-1, 1]" in message
    assert "env 1: [0.6" in message and "nan]" in message and "env 3: [-inf" in message
    assert "env 0" not in message and "env 2" not in message
    trace = len(env._trace.points)
    # Nothing moved: the next steps equal those of the twin that never saw the bad call.
    for _ in range(3):
        _assert_same_step(env.step(good), twin.step(good))
    assert len(env._trace.points) == trace + 3
    np.testing.assert_array_equal(env.new_frame, twin.new_frame)


def test_a_huge_finite_action_is_clipped_like_one():
    env, twin = _twins(2)
    huge = np.array([[1e300, -1e300, 0.5]] * 2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow on the way to float32
        got = env.step(huge)
    _assert_same_step(got, twin.step(np.clip(huge, -1, 1).astype(np.float32)))


def test_a_non_finite_action_of_one_env_says_so_and_the_checker_still_passes():
    env, twin = ForestNavEnv(seed=1), ForestNavEnv(seed=1)
    env.reset(seed=1)
    twin.reset(seed=1)
    with pytest.raises(
        ValueError,
        match=r"^action must be finite numbers in \[-1, 1\].*"
        r"got \[0.5, nan, 0.0\]; the env is unchanged$",
    ):
        env.step([0.5, np.nan, 0.0])
    a = np.float32([0.5, 0.0, 0.0])
    got, want = env.step(a), twin.step(a)
    for k in want[0]:
        np.testing.assert_array_equal(got[0][k], want[0][k])
    assert got[1:4] == want[1:4]
    check_env(ForestNavEnv(), skip_render_check=True)


# --- policy files ------------------------------------------------------------------------


def _policy_file(tmp_path, recipe=""):
    torch.manual_seed(0)
    policy = TEMPolicy(hidden_dims=(16,))
    return policy, save_policy(policy, tmp_path / "p.pt", trained_env_steps=5, recipe=recipe)


def _bad_files(tmp_path):
    """{name: (path, words of what is wrong)} of files that hold no loadable policy."""
    _, good = _policy_file(tmp_path)
    raw = good.read_bytes()
    files = {}

    def write(name, data, why):
        path = tmp_path / name
        path.write_bytes(data)
        files[name] = (path, why)

    write("empty.pt", b"", "it is empty")
    write("cut.pt", raw[: len(raw) // 2], "cut short or damaged")
    write("text.pt", b"step,reward\n0,1.0\n", "not a torch file")
    write("pickled.pt", pickle.dumps({"a": 1}, protocol=2), "not a torch file")
    torch.save(torch.nn.Linear(2, 2), tmp_path / "module.pt")
    files["module.pt"] = (tmp_path / "module.pt", "pickled Python objects")
    torch.save({"model": {"w": torch.ones(2)}}, tmp_path / "plain.pt")
    files["plain.pt"] = (tmp_path / "plain.pt", "not an asyncnav-checkpoint-v1 file")
    files["nopolicy.pt"] = (save_checkpoint(tmp_path / "nopolicy.pt", {"w": 1}), "no policy")
    # A policy file whose weights lack a layer of the architecture it records.
    state = dict(TEMPolicy(hidden_dims=(16,)).state_dict())
    state.pop(next(iter(state)))
    arch = {"use_tem": True, "hidden_dims": [16], "model": state}
    files["misfit.pt"] = (save_checkpoint(tmp_path / "misfit.pt", arch), "do not fit")
    (tmp_path / "folder.pt").mkdir()
    files["folder.pt"] = (tmp_path / "folder.pt", "is a folder")
    return files


def test_a_file_without_a_loadable_policy_says_what_it_is_and_what_was_expected(tmp_path):
    for name, (path, why) in _bad_files(tmp_path).items():
        # Provenance and envelope read the records only, which a misfit file has.
        readers = [load_policy]
        if name != "misfit.pt":
            readers += [policy_provenance, training_envelope]
        for read in readers:
            with warnings.catch_warnings():
                warnings.simplefilter("error")  # torch's remarks stay out of the way
                with pytest.raises(PolicyFileError) as refused:
                    read(path)
            message = str(refused.value)
            assert isinstance(refused.value, CheckpointError)
            assert str(path) in message and why in message, (name, message)
            assert "asyncnav.save_policy" in message and "training checkpoint" in message
            assert "weights_only" not in message, name


def test_a_missing_file_names_the_path_and_what_was_expected(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"no policy file at .*missing\.pt: expected"):
        load_policy(tmp_path / "missing.pt")
    assert main(["eval", "--policy", str(tmp_path / "missing.pt"), "--trials", "1"]) == 2


def test_a_good_policy_file_still_loads_with_its_weights(tmp_path):
    policy, path = _policy_file(tmp_path)
    loaded = load_policy(path)
    for k, v in policy.state_dict().items():
        torch.testing.assert_close(loaded.state_dict()[k], v, rtol=0, atol=0)


# --- training envelope -------------------------------------------------------------------


def _recipe(imitation_env, refine_v_des):
    imitation = {"seed": 1, "env": imitation_env, "hidden_dims": [16]}
    refine = {"rounds": 2, "v_des": refine_v_des}
    return f"DART of the teacher: {json.dumps(imitation)} | then refined: {json.dumps(refine)}"


def _warned(**kw):
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        messages = check_envelope(**kw)
    assert [str(w.message) for w in seen] == messages
    assert all(w.category is OutsideTrainingWarning for w in seen)
    return messages


def test_the_envelope_is_the_hull_of_the_recorded_stages(tmp_path):
    recipe = _recipe({"density": [0.15, 0.25], "v_des": 2.0}, [1.0, 3.0])
    _, path = _policy_file(tmp_path, recipe)
    envelope = training_envelope(path)
    assert envelope.density == (0.15, 0.25) and envelope.density_source == "recorded"
    assert envelope.speed == (1.0, 3.0) and envelope.speed_source == "recorded"
    assert training_envelope(load_policy(path)) == envelope  # load_policy keeps it
    assert _warned(policy_or_path=path, density=0.25, speed=3.0) == []  # on the bounds
    assert _warned(policy_or_path=path, density=0.15, speed=(1.0, 3.0)) == []
    (density,) = _warned(policy_or_path=path, density=0.3, speed=2.0)
    assert "obstacle density 0.3" in density and "0.15-0.25" in density
    assert "was trained on" in density and str(path) in density
    (speed,) = _warned(policy_or_path=path, density=0.2, speed=(2.0, 3.5))
    assert "desired speed 2-3.5 m/s" in speed and "1-3 m/s" in speed


def test_what_the_file_does_not_record_takes_the_documented_envelope(tmp_path):
    _, path = _policy_file(tmp_path, _recipe(None, [2.0, 3.0]))
    envelope = training_envelope(path)
    assert envelope.density == DOCUMENTED_DENSITY == (0.1, 0.3)
    assert envelope.density_source == "documented"
    assert envelope.speed == (2.0, 3.0)
    (message,) = _warned(policy_or_path=path, density=5.0, speed=2.5)
    assert "obstacle density 5 /m^2" in message and "0.1-0.3 /m^2" in message
    assert "documented envelope" in message
    assert _warned(policy_or_path=path, density=0.1, speed=2.0) == []
    # A policy that does not come from a file: the documented envelope for both.
    assert training_envelope(TEMPolicy(hidden_dims=(16,))).speed == DOCUMENTED_SPEED == (1, 4)


def test_a_training_checkpoint_records_its_runs_env(tmp_path):
    config = {"use_tem": True, "hidden_dims": [16], "env": {"v_des": [2.0, 3.0]}}
    path = save_checkpoint(tmp_path / "c.pt", {"config": config, "stage_steps": [1, 2]})
    envelope = training_envelope(path)
    assert envelope.speed == (2.0, 3.0) and envelope.speed_source == "recorded"
    assert envelope.density_source == "documented"


def test_the_pretrained_policy_envelope_is_the_speed_range_its_recipe_names():
    _, recipe = policy_provenance("pretrained")
    found = [
        (float(lo), float(hi)) for lo, hi in re.findall(r'"v_des": \[([\d.]+), ([\d.]+)\]', recipe)
    ]
    assert found  # the shipped file records its training speeds
    envelope = training_envelope("pretrained")
    assert envelope.speed == (min(f[0] for f in found), max(f[1] for f in found))
    assert _warned(policy_or_path="pretrained", density=0.2, speed=2.5) == []  # Table I
    assert _warned(policy_or_path="pretrained", density=0.3, speed=4.0) == []  # Fig. 4's edge
    (message,) = _warned(policy_or_path="pretrained", density=0.2, speed=4.5)
    assert "desired speed 4.5 m/s" in message and "the shipped 'pretrained' policy" in message


def test_a_bad_condition_to_check_is_a_value_error():
    with pytest.raises(ValueError, match="density"):
        check_envelope(TEMPolicy(hidden_dims=(16,)), density=NAN, speed=2.0)


def test_a_corrupt_checkpoint_names_the_failure_without_torchs_advice(tmp_path):
    from asyncnav.checkpoint import load_checkpoint

    path = tmp_path / "torn.pt"
    path.write_bytes(b"PK\x03\x04 not a whole zip archive")
    with pytest.raises(CheckpointError, match=r"torn\.pt is not a readable asyncnav checkpoint"):
        load_checkpoint(path)
    with pytest.raises(CheckpointError) as refused:
        load_checkpoint(path)
    assert "weights_only" not in str(refused.value)


def test_pretrained_is_the_proposed_model_and_a_model_not_shipped_names_its_recipe(monkeypatch):
    from asyncnav.models import io

    proposed, pretrained = asyncnav.load_policy("proposed"), asyncnav.load_policy("pretrained")
    for a, b in zip(proposed.state_dict().values(), pretrained.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    assert "proposed" in io.shipped_policies()
    # A build without the Ideal Case's file: the message says how to make it.
    monkeypatch.setitem(io.SHIPPED_POLICIES, "ideal", "no_such_policy.pt")
    with pytest.raises(FileNotFoundError, match=r"ships no 'ideal' policy.*asyncnav recipe ideal"):
        asyncnav.load_policy("ideal")
