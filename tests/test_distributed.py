"""Data-parallel PPO over two CPU ranks (gloo): the averaged gradient and the updates against
one process, and a two-rank training run under torchrun."""

from __future__ import annotations

import os
import socket
import subprocess
import sys

import torch
import torch.multiprocessing as mp

from asyncnav.checkpoint import load_checkpoint
from asyncnav.learning import PPOConfig, PPOLearner, RolloutBatch
from asyncnav.learning.ppo import Minibatch
from asyncnav.models import TEMPolicy


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def make_batch(seed: int, m: int = 120, frames: int = 12) -> RolloutBatch:
    g = torch.Generator().manual_seed(seed)
    images = torch.rand(frames, 1, 13, 60, generator=g) * 20.0
    frame_index = torch.arange(m) * frames // m
    states = torch.randn(m, 17, generator=g)
    states[:, 3:7] = torch.nn.functional.normalize(states[:, 3:7], dim=1)
    aoi = torch.rand(m, generator=g) * 0.1
    actions = torch.rand(m, 3, generator=g) * 1.8 - 0.9
    log_probs = -torch.rand(m, generator=g)
    advantages = torch.randn(m, generator=g)
    returns = torch.randn(m, generator=g)
    return RolloutBatch(images, frame_index, states, aoi, actions, log_probs, advantages, returns)


def make_policy() -> TEMPolicy:
    torch.manual_seed(0)
    return TEMPolicy(hidden_dims=(32, 32))


def join(rank: int, port: int) -> None:
    os.environ.update(
        MASTER_ADDR="127.0.0.1",
        MASTER_PORT=str(port),
        RANK=str(rank),
        WORLD_SIZE="2",
        LOCAL_RANK=str(rank),
    )
    torch.set_num_threads(1)
    from asyncnav.learning import distributed

    distributed.init_ranks(torch.device("cpu"))


def leave() -> None:
    # Both ranks reach the barrier, so both results are written; then the rank exits at once.
    # Tearing gloo down (or letting its destructors run at exit) while the other rank's
    # threads still talk to it aborted a rank now and then on a loaded machine.
    torch.distributed.barrier()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


def averaged_gradient_worker(rank: int, port: int, out: str) -> None:
    from asyncnav.learning import distributed

    join(rank, port)
    policy = make_policy()
    learner = PPOLearner(policy)
    batch = make_batch(seed=rank)  # each rank its own data
    learner.losses(batch, Minibatch.whole(batch.frame_index))["loss"].backward()
    distributed.average_gradients(list(policy.parameters()))
    if rank == 0:
        torch.save([p.grad for p in policy.parameters()], out)
    leave()


def update_worker(rank: int, port: int, pattern: str) -> None:
    join(rank, port)
    policy = make_policy()
    learner = PPOLearner(policy, PPOConfig(epochs=2, minibatches=3))
    stats = learner.update(make_batch(seed=7), generator=torch.Generator().manual_seed(1))
    out = pattern.format(rank)
    torch.save({"params": [p.detach() for p in policy.parameters()], "stats": stats}, out)
    leave()


def rank_returns(rank: int) -> torch.Tensor:
    """Each rank's own returns: other sizes, means and spreads."""
    g = torch.Generator().manual_seed(100 + rank)
    return torch.randn(50 + 70 * rank, generator=g) * (1 + 2 * rank) + 3 * rank


def reductions_worker(rank: int, port: int, pattern: str) -> None:
    from asyncnav.learning import distributed
    from asyncnav.learning.ppo import RunningMeanStd

    join(rank, port)
    normalizer = RunningMeanStd(epsilon=0.0)
    normalizer.update(rank_returns(rank))
    checks = {
        "moments": (normalizer.count, normalizer.mean, normalizer.var),
        "same": distributed.same_everywhere(7),
        "differ": distributed.same_everywhere(7 + rank),
    }
    torch.save(checks, pattern.format(rank))
    leave()


def test_two_ranks_merge_their_returns_moments_and_see_whether_a_count_agrees(tmp_path):
    """The value normaliser of two ranks on their own returns holds the moments of both
    batches together (one process on the concatenation), on both ranks; and a count is the
    same everywhere only where it is."""
    mp.spawn(reductions_worker, args=(free_port(), str(tmp_path / "rank{}.pt")), nprocs=2)
    ranks = [torch.load(tmp_path / f"rank{k}.pt") for k in (0, 1)]
    both = torch.cat([rank_returns(0), rank_returns(1)]).double()
    for rank in ranks:
        count, mean, var = rank["moments"]
        assert count == len(both)
        assert abs(mean - both.mean().item()) < 1e-9
        assert abs(var - both.var(unbiased=False).item()) < 1e-9
        assert rank["same"] is True and rank["differ"] is False


def test_two_ranks_average_their_gradients_to_the_one_process_gradient_of_both_batches(tmp_path):
    out = tmp_path / "grads.pt"
    mp.spawn(averaged_gradient_worker, args=(free_port(), str(out)), nprocs=2)
    averaged = torch.load(out)
    policy = make_policy()
    learner = PPOLearner(policy)
    losses = [
        learner.losses(b, Minibatch.whole(b.frame_index))["loss"] for b in map(make_batch, (0, 1))
    ]
    (0.5 * (losses[0] + losses[1])).backward()
    for got, p in zip(averaged, policy.parameters(), strict=True):
        torch.testing.assert_close(got, p.grad, rtol=1e-5, atol=1e-7)


def test_two_ranks_on_the_same_data_make_one_process_updates_and_stay_equal(tmp_path):
    """Each rank's update averages equal gradients, so both take exactly the steps one
    process takes on that batch (the merge of the value normaliser on different returns is
    tested above)."""
    port = free_port()
    mp.spawn(update_worker, args=(port, str(tmp_path / "rank{}.pt")), nprocs=2)
    ranks = [torch.load(tmp_path / f"rank{k}.pt") for k in (0, 1)]
    policy = make_policy()
    learner = PPOLearner(policy, PPOConfig(epochs=2, minibatches=3))
    stats = learner.update(make_batch(seed=7), generator=torch.Generator().manual_seed(1))
    for rank in ranks:
        assert rank["stats"]["steps"] == stats["steps"] == 6
        for got, p in zip(rank["params"], policy.parameters(), strict=True):
            torch.testing.assert_close(got, p.detach(), rtol=1e-5, atol=1e-6)
    for a, b in zip(ranks[0]["params"], ranks[1]["params"], strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)


def test_torchrun_trains_on_two_ranks_that_stay_equal_and_count_both(tmp_path):
    config = tmp_path / "cfg.json"
    config.write_text(
        '{"num_envs": 4, "rollout_steps": 16, "hidden_dims": [32], "checkpoint_every": 1,'
        ' "stages": [{"timing": "ideal", "env_steps": 128}, {"timing": "async",'
        ' "env_steps": 128}]}'
    )
    out = tmp_path / "run"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    # torch.distributed.run is the torchrun launcher, run by this interpreter.
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc-per-node", "2"]
    cmd += ["--master-port", str(free_port())]
    cmd += ["-m", "asyncnav", "train", "--config", str(config), "--out", str(out)]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    main, other = (
        load_checkpoint(out / "checkpoint.pt"),
        load_checkpoint(out / "checkpoint.rank1.pt"),
    )
    # 4 envs x 16 steps x 2 ranks = 128 env steps an update: one update per stage.
    assert main["updates"] == other["updates"] == 2
    assert main["stage_steps"] == [128, 128] and main["world_size"] == 2
    for k, v in main["model"].items():
        torch.testing.assert_close(other["model"][k], v, rtol=0, atol=0)
    assert not torch.equal(main["torch_rng"], other["torch_rng"])  # each rank its own samples
