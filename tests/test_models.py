"""The TEM policy: Beta actor bounds and density, the TEM ablation, shapes and errors."""

import numpy as np
import pytest
import torch
from reference import rotation_matrix
from scipy import stats

from asyncnav.models import BetaActionHead, TEMPolicy
from asyncnav.models.policy import (
    WORLD_OFFSET_SCALES,
    body_to_heading,
    feature_width,
    state_features,
)


def inputs(batch=8, seed=0):
    g = torch.Generator().manual_seed(seed)
    image = torch.rand(batch, 1, 13, 60, generator=g) * 10
    state = torch.randn(batch, 17, generator=g)
    aoi = torch.rand(batch, generator=g) * 0.13
    return image, state, aoi


def test_beta_parameters_exceed_one_even_for_extreme_logits():
    head = BetaActionHead(4, 3)
    with torch.no_grad():
        head.linear.weight.zero_()
        for bias in (-1e4, -50.0, 0.0, 50.0):
            head.linear.bias.fill_(bias)
            dist = head(torch.zeros(2, 4))
            assert torch.all(dist.concentration1 > 1) and torch.all(dist.concentration0 > 1)
            assert torch.isfinite(dist.concentration1).all()


def test_sampled_actions_stay_in_the_box():
    policy = TEMPolicy()
    image, state, aoi = inputs(256)
    z = policy.encode(image)
    for deterministic in (False, True):
        action, log_prob, value = policy.act(z, state, aoi, deterministic=deterministic)
        assert action.shape == (256, 3) and log_prob.shape == (256,) and value.shape == (256,)
        assert torch.all(action >= -1) and torch.all(action <= 1)
        assert torch.isfinite(log_prob).all()


def test_log_prob_equals_scipy_beta_with_the_jacobian():
    head = BetaActionHead(5, 3)
    dist = head(torch.randn(4, 5))
    action = torch.rand(4, 3) * 1.8 - 0.9
    got = BetaActionHead.log_prob(dist, action).detach().numpy()
    a, b = dist.concentration1.detach().numpy(), dist.concentration0.detach().numpy()
    u = (action.numpy() + 1) / 2
    expected = (stats.beta.logpdf(u, a, b) - np.log(2)).sum(-1)
    np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-5)


def test_deterministic_action_is_the_mode():
    policy = TEMPolicy()
    image, state, aoi = inputs(16)
    z = policy.encode(image)
    dist, _ = policy(z, state, aoi)
    action, _, _ = policy.act(z, state, aoi, deterministic=True)
    grid = torch.linspace(1e-4, 1 - 1e-4, 2001)
    dens = dist.log_prob(grid[:, None, None].expand(-1, 16, 3))  # (G, 16, 3)
    mode = 2 * grid[dens.argmax(0)] - 1
    torch.testing.assert_close(action, mode, atol=2e-3, rtol=0)


def test_the_point_actions_are_the_betas_mode_and_mean():
    policy = TEMPolicy()
    image, state, aoi = inputs(16)
    z = policy.encode(image)
    with torch.no_grad():
        dist, _ = policy(z, state, aoi)
    # The mean by quadrature of the density, the mode as act(deterministic=True) gives it.
    grid = torch.linspace(1e-5, 1 - 1e-5, 20001, dtype=torch.float64)
    a = dist.concentration1.double()
    b = dist.concentration0.double()
    density = torch.distributions.Beta(a, b).log_prob(grid[:, None, None]).exp()
    mean = torch.trapezoid(grid[:, None, None] * density, grid, dim=0)
    got = policy.point_action(z, state, aoi, "mean")
    torch.testing.assert_close(got.double(), 2 * mean - 1, atol=1e-4, rtol=0)
    mode = policy.act(z, state, aoi, deterministic=True)[0]
    torch.testing.assert_close(policy.point_action(z, state, aoi, "mode"), mode)
    torch.testing.assert_close(policy.mode_action(z, state, aoi), mode)
    with pytest.raises(ValueError, match="mode"):
        policy.point_action(z, state, aoi, "median")


def test_the_tem_changes_the_output_and_the_ablation_ignores_aoi():
    torch.manual_seed(0)
    with_tem, without = TEMPolicy(use_tem=True), TEMPolicy(use_tem=False)
    image, state, aoi = inputs()
    for policy, should_change in ((with_tem, True), (without, False)):
        z = policy.encode(image)
        _, v1 = policy(z, state, aoi)
        _, v2 = policy(z, state, aoi + 0.05)
        assert (not torch.allclose(v1, v2)) == should_change
    first = with_tem.trunk[0].in_features
    assert first == 32 + 18 + 4 and without.trunk[0].in_features == 32 + 18


def test_state_features_give_goal_direction_clipped_distance_and_scaled_rest():
    rng = np.random.default_rng(0)
    state = rng.normal(size=(6, 17)).astype(np.float32) * 5
    state[0, :3] = [30.0, -40.0, 0.0]  # 50 m away: distance clipped to 1
    state[1, :3] = [0.0, 3.0, 4.0]  # 5 m: 0.5
    out = state_features(torch.from_numpy(state)).numpy()
    p = state[:, :3].astype(np.float64)
    d = np.linalg.norm(p, axis=1, keepdims=True)
    scales = np.array([1, 1, 1, 1, 4, 4, 4, 2, 2, 2, 1, 1, 1, 4], np.float64)
    expected = np.hstack([p / d, np.minimum(d / 10.0, 1.0), state[:, 3:] / scales])
    np.testing.assert_allclose(out, expected, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(out[:2, 3], [1.0, 0.5], rtol=1e-6)
    # At the goal itself the direction is zero, not NaN.
    assert np.isfinite(state_features(torch.zeros(1, 17)).numpy()).all()


def _yaw_matrix_t(q: np.ndarray) -> np.ndarray:
    """R_z(-yaw) R(q) for a unit quaternion (w, x, y, z), by rotation matrices."""
    r = rotation_matrix(q)
    yaw = np.arctan2(r[1, 0], r[0, 0])
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]]) @ r


def test_heading_frame_features_rotate_goal_and_velocity_by_the_tilt_only():
    rng = np.random.default_rng(2)
    state = rng.normal(size=(32, 17)) * 3
    q = rng.normal(size=(32, 4))
    state[:, 3:7] = q / np.linalg.norm(q, axis=1, keepdims=True)
    t = torch.from_numpy(state.astype(np.float32))
    rotations = [_yaw_matrix_t(s[3:7]) for s in state]
    p_heading = np.array([m @ s[:3] for m, s in zip(rotations, state, strict=True)])
    v_heading = np.array([m @ s[7:10] for m, s in zip(rotations, state, strict=True)])
    np.testing.assert_allclose(body_to_heading(t[:, 3:7], t[:, :3]), p_heading, atol=1e-4)
    # The heading-frame features are the body-frame ones of a state whose offset and velocity
    # were rotated: with no tilt and no yaw (identity attitude) the two frames agree.
    rotated = state.copy()
    rotated[:, :3], rotated[:, 7:10] = p_heading, v_heading
    rotated[:, 3:7] = [1.0, 0.0, 0.0, 0.0]
    heading = state_features(t, "heading").numpy()
    body_of_rotated = state_features(torch.from_numpy(rotated.astype(np.float32))).numpy()
    np.testing.assert_allclose(heading[:, :4], body_of_rotated[:, :4], atol=1e-4)
    np.testing.assert_allclose(heading[:, 8:11], body_of_rotated[:, 8:11], atol=1e-4)
    np.testing.assert_allclose(heading[:, 4:8], state[:, 3:7], atol=1e-6)  # q as it is
    level = state.copy()
    level[:, 3:7] = [1.0, 0.0, 0.0, 0.0]
    lt = torch.from_numpy(level.astype(np.float32))
    torch.testing.assert_close(state_features(lt, "heading"), state_features(lt, "body"))
    with pytest.raises(ValueError, match="frame must be one of"):
        state_features(t, "world")


def test_heading_offset_features_append_the_scaled_world_goal_offset():
    rng = np.random.default_rng(5)
    state = rng.normal(size=(64, 17)) * 6
    q = rng.normal(size=(64, 4))
    state[:, 3:7] = q / np.linalg.norm(q, axis=1, keepdims=True)
    t = torch.from_numpy(state.astype(np.float32))
    feats = state_features(t, "heading_offset").numpy()
    assert feats.shape == (64, feature_width("heading_offset")) == (64, 20)
    assert feature_width("heading") == feature_width("body") == 18
    # The first 18 are the heading frame's; the last two the world offset, scaled and clipped.
    np.testing.assert_allclose(feats[:, :18], state_features(t, "heading").numpy(), atol=1e-6)
    world = np.array([rotation_matrix(s[3:7]) @ s[:3] for s in state])
    expected = np.clip(world[:, :2] / np.array(WORLD_OFFSET_SCALES), -2.0, 2.0)
    np.testing.assert_allclose(feats[:, 18:], expected, atol=1e-4)
    assert (np.abs(expected) == 2.0).any() and (np.abs(expected) < 2.0).any()
    policy = TEMPolicy(feature_frame="heading_offset")
    dist, value = policy(torch.zeros(64, 32), t, torch.zeros(64))
    assert dist.concentration1.shape == (64, 3) and value.shape == (64,)


def test_old_policy_files_keep_body_frame_features(tmp_path):
    from asyncnav.checkpoint import save_checkpoint
    from asyncnav.models.io import load_policy, load_weights_into

    old = TEMPolicy(feature_frame="body")
    path = save_checkpoint(
        tmp_path / "old.pt",
        {"model": old.state_dict(), "use_tem": True, "hidden_dims": [256, 256]},
    )
    assert load_policy(path).feature_frame == "body"
    with pytest.raises(ValueError, match="feature_frame='body'"):
        load_weights_into(TEMPolicy(), path)


def test_a_policy_file_keeps_its_tem_frequency_and_old_files_have_the_papers(tmp_path):
    from asyncnav.models.io import load_policy, load_weights_into, save_policy

    torch.manual_seed(0)
    fast = TEMPolicy(hidden_dims=(32,), tem_frequency=10.0)
    loaded = load_policy(save_policy(fast, tmp_path / "fast.pt", trained_env_steps=1))
    assert loaded.tem_frequency == 10.0
    image, state, aoi = inputs()
    with torch.no_grad():
        z = fast.encode(image)
        np.testing.assert_array_equal(
            loaded.mode_action(z, state, aoi).numpy(), fast.mode_action(z, state, aoi).numpy()
        )
    assert load_policy("proposed").tem_frequency == 1.0  # its file names no frequency
    with pytest.raises(ValueError, match="tem_frequency=10.0"):
        load_weights_into(TEMPolicy(hidden_dims=(32,)), tmp_path / "fast.pt")


def test_a_policy_file_keeps_its_point_action_and_old_files_fly_the_mode(tmp_path):
    from asyncnav.checkpoint import load_checkpoint, save_checkpoint
    from asyncnav.errors import PolicyFileError
    from asyncnav.models.io import load_policy, save_policy

    policy = TEMPolicy(hidden_dims=(32,), default_point_action="mean")
    path = save_policy(policy, tmp_path / "mean.pt", trained_env_steps=1)
    assert load_policy(path).default_point_action == "mean"
    assert load_policy("proposed").default_point_action == "mode"  # its file names none
    state = load_checkpoint(path)
    state["point_action"] = "median"
    save_checkpoint(tmp_path / "bad.pt", state)
    with pytest.raises(PolicyFileError, match="point_action 'median'"):
        load_policy(tmp_path / "bad.pt")
    with pytest.raises(ValueError, match="default_point_action must be one of"):
        TEMPolicy(default_point_action="median")


def test_wrong_shapes_raise():
    policy = TEMPolicy()
    image, state, aoi = inputs()
    with pytest.raises(ValueError, match=r"image must be \(B, 1, 13, 60\)"):
        policy.encode(image[:, :, :12])
    with pytest.raises(ValueError, match=r"state must be \(B, 17\)"):
        policy(policy.encode(image), state[:, :16], aoi)


def test_importing_the_models_leaves_the_learning_code_unloaded():
    import subprocess
    import sys

    code = "import asyncnav.models, sys; print('asyncnav.learning' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_the_networks_elu_matches_torchs_in_value_and_gradient():
    from asyncnav.models.policy import ELU

    x = torch.linspace(-20.0, 20.0, 4001, dtype=torch.float32).requires_grad_()
    ours, theirs = ELU()(x), torch.nn.functional.elu(x)
    torch.testing.assert_close(ours, theirs, rtol=0, atol=1e-7)
    (g_ours,) = torch.autograd.grad(ours.sum(), x)
    (g_theirs,) = torch.autograd.grad(theirs.sum(), x)
    torch.testing.assert_close(g_ours, g_theirs, rtol=0, atol=1e-7)
    with torch.no_grad():
        torch.testing.assert_close(ELU()(x), theirs.detach(), rtol=0, atol=1e-7)
