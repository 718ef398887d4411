"""Atomic, integrity-checked training checkpoints that load with ``weights_only=True``.

File layout: ``torch.save({"format", "sha256", "payload"})`` where ``payload`` is the uint8
tensor of ``torch.save(state)`` and ``sha256`` its digest. Loading checks the digest before it
unpickles the payload (and both loads use ``weights_only=True``, so no code runs), so a
modified or truncated file is refused with :class:`CheckpointError` instead of resuming from
wrong weights. Writing goes to a temporary file that is fsynced and renamed over the target:
an interrupted save leaves the previous checkpoint intact.
"""

from __future__ import annotations

import hashlib
import io
from pathlib import Path
from typing import Any

import torch

from asyncnav.errors import CheckpointError
from asyncnav.files import write_atomically

FORMAT = "asyncnav-checkpoint-v1"


def save_checkpoint(path: str | Path, state: dict[str, Any]) -> Path:
    """Write ``state`` (tensors, dicts, lists, numbers, strings) to ``path`` atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    torch.save(state, buffer)
    payload = buffer.getvalue()
    wrapper = {
        "format": FORMAT,
        "sha256": hashlib.sha256(payload).hexdigest(),
        "payload": torch.frombuffer(bytearray(payload), dtype=torch.uint8),
    }
    write_atomically(path, lambda f: torch.save(wrapper, f), durable=True)
    return path


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Read a checkpoint written by :func:`save_checkpoint`; CheckpointError if it is not one,
    is corrupt, or was modified."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        wrapper = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # torch raises many types for a bad file
        # torch's own message advises weights_only=False, which would run code from the file:
        # name only the kind of failure (the cause stays chained).
        raise CheckpointError(
            f"{path} is not a readable asyncnav checkpoint (torch could not unpickle it: "
            f"{type(e).__name__}); is it a file asyncnav wrote, and complete?"
        ) from e
    if not isinstance(wrapper, dict) or wrapper.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not an {FORMAT} file")
    payload = wrapper.get("payload")
    if not isinstance(payload, torch.Tensor) or payload.dtype != torch.uint8:
        raise CheckpointError(f"{path} has no payload")
    data = payload.numpy().tobytes()
    if hashlib.sha256(data).hexdigest() != wrapper.get("sha256"):
        raise CheckpointError(f"{path} failed its integrity check: corrupt or tampered with")
    return torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
