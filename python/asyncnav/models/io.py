"""Policy files: saving a TEMPolicy, loading one (a policy file, a training checkpoint or
"pretrained", the policy shipped with the package), their provenance and export from a
checkpoint."""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any

import torch

from asyncnav.checkpoint import load_checkpoint, save_checkpoint
from asyncnav.errors import CheckpointError
from asyncnav.models.policy import CNN_CHANNELS, TEMPolicy

PRETRAINED = "pretrained"


def _pretrained_path() -> Path:
    return Path(str(resources.files("asyncnav") / "data" / "pretrained_policy.pt"))


def save_policy(
    policy: TEMPolicy, out: str | Path, *, trained_env_steps: int, recipe: str = ""
) -> Path:
    """Write ``policy`` (weights and architecture) to a policy file ``load_policy`` reads."""
    hidden = [m.out_features for m in policy.trunk if isinstance(m, torch.nn.Linear)]
    return save_checkpoint(
        out,
        {
            "model": policy.state_dict(),
            "use_tem": policy.use_tem,
            "hidden_dims": hidden,
            "cnn_channels": list(policy.cnn.channels),
            "feature_frame": policy.feature_frame,
            "trained_env_steps": int(trained_env_steps),
            "recipe": recipe,
        },
    )


def export_policy(checkpoint: str | Path, out: str | Path) -> Path:
    """Write the model and its architecture from a training checkpoint to a small policy file."""
    state = load_checkpoint(checkpoint)
    cfg = state["config"]
    return save_checkpoint(
        out,
        {
            "model": state["model"],
            "use_tem": cfg["use_tem"],
            "hidden_dims": list(cfg["hidden_dims"]),
            "cnn_channels": list(cfg.get("cnn_channels", CNN_CHANNELS)),
            "feature_frame": cfg.get("feature_frame", "body"),
            "trained_env_steps": sum(state["stage_steps"]),
        },
    )


def _policy_path(source: str | Path) -> Path:
    """The file behind a policy source: a path, or the shipped file for "pretrained"."""
    if str(source) != PRETRAINED:
        return Path(source)
    path = _pretrained_path()
    if not path.is_file():
        raise FileNotFoundError(
            "this build of asyncnav ships no pretrained policy yet; train one with "
            "`asyncnav train` and pass its checkpoint path instead"
        )
    return path


def policy_provenance(source: str | Path = PRETRAINED) -> tuple[int, str]:
    """(env steps it was trained on, its recipe string; "" where none was recorded) of a
    policy file, a training checkpoint or "pretrained"."""
    state = load_checkpoint(_policy_path(source))
    if "config" in state:  # a training checkpoint
        return int(sum(state["stage_steps"])), ""
    return int(state.get("trained_env_steps", 0)), str(state.get("recipe", ""))


def load_policy(source: str | Path = PRETRAINED) -> TEMPolicy:
    """A TEMPolicy in eval mode from a policy file, a training checkpoint, or "pretrained"."""
    path = _policy_path(source)
    state: dict[str, Any] = load_checkpoint(path)
    if "config" in state:  # a training checkpoint
        arch = state["config"]
    elif "use_tem" in state:
        arch = state
    else:
        raise CheckpointError(f"{path} holds no policy")
    # A file that names no CNN widths or feature frame holds the default widths and
    # body-frame features.
    policy = TEMPolicy(
        use_tem=bool(arch["use_tem"]),
        hidden_dims=tuple(arch["hidden_dims"]),
        cnn_channels=tuple(arch.get("cnn_channels", CNN_CHANNELS)),
        feature_frame=arch.get("feature_frame", "body"),
    )
    policy.load_state_dict(state["model"])
    return policy.eval()


def load_weights_into(policy: TEMPolicy, source: str | Path) -> None:
    """Copy the weights of a policy file (or checkpoint, or "pretrained") into ``policy``;
    ValueError, naming what differs, unless both read their inputs the same way and have the
    same layers."""
    other = load_policy(source)
    for name in ("use_tem", "feature_frame"):
        if getattr(other, name) != getattr(policy, name):
            raise ValueError(
                f"init_policy {source} has {name}={getattr(other, name)!r}, the run "
                f"{getattr(policy, name)!r}"
            )
    try:
        policy.load_state_dict(other.state_dict())
    except RuntimeError as e:  # other layer widths
        raise ValueError(f"init_policy {source} does not fit this run's network: {e}") from e
