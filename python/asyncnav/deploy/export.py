"""ONNX export of a TEMPolicy: the perception network and the control network as two graphs,
with a metadata file that says how to feed them and checks that they are the ones exported.

The two graphs are the two rates of the asynchronous policy: ``perception.onnx`` (pseudo-image
(B, 1, n_phi, n_theta) of ranges in m -> feature z (B, 32)) runs once per LiDAR frame and
``control.onnx`` (z, the env's 17-d state and the TEM code (B, 4) of the feature's age ->
the point action (B, 3) in [-1, 1], the Beta's mode or mean as the policy file records it, and
the Beta's alpha and beta (B, 3)) runs at
the control rate. The TEM code is an input, not the AoI, so the graph holds no rounding: the
runtime computes it with :func:`asyncnav.temporal_encoding` (a no-TEM policy's control graph
has no ``tem`` input). ``policy.json`` (:data:`METADATA_NAME`) is written last, so a folder
whose export was interrupted has no metadata and does not load.
"""

from __future__ import annotations

import hashlib
import json
import logging
import warnings
from pathlib import Path
from typing import Any

import torch
from torch import nn

from asyncnav.files import write_atomically, write_text_atomically
from asyncnav.models.io import load_policy, policy_file, policy_flight_record, policy_provenance
from asyncnav.models.policy import BetaActionHead, TEMPolicy, state_features
from asyncnav.spec import ACTION_SCALE, DEFAULT_GRID, NAV_DEFAULTS, STATE, STATE_DIM
from asyncnav.tem import AOI_RESOLUTION_S, TEM_DIM

#: The metadata file's name in an export folder, and its format tag.
METADATA_NAME = "policy.json"
METADATA_FORMAT = "asyncnav-onnx-v1"
#: The graph files of an export folder, by role.
GRAPH_FILES = {"perception": "perception.onnx", "control": "control.onnx"}
#: The largest batch the exported graphs are declared for.
MAX_BATCH = 4096


class ControlGraph(nn.Module):
    """The control half of a TEMPolicy that uses the TEM, with the TEM code as an input:
    (z (B, F), state (B, 17), tem (B, 4)) -> (action (B, 3) in [-1, 1], the Beta's
    ``policy.default_point_action`` (mode or mean) mapped to the action box; alpha (B, 3);
    beta (B, 3)). The same numbers as ``TEMPolicy.point_action`` and
    ``TEMPolicy.actor.concentrations``."""

    def __init__(self, policy: TEMPolicy):
        super().__init__()
        self.policy = policy

    def outputs(self, parts: list[torch.Tensor]):
        hidden = self.policy.trunk(torch.cat(parts, -1))
        alpha, beta = self.policy.actor.concentrations(hidden)
        statistic = getattr(BetaActionHead, self.policy.default_point_action)
        return BetaActionHead.to_action(statistic(alpha, beta)), alpha, beta

    def forward(self, z: torch.Tensor, state: torch.Tensor, tem: torch.Tensor):
        return self.outputs([z, state_features(state, self.policy.feature_frame), tem])


class ControlGraphNoTEM(ControlGraph):
    """:class:`ControlGraph` of a policy without the TEM (the paper's ablation): no ``tem``."""

    def forward(self, z: torch.Tensor, state: torch.Tensor):
        return self.outputs([z, state_features(state, self.policy.feature_frame)])


def sha256_of(path: Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _export_graph(
    module: nn.Module,
    args: tuple[torch.Tensor, ...],
    names: tuple[list[str], list[str]],
    path: Path,
    opset: int | None,
) -> None:
    """torch.export -> ONNX (dynamic batch on every input) into ``path``, whole or not at all."""
    from asyncnav.deploy.onnx_deps import require_onnx

    require_onnx("asyncnav export")
    batch = torch.export.Dim("batch", min=1, max=MAX_BATCH)
    inputs, outputs = names
    # The exporter's notes on its own internals (torchvision's operators it skips, ...).
    registration = logging.getLogger("torch.onnx._internal.exporter._registration")
    level = registration.level
    registration.setLevel(logging.ERROR)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            program = torch.onnx.export(
                module,
                args,
                input_names=inputs,
                output_names=outputs,
                dynamic_shapes=tuple({0: batch} for _ in args),
                opset_version=opset,
                dynamo=True,
                verbose=False,
            )
        finally:
            registration.setLevel(level)
    write_atomically(path, lambda f: f.write(program.model_proto.SerializeToString()))


def _grid_record() -> dict[str, float | int]:
    g = DEFAULT_GRID
    names = ("theta_min", "theta_max", "dtheta", "phi_min", "phi_max", "dphi", "r_min", "r_max")
    return {**{n: float(getattr(g, n)) for n in names}, "n_phi": g.n_phi, "n_theta": g.n_theta}


def export_onnx(source: str | Path, out: str | Path, *, opset: int | None = None) -> Path:
    """Write ``source`` (a policy file, a training checkpoint or a shipped policy's name) as
    ``perception.onnx``, ``control.onnx`` and ``policy.json`` into the folder ``out``
    (created; files of an earlier export there are replaced). ``opset``: the ONNX opset
    (None: the exporter's current one). Returns ``out/policy.json``."""
    policy = load_policy(source).eval()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    metadata_path = out / METADATA_NAME
    metadata_path.unlink(missing_ok=True)  # the folder is not a valid export until the end
    n = 2
    image = torch.full((n, *policy.cnn.image_shape), DEFAULT_GRID.r_max)
    z = torch.zeros(n, policy.cnn.feature_dim)
    state = torch.zeros(n, STATE_DIM)
    state[:, STATE.quaternion.start] = 1.0
    state[:, STATE.goal_offset.start] = 10.0
    control_inputs = ["z", "state"] + (["tem"] if policy.use_tem else [])
    control_args = (z, state) + ((torch.zeros(n, TEM_DIM),) if policy.use_tem else ())
    _export_graph(policy.cnn, (image,), (["image"], ["z"]), out / GRAPH_FILES["perception"], opset)
    _export_graph(
        (ControlGraph if policy.use_tem else ControlGraphNoTEM)(policy),
        control_args,
        (control_inputs, ["action", "alpha", "beta"]),
        out / GRAPH_FILES["control"],
        opset,
    )
    steps, recipe = policy_provenance(source)
    metadata = {
        "format": METADATA_FORMAT,
        "graphs": {
            "perception": {
                "file": GRAPH_FILES["perception"],
                "sha256": sha256_of(out / GRAPH_FILES["perception"]),
                "inputs": {"image": [None, *policy.cnn.image_shape]},
                "outputs": {"z": [None, policy.cnn.feature_dim]},
            },
            "control": {
                "file": GRAPH_FILES["control"],
                "sha256": sha256_of(out / GRAPH_FILES["control"]),
                "inputs": {
                    "z": [None, policy.cnn.feature_dim],
                    "state": [None, STATE_DIM],
                    **({"tem": [None, TEM_DIM]} if policy.use_tem else {}),
                },
                "outputs": {"action": [None, 3], "alpha": [None, 3], "beta": [None, 3]},
            },
        },
        "pillar_grid": _grid_record(),
        "state_layout": {name: [s.start, s.stop] for name, s in STATE.items()},
        "action": {
            "scale_m_s": list(ACTION_SCALE),
            "frame": "heading: x forward along the vehicle's yaw, y left, z up (world z)",
            "meaning": "velocity command = action * scale_m_s, yaw held",
            "point_action": policy.default_point_action,
        },
        "tem": {
            "used": policy.use_tem,
            "resolution_s": AOI_RESOLUTION_S,
            "frequency_rad_s": policy.tem_frequency,
            "code": "[sin t, cos t, sin(t/100), cos(t/100)], t = frequency_rad_s * resolution_s "
            "* round(aoi / resolution_s)",
        },
        "feature_frame": policy.feature_frame,
        "control_hz": float(NAV_DEFAULTS["control_hz"]),
        "flown_with": policy_flight_record(source),
        "provenance": {
            "source": str(source),
            "source_sha256": sha256_of(policy_file(source)),
            "trained_env_steps": steps,
            "recipe": recipe,
            "torch": torch.__version__,
        },
    }
    write_text_atomically(metadata_path, json.dumps(metadata, indent=2) + "\n")
    return metadata_path


def read_metadata(folder: str | Path) -> dict[str, Any]:
    """The metadata of an export folder, checked: ValueError naming what is wrong unless it
    is an asyncnav ONNX export whose graphs are the files it names, unmodified."""
    folder = Path(folder)
    path = folder / METADATA_NAME
    if not path.is_file():
        raise FileNotFoundError(
            f"no {METADATA_NAME} in {folder}: expected a folder written by `asyncnav export` "
            "(an interrupted export leaves none)"
        )
    try:
        meta = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"{path} is not JSON ({e}); expected asyncnav export metadata") from e
    if not isinstance(meta, dict) or meta.get("format") != METADATA_FORMAT:
        raise ValueError(f"{path} is not {METADATA_FORMAT} metadata")
    for role, name in GRAPH_FILES.items():
        graph = meta.get("graphs", {}).get(role)
        if not isinstance(graph, dict) or graph.get("file") != name:
            raise ValueError(f"{path} names no {role} graph ({name})")
        file = folder / name
        if not file.is_file():
            raise FileNotFoundError(f"{path} names {name}, which is not in {folder}")
        if sha256_of(file) != graph.get("sha256"):
            raise ValueError(
                f"{file} is not the graph that was exported with {path} (its SHA-256 differs): "
                "export again rather than mixing files of two exports"
            )
    grid, layout = meta.get("pillar_grid"), meta.get("state_layout")
    if grid != _grid_record() or layout != {n: [s.start, s.stop] for n, s in STATE.items()}:
        raise ValueError(
            f"{path} was exported for another pillar grid or state layout than this asyncnav "
            f"uses (grid {grid}, state layout {layout})"
        )
    return meta
