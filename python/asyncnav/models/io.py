"""Policy files: saving a TEMPolicy, loading one (a policy file, a training checkpoint or
the name of a policy shipped with the package: "proposed", "ideal", "no-tem", "sync", and
"pretrained" for the proposed one), their provenance, the conditions they
were trained in (:func:`training_envelope`, :func:`check_envelope`) and export from a
checkpoint."""

from __future__ import annotations

import json
import math
import pickle
import warnings
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import torch

from asyncnav.checkpoint import FORMAT, load_checkpoint, save_checkpoint
from asyncnav.errors import CheckpointError, OutsideTrainingWarning, PolicyFileError
from asyncnav.models.policy import CNN_CHANNELS, TEMPolicy
from asyncnav.recipes import FIG4_MODELS
from asyncnav.spec import NAV_DEFAULTS, POINT_ACTIONS
from asyncnav.tem import TEM_FREQUENCY
from asyncnav.vehicle import vehicle_record

PRETRAINED = "pretrained"


#: The policy files of the paper's four models (Fig. 4) in the package's data folder, by the
#: name :func:`load_policy` takes; each is made by the recipe of the same name in
#: ``asyncnav/data/recipes`` (``asyncnav recipe NAME``).
SHIPPED_POLICIES = {name: f"{name.replace('-', '_')}_policy.pt" for name in FIG4_MODELS}
#: Other names of shipped policies: "pretrained" is the proposed model.
POLICY_ALIASES = {PRETRAINED: "proposed"}
#: The point action of a policy trained by PPO: its Beta's mean. PPO trains the samples of broad,
#: skewed Betas whose modes lie far beyond their means; the mode is another, faster policy.
PPO_POINT_ACTION = "mean"


def _shipped_path(name: str) -> Path:
    name = POLICY_ALIASES.get(name, name)
    return Path(str(resources.files("asyncnav") / "data" / SHIPPED_POLICIES[name]))


def shipped_policies() -> list[str]:
    """The names of :data:`SHIPPED_POLICIES` whose files this build has."""
    return [name for name in SHIPPED_POLICIES if _shipped_path(name).is_file()]


def is_shipped_name(source: str | Path) -> bool:
    """Whether ``source`` names a shipped policy (:data:`SHIPPED_POLICIES` or an alias)
    rather than a path."""
    return isinstance(source, str) and (source in SHIPPED_POLICIES or source in POLICY_ALIASES)


#: The ForestNav keywords of the sensor that a policy file records beside its vehicle.
SENSOR_KEYWORDS = (
    "lidar",
    "range_noise_std",
    "dropout",
    "lidar_offset",
    "perception_hz",
    "timing",
    "latency",
)


def flight_record(env: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """What a policy was trained to fly with, from the ForestNav keywords ``env`` of its
    training (None or left out: the env's defaults): ``{"vehicle": {"params": QuadrotorParams
    keywords, "collision_radius": m, "collision_box": [x, y, z] m or None}, "sensor": {lidar,
    range_noise_std, dropout, perception_hz, timing, latency}}``, JSON-ready."""
    env = {k: v for k, v in (env or {}).items() if v is not None}
    return {
        "vehicle": vehicle_record(
            env.get("vehicle"), env.get("vehicle_radius"), env.get("vehicle_body")
        ),
        "sensor": sensor_record(env),
    }


def sensor_record(env: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The sensor of the ForestNav keywords ``env`` (the env's defaults for what they leave
    out): :data:`SENSOR_KEYWORDS` and their values, JSON-ready."""
    env = {k: v for k, v in (env or {}).items() if v is not None}
    sensor = {k: env.get(k, NAV_DEFAULTS[k]) for k in SENSOR_KEYWORDS}
    return {k: list(v) if isinstance(v, tuple) else v for k, v in sensor.items()}


def save_policy(
    policy: TEMPolicy,
    out: str | Path,
    *,
    trained_env_steps: int,
    recipe: str = "",
    env: Mapping[str, Any] | None = None,
    wall_time_s: float | None = None,
) -> Path:
    """Write ``policy`` (weights and architecture) to a policy file ``load_policy`` reads,
    with its training budget (env steps, and ``wall_time_s``, the training's wall time in s,
    where known), its ``recipe``, the vehicle and sensor of the ForestNav keywords ``env``
    of its (last) training stage (:func:`flight_record`) and the point action it flies
    (``policy.default_point_action``)."""
    hidden = [m.out_features for m in policy.trunk if isinstance(m, torch.nn.Linear)]
    return save_checkpoint(
        out,
        {
            "model": policy.state_dict(),
            "use_tem": policy.use_tem,
            "tem_frequency": policy.tem_frequency,
            "hidden_dims": hidden,
            "cnn_channels": list(policy.cnn.channels),
            "feature_frame": policy.feature_frame,
            "trained_env_steps": int(trained_env_steps),
            "recipe": recipe,
            "training_wall_s": None if wall_time_s is None else float(wall_time_s),
            "flown_with": flight_record(env),
            "point_action": policy.default_point_action,
        },
    )


def run_flight_record(config: Mapping[str, Any]) -> dict[str, Any]:
    """:func:`flight_record` of a PPO run's config (a TrainConfig as a dict): the vehicle and
    sensor of its last curriculum stage, the keywords that stage flew with (the trainer's
    sensor defaults under the config's ``env`` under the stage's) and its timing and rate."""
    from asyncnav.learning.config_files import training_env
    from asyncnav.learning.trainer import TrainConfig

    run = TrainConfig.from_dict(dict(config))
    last = run.curriculum()[-1]
    env = training_env({**run.env, **last.env})
    return flight_record({**env, "timing": last.timing, "perception_hz": last.perception_hz})


def export_policy(checkpoint: str | Path, out: str | Path) -> Path:
    """Write the model and its architecture from a training checkpoint to a small policy file,
    with the run's budget (env steps, wall seconds), its config as the recipe, the vehicle
    and sensor of its last stage (:func:`run_flight_record`) and the point action a PPO policy
    flies, its Beta's mean (:data:`PPO_POINT_ACTION`)."""
    state = load_checkpoint(checkpoint)
    cfg = state["config"]
    wall = state.get("train_seconds")
    return save_checkpoint(
        out,
        {
            "model": state["model"],
            "use_tem": cfg["use_tem"],
            "tem_frequency": cfg.get("tem_frequency", TEM_FREQUENCY),
            "hidden_dims": list(cfg["hidden_dims"]),
            "cnn_channels": list(cfg.get("cnn_channels", CNN_CHANNELS)),
            "feature_frame": cfg.get("feature_frame", "body"),
            "trained_env_steps": sum(state["stage_steps"]),
            "recipe": json.dumps(cfg, default=str),
            "training_wall_s": None if wall is None else float(wall),
            "flown_with": run_flight_record(cfg),
            "point_action": PPO_POINT_ACTION,
        },
    )


def policy_file(source: str | Path) -> Path:
    """The file behind a policy source: a path (its existence is not checked), or the shipped
    file of a name in :data:`SHIPPED_POLICIES` or :data:`POLICY_ALIASES`."""
    if not is_shipped_name(source):
        return Path(source)
    name = POLICY_ALIASES.get(str(source), str(source))
    path = _shipped_path(name)
    if not path.is_file():
        raise FileNotFoundError(
            f"this build of asyncnav ships no {name!r} policy; make it with `asyncnav recipe "
            f"{name} --out {name}.pt --work-dir runs/{name}` (its recipe) and pass "
            f"the file instead (shipped: {', '.join(shipped_policies()) or 'none'})"
        )
    return path


#: What a policy source must be, for the messages of a file that is not one.
EXPECTED = (
    "expected a policy file written by asyncnav.save_policy (as `asyncnav imitate` and "
    "`asyncnav refine` write them), a training checkpoint (checkpoint.pt of `asyncnav train`) "
    f"or a shipped policy's name ({', '.join([*SHIPPED_POLICIES, *POLICY_ALIASES])})"
)


def _unreadable(path: Path, error: CheckpointError) -> str:
    """Why the checkpoint reader refused ``path``, in words (torch's own text, with its advice
    to load with ``weights_only=False``, stays in the exception's cause only)."""
    cause = error.__cause__
    if cause is None:  # the reader's own checks, whose message names the file
        return "it " + str(error).removeprefix(f"{path} ")
    with open(path, "rb") as f:
        zip_magic = f.read(4) == b"PK\x03\x04"
    # The format first: some torch versions report any file that is no archive as a pickle
    # they refused.
    if not zip_magic:
        return "it is not a torch file (a file of another format, or damaged)"
    if not zipfile.is_zipfile(path):
        return "it is cut short or damaged (an incomplete archive)"
    if isinstance(cause, pickle.UnpicklingError):
        return (
            "it holds pickled Python objects (such as a whole pickled model), which asyncnav "
            "does not load: its files hold weights only, and loading one runs no code"
        )
    return "torch cannot read it (damaged, or a torch file of another kind)"


def _read(source: str | Path) -> tuple[Path, dict[str, Any]]:
    """(path, contents) of a policy source; FileNotFoundError or :class:`PolicyFileError`
    naming the file, what is wrong with it and what was expected."""
    path = policy_file(source)
    if not path.exists():
        raise FileNotFoundError(f"no policy file at {path}: {EXPECTED}")
    if not path.is_file():
        raise PolicyFileError(f"{path} is a folder, not a policy file: {EXPECTED}")
    if path.stat().st_size == 0:
        raise PolicyFileError(f"cannot load a policy from {path}: it is empty; {EXPECTED}")
    try:
        with warnings.catch_warnings():
            # torch's remark on a foreign file's pickle protocol: the error below says more.
            warnings.filterwarnings("ignore", "Detected pickle protocol", UserWarning)
            state = load_checkpoint(path)
    except CheckpointError as e:
        raise PolicyFileError(
            f"cannot load a policy from {path}: {_unreadable(path, e)}; {EXPECTED}"
        ) from e
    if not isinstance(state, dict) or not ("config" in state or "use_tem" in state):
        raise PolicyFileError(
            f"cannot load a policy from {path}: it is an {FORMAT} file that holds no policy "
            f"(no model with its architecture, no training run); {EXPECTED}"
        )
    return path, state


def policy_provenance(source: str | Path = PRETRAINED) -> tuple[int, str]:
    """(env steps it was trained on, its recipe string; "" where none was recorded) of a
    policy file, a training checkpoint or "pretrained"."""
    _, state = _read(source)
    if "config" in state:  # a training checkpoint
        return int(sum(state["stage_steps"])), ""
    return int(state.get("trained_env_steps", 0)), str(state.get("recipe", ""))


def policy_wall_time(source: str | Path = PRETRAINED) -> float | None:
    """The wall time (s) its training took, as a policy file records it (``training_wall_s``
    of :func:`save_policy`) or a training checkpoint its updates' seconds; None where it
    records none (an older file or checkpoint)."""
    _, state = _read(source)
    wall = state.get("train_seconds" if "config" in state else "training_wall_s")
    return None if wall is None else float(wall)


def policy_flight_record(source: str | Path = PRETRAINED) -> dict[str, Any] | None:
    """The vehicle and sensor a policy file was trained with (:func:`flight_record`); for a
    training checkpoint, those of its run's env keywords; None for a file that records
    none (written before policy files kept them)."""
    _, state = _read(source)
    if "config" in state:
        return run_flight_record(state["config"])
    return state.get("flown_with")


def load_policy(source: str | Path = PRETRAINED) -> TEMPolicy:
    """A TEMPolicy in eval mode from a policy file, a training checkpoint, or "pretrained";
    its ``training_envelope`` attribute holds :func:`training_envelope` of the file, its
    ``default_point_action`` the point action the file records (a checkpoint's: the mean).
    FileNotFoundError or :class:`~asyncnav.errors.PolicyFileError` for a file that holds no
    loadable policy."""
    path, state = _read(source)
    arch = state["config"] if "config" in state else state  # a training checkpoint or a policy
    try:
        # A file that names no CNN widths, feature frame or TEM frequency holds the default
        # widths, body-frame features and the paper's TEM.
        policy = TEMPolicy(
            use_tem=bool(arch["use_tem"]),
            tem_frequency=float(arch.get("tem_frequency", TEM_FREQUENCY)),
            hidden_dims=tuple(arch["hidden_dims"]),
            cnn_channels=tuple(arch.get("cnn_channels", CNN_CHANNELS)),
            feature_frame=arch.get("feature_frame", "body"),
        )
        policy.load_state_dict(state["model"])
        # A training checkpoint is PPO's; a file that names no point action flies the mode.
        policy.default_point_action = (
            PPO_POINT_ACTION if "config" in state else state.get("point_action", "mode")
        )
        if policy.default_point_action not in POINT_ACTIONS:
            raise ValueError(
                f"point_action {policy.default_point_action!r} is none of {POINT_ACTIONS}"
            )
    except (KeyError, TypeError, ValueError, RuntimeError) as e:
        raise PolicyFileError(
            f"cannot load a policy from {path}: its weights and the architecture it records "
            f"do not fit ({type(e).__name__}: {e}); {EXPECTED}"
        ) from e
    policy.training_envelope = _envelope(state)
    return policy.eval()


def load_weights_into(policy: TEMPolicy, source: str | Path) -> None:
    """Copy the weights of a policy file (or checkpoint, or "pretrained") into ``policy``;
    ValueError, naming what differs, unless both read their inputs the same way and have the
    same layers."""
    other = load_policy(source)
    for name in ("use_tem", "feature_frame", "tem_frequency"):
        if getattr(other, name) != getattr(policy, name):
            raise ValueError(
                f"init_policy {source} has {name}={getattr(other, name)!r}, the run "
                f"{getattr(policy, name)!r}"
            )
    try:
        policy.load_state_dict(other.state_dict())
    except RuntimeError as e:  # other layer widths
        raise ValueError(f"init_policy {source} does not fit this run's network: {e}") from e


#: Obstacle densities (prisms per m^2) the task documents a policy for, where its file
#: records none: around the paper's 0.2 /m^2 training forest.
DOCUMENTED_DENSITY: tuple[float, float] = (0.1, 0.3)
#: Desired speeds (m/s) the task documents, where a file records none: the paper's training
#: range, the env's default v_des.
DOCUMENTED_SPEED: tuple[float, float] = tuple(float(v) for v in NAV_DEFAULTS["v_des"])


@dataclass(frozen=True)
class TrainingEnvelope:
    """The conditions a policy was trained in: ``density`` (lo, hi) prisms per m^2 and
    ``speed`` (lo, hi) desired speed, m/s, each with where it comes from (``density_source``,
    ``speed_source``): "recorded" (the training settings its file records) or "documented"
    (:data:`DOCUMENTED_DENSITY` / :data:`DOCUMENTED_SPEED`, where the file records none)."""

    density: tuple[float, float]
    speed: tuple[float, float]
    density_source: str
    speed_source: str


def _json_objects(text: str) -> list[dict[str, Any]]:
    """The JSON objects written into a recipe string (each stage's settings), in order."""
    decoder, found, i = json.JSONDecoder(), [], text.find("{")
    while i >= 0:
        try:
            obj, end = decoder.raw_decode(text, i)
        except ValueError:
            end = i + 1
        else:
            if isinstance(obj, dict):
                found.append(obj)
        i = text.find("{", end)
    return found


def _as_range(value: Any) -> tuple[float, float] | None:
    """(lo, hi) of a setting written as one number or a pair; None for anything else."""
    pair = value if isinstance(value, list | tuple) else [value]
    if len(pair) not in (1, 2) or not all(
        isinstance(v, int | float) and not isinstance(v, bool) for v in pair
    ):
        return None
    lo, hi = float(min(pair)), float(max(pair))
    return (lo, hi) if math.isfinite(lo) and math.isfinite(hi) else None


def _recorded(settings: list[dict[str, Any]], key: str) -> tuple[float, float] | None:
    """The hull of the ranges of ``key`` (an env keyword: "density" or "v_des") that the
    stages' ``settings`` record, top-level (a refinement's ``v_des``) or in their ``env``;
    None where no stage records one (it flew the env's default)."""
    ranges = []
    for stage in settings:
        env = stage.get("env")
        for value in (stage.get(key), env.get(key) if isinstance(env, dict) else None):
            r = _as_range(value)
            if r is not None:
                ranges.append(r)
    if not ranges:
        return None
    return min(r[0] for r in ranges), max(r[1] for r in ranges)


def _envelope(state: dict[str, Any]) -> TrainingEnvelope:
    """The training envelope of a file's contents (a policy file or a training checkpoint)."""
    if "config" in state:  # a training checkpoint: its run's settings
        settings = [state["config"]] if isinstance(state["config"], dict) else []
    else:
        settings = _json_objects(str(state.get("recipe", "")))
    density, speed = _recorded(settings, "density"), _recorded(settings, "v_des")
    return TrainingEnvelope(
        density=density or DOCUMENTED_DENSITY,
        speed=speed or DOCUMENTED_SPEED,
        density_source="recorded" if density else "documented",
        speed_source="recorded" if speed else "documented",
    )


def training_envelope(policy_or_path: Any = PRETRAINED) -> TrainingEnvelope:
    """The obstacle densities and desired speeds a policy was trained in: of a policy file, a
    training checkpoint or "pretrained" (read from the settings the file records; a quantity
    it records none of, because training flew the env's default, takes the documented
    envelope), or of a policy (a :class:`TEMPolicy` from :func:`load_policy`, or a pilot
    whose ``policy`` is one); a policy that does not come from a file has the documented
    envelope."""
    if isinstance(policy_or_path, str | Path):
        return _envelope(_read(policy_or_path)[1])
    for obj in (policy_or_path, getattr(policy_or_path, "policy", None)):
        envelope = getattr(obj, "training_envelope", None)
        if isinstance(envelope, TrainingEnvelope):
            return envelope
    return TrainingEnvelope(DOCUMENTED_DENSITY, DOCUMENTED_SPEED, "documented", "documented")


def _outside(value: tuple[float, float], inside: tuple[float, float]) -> bool:
    slack = 1e-9 * max(1.0, abs(inside[1]))  # a setting written as the bound it equals
    return value[0] < inside[0] - slack or value[1] > inside[1] + slack


def check_envelope(
    policy_or_path: Any = PRETRAINED,
    *,
    density: float,
    speed: float | tuple[float, float],
) -> list[str]:
    """Warn (:class:`~asyncnav.errors.OutsideTrainingWarning`) for each of ``density``
    (prisms per m^2) and ``speed`` (desired speed, m/s: one speed or a (lo, hi) range) that
    lies outside :func:`training_envelope` of ``policy_or_path``; returns the warnings'
    messages (empty inside the envelope). For a command to call before it flies."""
    asked = {"density": _as_range(density), "speed": _as_range(speed)}
    for name, value in asked.items():
        if value is None:
            given = density if name == "density" else speed
            raise ValueError(f"{name} must be a finite number or (lo, hi), got {given!r}")
    envelope = training_envelope(policy_or_path)
    if is_shipped_name(policy_or_path):
        what = f"the shipped {policy_or_path!r} policy"
    elif isinstance(policy_or_path, str | Path):
        what = f"the policy in {policy_or_path}"
    else:
        what = "the policy"
    quantities = (
        ("obstacle density", "density", "/m^2", envelope.density, envelope.density_source),
        ("desired speed", "speed", "m/s", envelope.speed, envelope.speed_source),
    )
    messages = []
    for words, name, unit, inside, source in quantities:
        value = asked[name]
        if not _outside(value, inside):
            continue
        shown = f"{value[0]:g}" if value[0] == value[1] else f"{value[0]:g}-{value[1]:g}"
        origin = (
            f"the range {what} was trained on"
            if source == "recorded"
            else f"the task's documented envelope ({what} records no training {name})"
        )
        messages.append(
            f"{words} {shown} {unit} lies outside {inside[0]:g}-{inside[1]:g} {unit}, "
            f"{origin}: the policy was never trained or checked there"
        )
    for message in messages:
        warnings.warn(message, OutsideTrainingWarning, stacklevel=2)
    return messages
