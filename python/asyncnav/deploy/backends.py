"""The two networks of a policy behind one small interface, for the flight runtime: torch
(a policy file, checkpoint or shipped name) or onnxruntime (an ``asyncnav export`` folder)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch

from asyncnav.models.policy import TEMPolicy


class PolicyBackend(Protocol):
    """What the runtime calls: ``encode`` once per LiDAR frame, ``action`` every tick."""

    #: Where the policy was trained to have its LiDAR: the ``lidar_offset`` (m, body frame)
    #: of its training sensor.
    lidar_offset: tuple[float, float, float]

    def encode(self, image: np.ndarray) -> np.ndarray:
        """Feature z (B, F) float32 of pseudo-images (B, 1, n_phi, n_theta) in m."""

    def action(self, z: np.ndarray, state: np.ndarray, aoi: np.ndarray) -> np.ndarray:
        """Deterministic actions (B, 3) in [-1, 1] of z (B, F), states (B, 17), AoI (B,) s."""


def _offset_of(flight_record: dict[str, Any] | None) -> tuple[float, float, float]:
    sensor = (flight_record or {}).get("sensor") or {}
    offset = sensor.get("lidar_offset") or (0.0, 0.0, 0.0)
    return tuple(float(v) for v in offset)  # type: ignore[return-value]


class TorchBackend:
    """A :class:`TEMPolicy` run by torch under ``inference_mode``."""

    def __init__(self, policy: TEMPolicy, flight_record: dict[str, Any] | None = None):
        self.policy = policy.eval()
        self.lidar_offset = _offset_of(flight_record)

    @torch.inference_mode()
    def encode(self, image: np.ndarray) -> np.ndarray:
        return self.policy.encode(torch.from_numpy(np.asarray(image, np.float32))).numpy()

    def action(self, z: np.ndarray, state: np.ndarray, aoi: np.ndarray) -> np.ndarray:
        return self.policy.point_action(
            torch.from_numpy(np.asarray(z, np.float32)),
            torch.from_numpy(np.asarray(state, np.float32)),
            torch.from_numpy(np.asarray(aoi, np.float32).reshape(-1)),
            self.policy.default_point_action,
        ).numpy()


class OnnxBackend:
    """An export folder's graphs in onnxruntime (:class:`~asyncnav.deploy.OnnxPolicy`)."""

    def __init__(self, folder: str | Path, *, threads: int = 1):
        from asyncnav.deploy.onnx_policy import OnnxPolicy

        self.onnx = OnnxPolicy(folder, threads=threads)
        self.lidar_offset = _offset_of(self.onnx.metadata.get("flown_with"))

    def encode(self, image: np.ndarray) -> np.ndarray:
        return self.onnx.encode(image)

    def action(self, z: np.ndarray, state: np.ndarray, aoi: np.ndarray) -> np.ndarray:
        return self.onnx.action(z, state, aoi)


def open_backend(source: str | Path | TEMPolicy, *, threads: int = 1) -> PolicyBackend:
    """The backend of ``source``: a TEMPolicy, an export folder (holding ``policy.json``:
    onnxruntime), or a policy file, training checkpoint or shipped name (torch)."""
    if isinstance(source, TEMPolicy):
        return TorchBackend(source)
    from asyncnav.deploy.export import METADATA_NAME

    if Path(source).is_dir() and (Path(source) / METADATA_NAME).exists():
        return OnnxBackend(source, threads=threads)
    from asyncnav.models.io import load_policy, policy_flight_record

    return TorchBackend(load_policy(source), policy_flight_record(source))
