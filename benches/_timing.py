"""Shared timing helpers for the benchmark scripts: medians of many repeats."""

from __future__ import annotations

import os
import platform
import statistics
import subprocess
import time
from collections.abc import Callable


def median_seconds(fn: Callable[[], object], *, repeats: int = 31, min_time: float = 0.02) -> float:
    """Median wall time of one call of ``fn``, each repeat running it enough times to last
    ``min_time`` seconds (so that timer resolution does not matter)."""
    fn()  # warm-up: caches, lazy initialisation, thread pools
    calls = 1
    while True:
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        if time.perf_counter() - t0 >= min_time:
            break
        calls *= 2
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        samples.append((time.perf_counter() - t0) / calls)
    return statistics.median(samples)


def machine() -> str:
    """CPU model, core count and the SIMD flags that matter to our kernels."""
    model = platform.processor() or "unknown CPU"
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        for line in out.splitlines():
            if line.startswith("Model name:"):
                model = line.split(":", 1)[1].strip()
        flags = next(line for line in out.splitlines() if line.startswith("Flags:"))
        simd = [f for f in ("avx2", "fma", "avx512f") if f" {f} " in f" {flags} "]
    except (OSError, subprocess.CalledProcessError, StopIteration):
        simd = []
    return f"{model}, {os.cpu_count()} cores, {'+'.join(simd) or 'no AVX'}"
