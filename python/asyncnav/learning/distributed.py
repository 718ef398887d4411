"""Data-parallel PPO across processes: ``torchrun --nproc-per-node K asyncnav train ...``.

Each rank flies its own envs (its own seeds) and computes gradients on its own rollout; the
gradients are averaged over ranks before every optimiser step, so every rank takes the same
step and the replicas stay equal. What the curriculum decides on (episode counts, the value
normaliser's moments, whether a minibatch is finite) is reduced the same way, so every rank
switches stage together. gloo carries the reductions on a CPU learner, nccl on a GPU.

This is DistributedDataParallel's contract written out for a learner whose loss calls the
model's CNN and trunk separately (``DistributedDataParallel`` hooks only ``forward``); one
flattened all-reduce per step, as DDP's bucketing does for a network this small.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist

#: Seed offset between ranks: rank r flies the worlds of seed + r * RANK_SEED_STRIDE.
RANK_SEED_STRIDE = 1_000_003


@dataclass(frozen=True)
class Ranks:
    """Where this process stands among the training processes (one process: rank 0 of 1)."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def main(self) -> bool:
        """This process writes checkpoints, logs and files."""
        return self.rank == 0

    @property
    def parallel(self) -> bool:
        return self.world_size > 1


def launched_ranks() -> Ranks:
    """The ranks torchrun (or any launcher setting RANK, WORLD_SIZE, LOCAL_RANK) gave this
    process; one process when none is set."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local = int(os.environ.get("LOCAL_RANK", str(rank)))
    if world < 1 or not 0 <= rank < world:
        raise ValueError(f"RANK {rank} / WORLD_SIZE {world} from the launcher are inconsistent")
    return Ranks(rank, world, local)


def init_ranks(device: torch.device) -> Ranks:
    """Join the launcher's process group (gloo for a CPU learner, nccl for CUDA) once; the
    ranks of this process."""
    ranks = launched_ranks()
    if device.type == "cuda":
        # nccl's collectives (and ``summed``'s tensors) go to the current device: this rank's.
        torch.cuda.set_device(device)
    if ranks.parallel and not dist.is_initialized():
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    return ranks


def active() -> bool:
    return dist.is_available() and dist.is_initialized() and dist.get_world_size() > 1


def average_gradients(parameters: list[torch.nn.Parameter]) -> None:
    """Replace every gradient by its mean over ranks (one flattened all-reduce); no-op in one
    process. A parameter without a gradient on this rank counts as a zero gradient."""
    if not active():
        return
    for p in parameters:
        if p.grad is None:
            p.grad = torch.zeros_like(p)
    flat = torch.cat([p.grad.reshape(-1) for p in parameters])
    dist.all_reduce(flat)
    flat /= dist.get_world_size()
    offset = 0
    for p in parameters:
        n = p.numel()
        p.grad.copy_(flat[offset : offset + n].view_as(p))
        offset += n


def all_true(flag: bool, device: torch.device) -> bool:
    """True on every rank when ``flag`` holds on every rank."""
    if not active():
        return flag
    t = torch.tensor([1 if flag else 0], device=device)
    dist.all_reduce(t, op=dist.ReduceOp.MIN)
    return bool(t.item())


def smallest(value: int, device: torch.device) -> int:
    """The smallest ``value`` over ranks."""
    if not active():
        return value
    t = torch.tensor([value], device=device)
    dist.all_reduce(t, op=dist.ReduceOp.MIN)
    return int(t.item())


def summed(values: list[float]) -> list[float]:
    """Element-wise sums of ``values`` over ranks (float64 on the CPU)."""
    if not active():
        return list(values)
    t = torch.tensor(values, dtype=torch.float64)
    if dist.get_backend() == "nccl":
        t = t.cuda(torch.cuda.current_device())
    dist.all_reduce(t)
    return t.cpu().tolist()


def same_everywhere(value: int) -> bool:
    """Whether every rank holds the same integer ``value`` (True in one process): the sums
    of the values and of their squares over ranks match n v and n v^2 only then."""
    if not active():
        return True
    n = dist.get_world_size()
    total, squares = summed([float(value), float(value) ** 2])
    return total == n * value and squares == n * float(value) ** 2


def global_moments(x: torch.Tensor) -> tuple[float, float, float]:
    """(count, mean, population variance) of the finite values of ``x`` over all ranks."""
    x = x.detach().double().reshape(-1).cpu()
    x = x[torch.isfinite(x)]
    n, s, ss = summed([float(x.numel()), float(x.sum()), float((x * x).sum())])
    if n == 0:
        return 0.0, 0.0, 0.0
    mean = s / n
    return n, mean, max(ss / n - mean * mean, 0.0)


def broadcast_parameters(module: torch.nn.Module) -> None:
    """Every rank starts from rank 0's weights."""
    if not active():
        return
    for tensor in module.state_dict().values():
        dist.broadcast(tensor, src=0)
