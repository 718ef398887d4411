"""Reading run configurations: JSON or TOML files into validated dataclasses, and the sensor
every training stage flies unless its config says otherwise."""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import fields
from pathlib import Path
from typing import Any, TypeVar

from asyncnav.spec import TRAINING_SENSOR

T = TypeVar("T")


def training_env(env: Mapping[str, Any] | None) -> dict[str, Any]:
    """The ForestNav keywords a training stage flies: :data:`asyncnav.spec.TRAINING_SENSOR`
    under ``env`` (a config's ``env``; None: none)."""
    return {**TRAINING_SENSOR, **(env or {})}


def read_config_file(path: str | Path) -> dict[str, Any]:
    """The table of a JSON or TOML (by suffix) config file."""
    path = Path(path)
    text = path.read_text()
    if path.suffix == ".toml":
        try:
            import tomllib
        except ImportError as e:  # Python 3.10
            raise ValueError(f"{path}: TOML configs need Python >= 3.11; use JSON") from e
        return tomllib.loads(text)
    return json.loads(text)


def config_from_dict(cls: type[T], data: dict[str, Any], what: str) -> T:
    """``cls(**data)`` for a config dataclass, lists (as JSON and TOML give them) made tuples
    and its ``validate`` method called where it has one; unknown keys are a ValueError
    naming ``what`` config they are not part of."""
    unknown = set(data) - {f.name for f in fields(cls)}
    if unknown:
        raise ValueError(f"unknown {what} config keys: {sorted(unknown)}")
    cfg = cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})
    if hasattr(cfg, "validate"):
        cfg.validate()
    return cfg
