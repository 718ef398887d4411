"""Evaluations over numbered trials: the same worlds whatever the batch layout or the workers,
per-trial records that agree with the env's own, progress that counts every trial, workers
and Ray tasks that give the in-process result, and failures that reach the caller."""

from __future__ import annotations

import math

import numpy as np
import pytest

from asyncnav.envs.nav import ForestNavVectorEnv
from asyncnav.evaluation import TrialResults, evaluate, evaluate_trials
from asyncnav.evaluation.parallel import shards
from asyncnav.evaluation.trials import trials_of_part
from asyncnav.pilots import GapFollower
from asyncnav.spec import Outcome

#: A short course, so that every trial ends within a few hundred steps.
SHORT = {"path_length": 6.0, "density": 0.2, "speed": 2.5, "seed": 4}


def _same(a: TrialResults, b: TrialResults) -> None:
    np.testing.assert_array_equal(a.trial, b.trial)
    np.testing.assert_array_equal(a.outcome, b.outcome)
    for k in ("mean_speed", "mean_aoi", "path_length", "duration"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)


def test_each_trial_meets_its_world_whatever_the_number_of_envs():
    # The gap follower is deterministic and per-env, so its outcomes are exact references.
    one = evaluate_trials(GapFollower(), trials=12, num_envs=12, **SHORT)
    for num_envs in (1, 5, 7):
        _same(one, evaluate_trials(GapFollower(), trials=12, num_envs=num_envs, **SHORT))
    np.testing.assert_array_equal(one.trial, np.arange(12))


def test_trial_records_are_the_envs_own_episode_summaries():
    # Trial t is the first episode of env t of a batch of 12 envs with trial streams (0, 1):
    # fly each env until its first episode ends, reading the env's info, and compare.
    results = evaluate_trials(GapFollower(), trials=12, num_envs=4, **SHORT)
    env = ForestNavVectorEnv(
        12, seed=4, trial_streams=(0, 1), density=0.2, v_des=2.5, path_length=6.0
    )
    obs, _ = env.reset(seed=4)
    pilot, first = GapFollower(), {}
    while len(first) < 12:
        obs, _, term, trunc, info = env.step(pilot.act(obs, env))
        for k in np.flatnonzero(term | trunc):
            first.setdefault(int(k), (int(info["outcome"][k]), float(info["mean_speed"][k])))
    np.testing.assert_array_equal(results.outcome, [first[k][0] for k in range(12)])
    np.testing.assert_allclose(results.mean_speed, [first[k][1] for k in range(12)], rtol=1e-6)
    summary = results.summary()
    assert summary["trials"] == 12
    rates = [summary[f"{n}_rate"] for n in ("success", "collision", "limit", "timeout")]
    assert sum(rates) == pytest.approx(1.0)
    assert summary["success_rate"] == np.mean(results.outcome == Outcome.GOAL)
    reached = [first[k][1] for k in range(12) if first[k][0] == Outcome.GOAL]
    if reached:
        assert summary["success_speed"] == pytest.approx(np.mean(reached), rel=1e-6)
    else:
        assert summary["success_speed"] is None


def test_the_successes_speed_averages_only_the_trials_that_reached_the_goal():
    def results(outcomes, speeds):
        n = len(outcomes)
        return TrialResults(
            trial=np.arange(n),
            outcome=np.array([int(o) for o in outcomes]),
            mean_speed=np.array(speeds, float),
            **{k: np.zeros(n) for k in ("mean_aoi", "path_length", "duration")},
        )

    mixed = results(
        [Outcome.GOAL, Outcome.TIMEOUT, Outcome.GOAL, Outcome.COLLISION], [2, 0.5, 3, 1]
    )
    assert mixed.success_speed == 2.5 and mixed.summary()["success_speed"] == 2.5
    assert mixed.summary()["mean_speed"] == pytest.approx(1.625)
    none = results([Outcome.TIMEOUT, Outcome.COLLISION], [0.5, 1.0])
    assert math.isnan(none.success_speed) and none.summary()["success_speed"] is None


def test_the_trials_are_dealt_evenly_and_every_trial_is_flown_once():
    parts = shards(trials=10, num_envs=7, workers=3, seed=0, env_kwargs={})
    assert [p.num_envs for p in parts] == [2, 3, 2] and [p.first for p in parts] == [0, 1, 2]
    assert {p.stride for p in parts} == {3}
    assert [trials_of_part(p.first, 3, 10) for p in parts] == [4, 3, 3]
    assert len(shards(trials=2, num_envs=256, workers=4, seed=0, env_kwargs={})) == 2
    with pytest.raises(ValueError, match="workers"):
        shards(trials=2, num_envs=8, workers=0, seed=0, env_kwargs={})


def test_results_round_trip_and_refuse_a_trial_flown_twice():
    results = evaluate_trials(GapFollower(), trials=5, num_envs=5, **SHORT)
    _same(results, TrialResults.from_dict(results.to_dict()))
    with pytest.raises(ValueError, match="flown once"):
        TrialResults.merge([results, results])


def test_progress_counts_every_trial():
    from asyncnav.evaluation.parallel import run_shards

    counted = []
    parts = shards(9, 4, 1, 4, {"density": 0.2, "v_des": 2.5, "path_length": 6.0})
    run_shards(GapFollower(), parts, report=counted.append)
    assert sum(counted) == 9


def test_worker_processes_give_the_in_process_result():
    alone = evaluate_trials(GapFollower(), trials=8, num_envs=4, **SHORT)
    _same(alone, evaluate_trials(GapFollower(), trials=8, num_envs=4, workers=2, **SHORT))


class FailingPilot(GapFollower):
    """A pilot that fails on its first action: the error must reach the caller."""

    def actions(self, image, state):
        raise RuntimeError("this pilot fails on purpose")


def test_a_failing_worker_raises_its_error_in_the_caller():
    with pytest.raises(RuntimeError, match="fails on purpose"):
        evaluate(FailingPilot(), trials=4, num_envs=4, workers=2, **SHORT)


def test_a_worker_told_to_stop_stops():
    from asyncnav.evaluation.trials import TrialsStopped, fly_trials

    kwargs = {"density": 0.2, "v_des": 2.5, "path_length": 6.0}
    asked = []
    with pytest.raises(TrialsStopped, match="0 of 4"):
        fly_trials(
            GapFollower(),
            trials=4,
            first=0,
            stride=1,
            num_envs=2,
            seed=1,
            env_kwargs=kwargs,
            stopped=lambda: asked.append(1) or True,
        )
    assert asked == [1]


def test_the_shield_counts_the_control_steps_of_the_scored_trials_only():
    from asyncnav.pilots import ShieldedPilot
    from asyncnav.safety import SafetyShield

    # 2 envs for 5 trials: envs fly on past the last trial, and every trial but the first
    # two begins after an autoreset step whose action the env drops.
    results = evaluate_trials(
        ShieldedPilot(GapFollower(), SafetyShield()), trials=5, num_envs=2, **SHORT
    )
    assert results.shield_steps == results.env_steps


def test_workers_from_a_script_on_stdin_fail_with_a_reason():
    import subprocess
    import sys

    script = (
        "from asyncnav.evaluation import evaluate\n"
        "from asyncnav.pilots import GapFollower\n"
        "evaluate(GapFollower(), trials=4, num_envs=4, workers=2, path_length=4.0)\n"
    )
    ran = subprocess.run(
        [sys.executable, "-"], input=script, capture_output=True, text=True, timeout=300
    )
    assert ran.returncode != 0
    assert "RuntimeError: worker processes could not start" in ran.stderr, ran.stderr[-2000:]


def test_bad_arguments_are_refused_before_flying():
    for bad, match in (
        ({"trials": 0}, "trials"),
        ({"num_envs": -1}, "num_envs"),
        ({"workers": 0}, "workers"),
    ):
        with pytest.raises(ValueError, match=match):
            evaluate(GapFollower(), **{"trials": 2, **bad})


@pytest.fixture(scope="module")
def local_ray():
    ray = pytest.importorskip("ray")
    from pathlib import Path

    # The workers import this module to unpickle its FailingPilot.
    tests = str(Path(__file__).parent)
    ray.init(
        num_cpus=2,
        include_dashboard=False,
        log_to_driver=False,
        runtime_env={"env_vars": {"PYTHONPATH": tests}},
    )
    yield ray
    ray.shutdown()


def test_the_cluster_says_how_many_tasks_run_at_once(local_ray):
    from asyncnav.workers import ray_cpus

    assert ray_cpus("auto") == 2  # the fixture's num_cpus


def test_ray_tasks_give_the_in_process_result(local_ray):
    alone = evaluate_trials(GapFollower(), trials=8, num_envs=4, **SHORT)
    counted = []
    on_ray = evaluate_trials(
        GapFollower(), trials=8, num_envs=4, workers=2, ray_address="auto", **SHORT
    )
    _same(alone, on_ray)
    from asyncnav.evaluation.parallel import run_shards

    parts = shards(8, 4, 2, 4, {"density": 0.2, "v_des": 2.5, "path_length": 6.0})
    run_shards(GapFollower(), parts, workers=2, ray_address="auto", report=counted.append)
    assert sum(counted) == 8
    with pytest.raises(RuntimeError, match="fails on purpose"):
        evaluate(FailingPilot(), trials=4, num_envs=4, workers=2, ray_address="auto", **SHORT)
