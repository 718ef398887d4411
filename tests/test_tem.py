"""The Temporal Encoding Module against the paper's formula, written out per element."""

import math

import numpy as np
import pytest
import torch

import asyncnav
from asyncnav.models import temporal_encoding_torch


def formula(aoi: float, frequency: float = 1.0) -> list[float]:
    j = round(aoi / 0.01)  # Python's round is half-to-even, like numpy's and torch's
    t = frequency * 0.01 * j
    return [math.sin(t), math.cos(t), math.sin(t / 100), math.cos(t / 100)]


@pytest.mark.parametrize("aoi", [0.0, 0.004, 0.005, 0.0051, 0.03, 0.1, 0.125, 0.137, 1.0, 7.3])
def test_matches_the_formula(aoi):
    got = asyncnav.temporal_encoding(aoi)
    assert got.shape == (4,) and got.dtype == np.float32
    np.testing.assert_allclose(got, formula(aoi), rtol=0, atol=1e-7)


def test_quantises_to_the_control_tick():
    # Ages within the same 10 ms bin share a code; the next bin differs.
    a = asyncnav.temporal_encoding([0.031, 0.029, 0.034])
    np.testing.assert_array_equal(a[0], a[1])
    np.testing.assert_array_equal(a[0], a[2])
    assert not np.array_equal(a[0], asyncnav.temporal_encoding(0.036))


def test_ideal_perception_is_the_zero_code():
    np.testing.assert_array_equal(asyncnav.temporal_encoding(0.0), [0, 1, 0, 1])


def test_shapes_and_torch_parity():
    aoi = np.random.default_rng(0).uniform(0, 0.2, size=(5, 7))
    np_code = asyncnav.temporal_encoding(aoi)
    assert np_code.shape == (5, 7, 4)
    torch_code = temporal_encoding_torch(torch.from_numpy(aoi))
    np.testing.assert_allclose(torch_code.numpy(), np_code, atol=1e-7)


@pytest.mark.parametrize("bad", [-0.01, float("nan"), float("inf"), [0.1, -1.0]])
def test_bad_ages_raise(bad):
    with pytest.raises(ValueError, match="aoi must be finite and >= 0"):
        asyncnav.temporal_encoding(bad)


@pytest.mark.parametrize("frequency", [0.5, 10.0, 31.4])
@pytest.mark.parametrize("aoi", [0.0, 0.03, 0.1, 0.125, 1.0])
def test_a_faster_code_turns_the_phase_by_the_frequency(aoi, frequency):
    want = formula(aoi, frequency)
    np.testing.assert_allclose(asyncnav.temporal_encoding(aoi, frequency), want, atol=1e-6)
    got = temporal_encoding_torch(torch.tensor([aoi], dtype=torch.float32), frequency)[0]
    np.testing.assert_allclose(got.numpy(), want, atol=2e-6)


def test_ten_times_faster_spreads_ten_hz_ages_over_the_code():
    # Over 10 Hz ages (0-0.13 s) the paper's sin t moves 0.13; at 10 rad/s it spans 0.96.
    ages = np.arange(0.0, 0.135, 0.01)
    assert np.ptp(asyncnav.temporal_encoding(ages)[:, 0]) < 0.14
    assert np.ptp(asyncnav.temporal_encoding(ages, 10.0)[:, 0]) > 0.95


@pytest.mark.parametrize("frequency", [0.0, -1.0, math.nan, math.inf])
def test_a_frequency_must_be_finite_and_positive(frequency):
    with pytest.raises(ValueError, match="frequency"):
        asyncnav.temporal_encoding(0.1, frequency)
    from asyncnav.models import TEMPolicy

    with pytest.raises(ValueError, match="frequency"):
        TEMPolicy(tem_frequency=frequency)
