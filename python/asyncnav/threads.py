"""Thread counts set on purpose: torch's and the Rust simulator's.

torch defaults to one thread per core and spins its workers while it waits. With small batches
of CNN inference beside a simulator that also wants the cores, and on a machine where another
process is busy, that turns a 20 s evaluation into minutes. Every command that flies a policy
sets both counts through :func:`thread_counts`.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity where the OS tells, else the count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


@contextmanager
def thread_counts(torch_threads: int = 1, sim_threads: int | None = None) -> Iterator[None]:
    """Run the block with ``torch_threads`` torch intra-op threads and ``sim_threads`` Rust
    simulator threads (default: :func:`available_cores`); the caller's counts come back after
    it, also when it raises. One torch thread is fastest for the batch sizes a pilot runs (a
    few to a few hundred pseudo-images per control step): the simulator takes the cores."""
    import torch

    import asyncnav

    if torch_threads < 1:
        raise ValueError(f"torch_threads must be >= 1, got {torch_threads}")
    sim = available_cores() if sim_threads is None else sim_threads
    if sim < 1:
        raise ValueError(f"sim_threads must be >= 1, got {sim}")
    torch_before, sim_before = torch.get_num_threads(), asyncnav.get_num_threads()
    torch.set_num_threads(torch_threads)
    asyncnav.set_num_threads(sim)
    try:
        yield
    finally:
        torch.set_num_threads(torch_before)
        asyncnav.set_num_threads(sim_before)
