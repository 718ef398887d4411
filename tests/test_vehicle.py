"""The vehicle as an env keyword: its record round-trips, the env flies the vehicle it is
given (against the dynamics batch on its own), bad vehicles are refused in the user's terms,
and policy files record the vehicle and sensor they were trained with."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from asyncnav import QuadrotorBatch, QuadrotorParams
from asyncnav.envs.nav import ForestNavVectorEnv
from asyncnav.spec import NAV_DEFAULTS, STATE
from asyncnav.vehicle import as_vehicle, vehicle_record

GENTLE = {"max_tilt": 0.3, "mass": 0.9, "velocity_gain": (1.5, 1.5, 2.0)}


def test_the_vehicle_keywords_rebuild_the_vehicle_and_pickle():
    vehicle = QuadrotorParams(**GENTLE, randomize=True, mass_range=0.1)
    assert QuadrotorParams(**vehicle.to_dict()) == vehicle
    assert pickle.loads(pickle.dumps(vehicle)) == vehicle
    assert "randomize" not in QuadrotorParams().to_dict()
    assert NAV_DEFAULTS["vehicle"] == QuadrotorParams().to_dict()
    assert as_vehicle({"max_tilt": 0.3, "inertia": [0.01, 0.01, 0.02]}) == QuadrotorParams(
        max_tilt=0.3, inertia=(0.01, 0.01, 0.02)
    )


def _forward_speed(env: ForestNavVectorEnv, steps: int) -> np.ndarray:
    obs, _ = env.reset(seed=0)
    action = np.tile(np.float32([0.8, 0.0, 0.0]), (env.num_envs, 1))
    for _ in range(steps):
        obs, *_ = env.step(action)
    return obs["state"][:, STATE.velocity][:, 0]


def test_the_env_flies_the_vehicle_it_is_given():
    steps = 40
    default = _forward_speed(ForestNavVectorEnv(1, density=0.0), steps)
    gentle_env = ForestNavVectorEnv(1, density=0.0, vehicle=GENTLE)
    gentle = _forward_speed(gentle_env, steps)
    assert gentle_env.vehicle == QuadrotorParams(**GENTLE)
    assert gentle[0] < 0.8 * default[0]
    # The same vehicle and command in the dynamics batch alone, from rest at the start.
    batch = QuadrotorBatch(
        1, params=QuadrotorParams(**GENTLE), physics_dt=NAV_DEFAULTS["physics_dt"]
    )
    batch.reset(positions=np.float32([[0.0, 0.0, 1.5]]), yaws=np.zeros(1, np.float32))
    command = np.float32([[0.8 * NAV_DEFAULTS["v_max"][0], 0.0, 0.0]])
    for _ in range(steps):
        batch.step(command, dt=0.01)
    assert gentle[0] == pytest.approx(batch.velocity[0, 0], abs=0.05)


@pytest.mark.parametrize(
    ("vehicle", "error", "words"),
    [
        ({"max_tilts": 0.5}, ValueError, "(vehicle) has no parameter 'max_tilts'"),
        ({"max_tilt": 3.0}, ValueError, "max_tilt must be in (0, 1.5) rad, got 3"),
        ({"mass": float("nan")}, ValueError, "(vehicle): mass must be finite"),
        ({"mass": 9.0}, ValueError, "cannot hover"),
        (0.5, TypeError, "(vehicle) must be an asyncnav.QuadrotorParams or a mapping"),
    ],
)
def test_a_bad_vehicle_is_refused_by_name(vehicle, error, words):
    with pytest.raises(error, match=None) as caught:
        ForestNavVectorEnv(1, vehicle=vehicle)
    assert words in str(caught.value)


def test_a_randomizing_vehicle_keeps_its_widths_and_conflicts_with_no_randomization():
    vehicle = QuadrotorParams(randomize=True, mass_range=0.05)
    env = ForestNavVectorEnv(1, vehicle=vehicle, randomize_vehicle=True)
    assert env.vehicle.mass_range == pytest.approx(0.05)
    assert ForestNavVectorEnv(1, randomize_vehicle=True).vehicle.mass_range == pytest.approx(0.2)
    with pytest.raises(ValueError, match=r"randomize_vehicle\) must be left out or True"):
        ForestNavVectorEnv(1, vehicle=vehicle, randomize_vehicle=False)


def test_policy_files_record_their_vehicle_and_sensor(tmp_path):
    torch = pytest.importorskip("torch")
    from asyncnav.models import TEMPolicy, policy_flight_record, save_policy

    torch.manual_seed(0)
    env = {"vehicle": GENTLE, "vehicle_radius": 0.25, "lidar": "mid360", "range_noise_std": 0.02}
    path = save_policy(TEMPolicy(), tmp_path / "p.pt", trained_env_steps=10, env=env)
    record = policy_flight_record(path)
    assert record["vehicle"] == vehicle_record(GENTLE, 0.25)
    assert record["vehicle"]["params"]["max_tilt"] == pytest.approx(0.3)
    assert record["sensor"]["lidar"] == "mid360"
    assert record["sensor"]["range_noise_std"] == 0.02
    assert record["sensor"]["dropout"] == NAV_DEFAULTS["dropout"]
    default = save_policy(TEMPolicy(), tmp_path / "d.pt", trained_env_steps=10)
    assert policy_flight_record(default)["vehicle"] == vehicle_record()


#: What each of Fig. 4's models varies: the timing its last stage flew, and the TEM.
FIG4_MODEL_TIMING = {
    "proposed": ("async", True),
    "ideal": ("ideal", True),
    "no-tem": ("async", False),
    "sync": ("sync", False),  # a conventional synchronous model: no TEM
}


def test_each_shipped_model_was_trained_as_its_name_says():
    pytest.importorskip("torch")
    from asyncnav.models import io, load_policy, policy_flight_record

    shipped = io.shipped_policies()
    assert "proposed" in shipped
    for name in shipped:
        timing, use_tem = FIG4_MODEL_TIMING[name]
        record = policy_flight_record(name)
        assert record["sensor"]["timing"] == timing, name
        assert record["sensor"]["lidar"] == "mid360", name
        assert load_policy(name).use_tem is use_tem, name
