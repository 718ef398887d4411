"""How far an export's graphs are from torch on observations of a flown forest."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

#: The largest difference of z and of the action (both O(1)) that passes as the same policy.
PARITY_TOLERANCE = 1e-5


def flown_observations(num_envs: int = 64, steps: int = 30, seed: int = 3) -> dict[str, np.ndarray]:
    """ForestNav observations of ``num_envs`` envs after ``steps`` random actions."""
    from asyncnav.envs.nav import ForestNavVectorEnv

    env = ForestNavVectorEnv(num_envs, seed=seed)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        obs, *_ = env.step(rng.uniform(-1, 1, (num_envs, 3)).astype(np.float32))
    return obs


def parity(source, folder: str | Path, batches=(1, 64)) -> dict[str, float]:
    """Max abs differences {"z_b1", "action_b1", "z_b64", ...} between the torch policy of
    ``source`` and the onnxruntime graphs in ``folder``; ValueError when one exceeds
    :data:`PARITY_TOLERANCE`."""
    from asyncnav.deploy.onnx_policy import OnnxPolicy
    from asyncnav.models.io import load_policy

    policy, onnx = load_policy(source), OnnxPolicy(folder)
    obs = flown_observations(max(batches))
    errors = {}
    for b in batches:
        image, state, aoi = obs["image"][:b], obs["state"][:b], obs["aoi"][:b, 0]
        with torch.no_grad():
            z = policy.encode(torch.from_numpy(image))
            action = policy.point_action(
                z, torch.from_numpy(state), torch.from_numpy(aoi), policy.default_point_action
            )
        errors[f"z_b{b}"] = float(np.abs(onnx.encode(image) - z.numpy()).max())
        errors[f"action_b{b}"] = float(
            np.abs(onnx.action(z.numpy(), state, aoi) - action.numpy()).max()
        )
    worst = max(errors, key=errors.get)
    if errors[worst] > PARITY_TOLERANCE:
        raise ValueError(
            f"the exported graphs differ from torch by {errors[worst]:.2e} ({worst}), more "
            f"than {PARITY_TOLERANCE:g}: {errors}"
        )
    return errors
