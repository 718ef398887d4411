"""Torch models of the paper's asynchronous policy (imported on demand: torch is heavy)."""

from asyncnav.models.policy import (
    BetaActionHead,
    PerceptionCNN,
    TEMPolicy,
    temporal_encoding_torch,
)

__all__ = ["BetaActionHead", "PerceptionCNN", "TEMPolicy", "temporal_encoding_torch"]
