"""The deployment commands of the ``asyncnav`` command line: ``export``."""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable


def add_export(command: Callable[..., argparse.ArgumentParser]) -> None:
    """Add ``asyncnav export`` through ``command(name, help)`` (the main parser's maker)."""
    p = command(
        "export",
        "write a policy's perception and control networks as ONNX, with their metadata",
    )
    p.add_argument(
        "--policy",
        default="pretrained",
        help="a shipped policy's name, a policy file or a training checkpoint",
    )
    p.add_argument(
        "--out",
        required=True,
        help="folder for perception.onnx, control.onnx, "
        "policy.json (files of an earlier export there are replaced)",
    )
    p.add_argument("--opset", type=int, help="ONNX opset (default: the exporter's current one)")
    p.add_argument(
        "--no-check",
        action="store_true",
        help="skip the parity check of the graphs against torch on a flown forest",
    )


def export(args: argparse.Namespace) -> int:
    from asyncnav.deploy.export import export_onnx
    from asyncnav.deploy.parity import parity

    metadata = export_onnx(args.policy, args.out, opset=args.opset)
    print(f"wrote {metadata.parent}: perception.onnx, control.onnx, {metadata.name}")
    if not args.no_check:
        errors = parity(args.policy, metadata.parent)
        print("max abs difference to torch, onnxruntime:", json.dumps(errors))
    return 0


#: The handlers of the commands above, by name.
COMMANDS = {"export": export}
