"""An exported policy (:func:`asyncnav.deploy.export_onnx`) run by onnxruntime."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from asyncnav.deploy.export import read_metadata
from asyncnav.deploy.onnx_deps import require_onnx
from asyncnav.tem import TEM_FREQUENCY, check_frequency, temporal_encoding


class OnnxPolicy:
    """The two graphs of an export folder, each loaded into an onnxruntime InferenceSession
    (CPU, ``threads`` intra-op threads each) in :attr:`graphs`. Loading checks the metadata
    and each graph's checksum (:func:`~asyncnav.deploy.export.read_metadata`) and that each
    loaded graph takes the inputs the metadata names."""

    def __init__(self, folder: str | Path, *, threads: int = 1):
        require_onnx("OnnxPolicy")
        import onnxruntime as ort

        self.folder = Path(folder)
        self.metadata: dict[str, Any] = read_metadata(self.folder)
        options = ort.SessionOptions()
        options.intra_op_num_threads = int(threads)
        options.inter_op_num_threads = 1
        options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        self.graphs = {}
        for role, graph in self.metadata["graphs"].items():
            runner = ort.InferenceSession(
                str(self.folder / graph["file"]), options, providers=["CPUExecutionProvider"]
            )
            names = [i.name for i in runner.get_inputs()]
            if names != list(graph["inputs"]):
                raise ValueError(
                    f"{self.folder / graph['file']} takes inputs {names}, its metadata says "
                    f"{list(graph['inputs'])}"
                )
            self.graphs[role] = runner
        self.use_tem = bool(self.metadata["tem"]["used"])
        # Exports that name no frequency used the paper's code.
        self.tem_frequency = check_frequency(
            self.metadata["tem"].get("frequency_rad_s", TEM_FREQUENCY)
        )
        self.image_shape = tuple(self.metadata["graphs"]["perception"]["inputs"]["image"][1:])
        self.feature_dim = int(self.metadata["graphs"]["perception"]["outputs"]["z"][1])

    def encode(self, images: np.ndarray) -> np.ndarray:
        """Features z (B, F) float32 of pseudo-images (B, 1, n_phi, n_theta), m."""
        images = np.ascontiguousarray(images, dtype=np.float32)
        if images.shape[1:] != self.image_shape:
            raise ValueError(
                f"images must be (B, {', '.join(map(str, self.image_shape))}), got {images.shape}"
            )
        return self.graphs["perception"].run(None, {"image": images})[0]

    def control(
        self, z: np.ndarray, state: np.ndarray, aoi: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(action (B, 3) in [-1, 1], alpha (B, 3), beta (B, 3)) of features z (B, F), states
        (B, 17) in the env's layout and ages of information aoi (B,) in s."""
        feeds = {
            "z": np.ascontiguousarray(z, dtype=np.float32),
            "state": np.ascontiguousarray(state, dtype=np.float32),
        }
        if self.use_tem:
            feeds["tem"] = temporal_encoding(np.asarray(aoi).reshape(-1), self.tem_frequency)
        action, alpha, beta = self.graphs["control"].run(None, feeds)
        return action, alpha, beta

    def action(self, z: np.ndarray, state: np.ndarray, aoi: np.ndarray) -> np.ndarray:
        """The deterministic action (B, 3) in [-1, 1] (:meth:`control`'s first output)."""
        return self.control(z, state, aoi)[0]
