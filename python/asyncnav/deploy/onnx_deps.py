"""The optional ONNX packages of the ``deploy`` extra, with an install hint when missing."""

from __future__ import annotations

import importlib.util


def require_onnx(who: str) -> None:
    """ImportError naming the install command unless onnx, onnxscript (torch's exporter) and
    onnxruntime are importable; ``who`` is what needs them."""
    missing = [
        m for m in ("onnx", "onnxscript", "onnxruntime") if importlib.util.find_spec(m) is None
    ]
    if missing:
        raise ImportError(
            f"{who} needs {', '.join(missing)}; install them with: pip install 'asyncnav[deploy]'"
        )
