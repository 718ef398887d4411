"""PPO pieces: GAE against a brute-force reference, the loss falls, bad batches are skipped."""

import pytest
import torch

from asyncnav.learning import PPOConfig, PPOLearner, RolloutBatch, RunningMeanStd, compute_gae
from asyncnav.learning.ppo import Minibatch, frame_minibatches
from asyncnav.models import TEMPolicy
from asyncnav.models.policy import BetaActionHead


def brute_force_gae(r, v, nv, term, end, gamma, lam):
    """A_t = sum_k (gamma lam)^k delta_{t+k}, summed until the episode ends (per env)."""
    steps, envs = r.shape
    adv = torch.zeros_like(r)
    for n in range(envs):
        for t in range(steps):
            total, weight = 0.0, 1.0
            for k in range(t, steps):
                delta = r[k, n] + gamma * (1 - term[k, n]) * nv[k, n] - v[k, n]
                total += weight * delta
                if end[k, n]:
                    break
                weight *= gamma * lam
            adv[t, n] = total
    return adv


def test_gae_equals_the_brute_force_sum():
    g = torch.Generator().manual_seed(1)
    r, v, nv = (torch.randn(12, 3, generator=g, dtype=torch.float64) for _ in range(3))
    term = (torch.rand(12, 3, generator=g) < 0.15).double()
    trunc = (torch.rand(12, 3, generator=g) < 0.1).double()
    end = torch.clamp(term + trunc, max=1)
    adv, ret = compute_gae(r, v, nv, term, end, 0.99, 0.95)
    torch.testing.assert_close(adv, brute_force_gae(r, v, nv, term, end, 0.99, 0.95))
    torch.testing.assert_close(ret, adv + v)


def test_running_mean_std_matches_numpy_on_the_concatenation():
    rms = RunningMeanStd(epsilon=0.0)
    chunks = [torch.randn(n) * 3 + 2 for n in (5, 50, 500)]
    for c in chunks:
        rms.update(c)
    allx = torch.cat(chunks).double()
    assert rms.mean == pytest.approx(allx.mean().item(), rel=1e-9)
    assert rms.var == pytest.approx(allx.var(unbiased=False).item(), rel=1e-9)


def fixed_batch(policy, m=512, frames=64, seed=0):
    g = torch.Generator().manual_seed(seed)
    images = torch.rand(frames, 1, 13, 60, generator=g) * 10
    frame_index = torch.randint(0, frames, (m,), generator=g)
    states = torch.randn(m, 17, generator=g)
    aoi = torch.rand(m, generator=g) * 0.13
    with torch.no_grad():
        z = policy.encode(images)[frame_index]
        action, log_prob, _ = policy.act(z, states, aoi)
    # A reward that prefers the first action component near +0.5: a learnable advantage.
    advantages = -(action[:, 0] - 0.5).abs() + 0.3 * torch.randn(m, generator=g)
    returns = advantages + torch.randn(m, generator=g)
    return RolloutBatch(images, frame_index, states, aoi, action, log_prob, advantages, returns)


def test_ppo_loss_falls_on_a_fixed_batch():
    torch.manual_seed(0)
    policy = TEMPolicy(hidden_dims=(64, 64))
    learner = PPOLearner(policy, PPOConfig(epochs=1, minibatches=1, learning_rate=1e-3))
    batch = fixed_batch(policy)
    whole = Minibatch.whole(batch.frame_index)
    learner.value_normalizer.update(batch.returns)
    with torch.no_grad():
        before = learner.losses(batch, whole)["loss"].item()
    for _ in range(30):
        stats = learner.update(batch)
        assert stats["skipped"] == 0
    with torch.no_grad():
        after = learner.losses(batch, whole)["loss"].item()
    assert after < before - 0.05, (before, after)


def test_ppo_moves_the_policy_towards_the_actions_its_advantages_favour():
    """The batch's advantages favour a first action component near +0.5: PPO brings the
    policy's mean action there, and the same batch with the advantages negated takes it away
    (a sign error in the surrogate, the ratio or the log-probability would swap the two)."""

    def distance_after(sign: float) -> tuple[float, float]:
        torch.manual_seed(0)
        policy = TEMPolicy(hidden_dims=(64, 64))
        batch = fixed_batch(policy)
        batch.advantages = sign * batch.advantages
        learner = PPOLearner(policy, PPOConfig(epochs=1, minibatches=1, learning_rate=1e-3))

        def distance() -> float:
            z = policy.encode(batch.images)[batch.frame_index]
            mean = policy.point_action(z, batch.states, batch.aoi, "mean")
            return float((mean[:, 0] - 0.5).abs().mean())

        before = distance()
        for _ in range(30):
            learner.update(batch)
        return before, distance()

    before, towards = distance_after(1.0)
    _, away = distance_after(-1.0)
    assert towards < before - 0.02 and away > before + 0.02, (before, towards, away)


def test_non_finite_minibatches_are_skipped_and_change_nothing():
    torch.manual_seed(0)
    policy = TEMPolicy(hidden_dims=(32,))
    learner = PPOLearner(policy, PPOConfig(epochs=1, minibatches=4))
    batch = fixed_batch(policy, m=64, frames=8)
    batch.advantages[:] = float("nan")
    params = [p.detach().clone() for p in policy.parameters()]
    stats = learner.update(batch)
    assert stats["steps"] == 0 and stats["skipped"] == 4
    for p, q in zip(params, policy.parameters(), strict=True):
        torch.testing.assert_close(p, q)


def test_cnn_runs_once_per_frame_in_the_update():
    policy = TEMPolicy(hidden_dims=(32,))
    learner = PPOLearner(policy, PPOConfig(epochs=1, minibatches=1))
    batch = fixed_batch(policy, m=300, frames=10)
    seen = []
    handle = policy.cnn.register_forward_hook(lambda m, i, o: seen.append(i[0].shape[0]))
    learner.update(batch)
    handle.remove()
    assert seen == [10]  # 300 control steps, 10 frames: the CNN saw 10 images


def test_cnn_runs_once_per_frame_per_epoch_over_several_minibatches():
    policy = TEMPolicy(hidden_dims=(32,))
    learner = PPOLearner(policy, PPOConfig(epochs=2, minibatches=4))
    batch = fixed_batch(policy, m=300, frames=40)
    seen = []
    handle = policy.cnn.register_forward_hook(lambda m, i, o: seen.append(i[0].shape[0]))
    learner.update(batch)
    handle.remove()
    assert len(seen) == 8 and sum(seen) == 80  # each of the 40 frames once per epoch


def test_frame_minibatches_cover_every_sample_once_with_its_own_frame():
    g = torch.Generator().manual_seed(3)
    frame_index = torch.randint(5, 60, (500,), generator=g)  # frames 5..59, unevenly shared
    minibatches = frame_minibatches(frame_index, 7, g)
    assert len(minibatches) == 7
    samples = torch.cat([mb.samples for mb in minibatches])
    assert sorted(samples.tolist()) == list(range(500))
    frames = torch.cat([mb.frames for mb in minibatches])
    assert sorted(frames.tolist()) == sorted(set(frame_index.tolist()))
    for mb in minibatches:  # each sample's local index names the frame it saw
        torch.testing.assert_close(mb.frames[mb.frame_of_sample], frame_index[mb.samples])
    assert len(frame_minibatches(torch.zeros(9, dtype=torch.long), 4, g)) == 1  # one frame


def test_config_is_validated():
    with pytest.raises(ValueError, match="clip"):
        PPOConfig(clip=0.0)
    with pytest.raises(ValueError, match="epochs, minibatches"):
        PPOConfig(epochs=0, minibatches=0)
    assert PPOConfig().clip == 0.1


def test_log_prob_in_batch_is_consistent_with_act():
    policy = TEMPolicy(hidden_dims=(32,))
    batch = fixed_batch(policy, m=50, frames=5)
    z = policy.encode(batch.images)[batch.frame_index]
    dist, _ = policy(z, batch.states, batch.aoi)
    torch.testing.assert_close(BetaActionHead.log_prob(dist, batch.actions), batch.log_probs)


def test_the_anchor_kl_is_zero_at_the_anchor_and_pulls_the_policy_back_to_it():
    torch.manual_seed(0)
    policy = TEMPolicy(hidden_dims=(32,))
    anchor = TEMPolicy(hidden_dims=(32,))
    anchor.load_state_dict(policy.state_dict())
    batch = fixed_batch(policy, m=64, frames=8)
    whole = Minibatch.whole(batch.frame_index)
    learner = PPOLearner(policy, PPOConfig(anchor_kl=1.0), anchor=anchor)
    assert learner.losses(batch, whole)["anchor_kl"].item() == pytest.approx(0.0, abs=1e-6)
    with torch.no_grad():
        policy.actor.linear.bias.add_(0.5)  # move the policy's Betas away from the anchor's
    away = learner.losses(batch, whole)
    z = anchor.encode(batch.images)[batch.frame_index]
    reference = torch.distributions.kl_divergence(
        anchor(z, batch.states, batch.aoi)[0],
        policy(policy.encode(batch.images)[batch.frame_index], batch.states, batch.aoi)[0],
    )
    assert away["anchor_kl"].item() == pytest.approx(reference.sum(-1).mean().item(), rel=1e-5)
    assert away["anchor_kl"].item() > 1e-3
    with pytest.raises(ValueError, match="needs an anchor"):
        PPOLearner(policy, PPOConfig(anchor_kl=1.0))


def test_the_update_leaves_subnormal_arithmetic_as_it_found_it():
    tiny = torch.tensor([1e-39], dtype=torch.float32)  # a float32 subnormal
    policy = TEMPolicy(hidden_dims=(16,))
    PPOLearner(policy, PPOConfig(epochs=1, minibatches=1)).update(fixed_batch(policy, 32, 4))
    assert (tiny * 1.0).item() != 0.0


def test_the_approx_kl_is_zero_on_the_rollout_policy_and_matches_the_ratios():
    torch.manual_seed(0)
    policy = TEMPolicy(hidden_dims=(32,))
    batch = fixed_batch(policy, m=128, frames=8)
    whole = Minibatch.whole(batch.frame_index)
    learner = PPOLearner(policy, PPOConfig())
    assert learner.losses(batch, whole)["approx_kl"].item() == pytest.approx(0.0, abs=1e-6)
    with torch.no_grad():
        policy.actor.linear.bias.add_(0.3)
        z = policy.encode(batch.images)[batch.frame_index]
        dist, _ = policy(z, batch.states, batch.aoi)
        log_ratio = BetaActionHead.log_prob(dist, batch.actions) - batch.log_probs
    expected = (log_ratio.exp() - 1 - log_ratio).mean().item()
    assert learner.losses(batch, whole)["approx_kl"].item() == pytest.approx(expected, rel=1e-5)
    assert expected > 1e-3


def test_a_target_kl_stops_the_update_at_the_first_minibatch_past_it():
    torch.manual_seed(0)
    config = dict(epochs=8, minibatches=4, learning_rate=3e-3)
    free = PPOLearner(TEMPolicy(hidden_dims=(32,)), PPOConfig(**config))
    policy = TEMPolicy(hidden_dims=(32,))
    policy.load_state_dict(free.policy.state_dict())
    held = PPOLearner(policy, PPOConfig(**config, target_kl=0.01))
    batch = fixed_batch(free.policy, m=512, frames=64)
    kls = []  # the KL each of the free learner's minibatches saw before its step
    losses = free.losses
    free.losses = lambda b, mb: kls.append(out := losses(b, mb)) or out
    ran = free.update(batch, generator=torch.Generator().manual_seed(1))
    first_past = next(i for i, out in enumerate(kls) if out["approx_kl"] > 0.01)
    stopped = held.update(batch, generator=torch.Generator().manual_seed(1))
    assert ran["steps"] == 32 and ran["stopped_early"] == 0.0
    assert 0 < first_past < 32
    assert stopped["steps"] == first_past and stopped["stopped_early"] == 1.0
    critic = PPOLearner(TEMPolicy(hidden_dims=(32,)), PPOConfig(**config, target_kl=1e-9))
    assert critic.update(batch, critic_only=True)["steps"] == 32  # the critic never stops
    with pytest.raises(ValueError, match="target_kl"):
        PPOConfig(target_kl=0.0)
