"""From a trained policy to a vehicle: ONNX export (:func:`export_onnx`), an onnxruntime
policy (:class:`OnnxPolicy`)."""

from asyncnav.deploy.export import METADATA_NAME, export_onnx, read_metadata
from asyncnav.deploy.onnx_policy import OnnxPolicy

__all__ = ["METADATA_NAME", "OnnxPolicy", "export_onnx", "read_metadata"]
