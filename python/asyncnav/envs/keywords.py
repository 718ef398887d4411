"""The ForestNav keywords in the user's terms: what each one means, its unit, and the checks
and messages that name it.

The simulator (``asyncnav._core.NavBatch``) owns the rules; its refusals name the field and the
rule in its own terms ("task: 0 < v_des.0 <= v_des.1 is violated"). :func:`explain` turns such
a refusal into a message that names the keyword, says what it is and shows the value the user
gave ("desired speed (v_des, m/s) must be > 0, got 0"). :func:`check_keywords` catches, before
the simulator sees them, what its bindings would report without naming the keyword: a value of
the wrong type, a NaN or inf, a negative ``num_envs`` or ``seed``.
"""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np

from asyncnav import _core
from asyncnav.spec import NAV_DEFAULTS
from asyncnav.vehicle import as_vehicle


@dataclass(frozen=True)
class Keyword:
    """A keyword in words: ``words`` says what it sets ("" where the name says it),
    ``unit`` its unit ("" for none)."""

    words: str
    unit: str = ""


#: Every NavBatch keyword (and ``num_envs``) in words.
KEYWORDS: Mapping[str, Keyword] = MappingProxyType(
    {
        "num_envs": Keyword(""),
        "seed": Keyword(""),
        "timing": Keyword("perception timing"),
        "control_hz": Keyword("control rate", "Hz"),
        "perception_hz": Keyword("perception rate", "Hz"),
        "latency": Keyword("perception latency range", "s"),
        "latency_distribution": Keyword("latency distribution"),
        "drop_prob": Keyword("probability that a frame is dropped"),
        "path_length": Keyword("path length", "m"),
        "width": Keyword("forest width", "m"),
        "density": Keyword("obstacle density", "prisms per m^2"),
        "side": Keyword("prism side lengths", "m"),
        "height": Keyword("prism heights", "m"),
        "v_des": Keyword("desired speed", "m/s"),
        "lidar": Keyword("LiDAR model"),
        "range_noise_std": Keyword("standard deviation of the LiDAR range noise", "m"),
        "dropout": Keyword("probability that a LiDAR return is lost"),
        "lidar_offset": Keyword("LiDAR position on the body, x y z", "m"),
        "physics_dt": Keyword("physics step", "s"),
        "v_max": Keyword("velocity per unit action, x y z", "m/s"),
        "goal_radius": Keyword("goal radius", "m"),
        "vehicle_radius": Keyword("vehicle radius", "m"),
        "vehicle_body": Keyword("vehicle's collision box at its attitude, full sides x y z", "m"),
        "lateral": Keyword("lateral spread of start and goal", "m"),
        "flight_half_width": Keyword("half-width of the flight area", "m"),
        "reward_weights": Keyword("weights of the safety, velocity, height and attitude rewards"),
        "terminal_rewards": Keyword("terminal rewards of goal, collision and limit"),
        "randomize_vehicle": Keyword("vehicle randomization"),
        "trial_streams": Keyword("episode streams of numbered trials (first, stride)"),
        "vehicle": Keyword("vehicle dynamics and controller limits"),
        "trunk": Keyword("shape of the forest's trunks"),
        "world": Keyword("world flown instead of a forest (a world file or asyncnav.World)"),
        "start": Keyword("start of the given world's route, x y z", "m"),
        "goal": Keyword("goal of the given world's route, x y z", "m"),
        "dynamic_obstacles": Keyword("walkers crossing the route per episode"),
        "dynamic_speed": Keyword("walking speed of the crossing walkers", "m/s"),
    }
)

#: The kind of value of the keywords whose default does not show it (None, or one number
#: where a range is taken too).
_KIND = {
    "trial_streams": (0, 0),
    "density": (0.0, 0.0),
    "start": (0.0, 0.0, 0.0),
    "goal": (0.0, 0.0, 0.0),
    "vehicle_body": (0.0, 0.0, 0.0),
}

#: The keywords that take one number or a range (low, high) drawn per episode.
_RANGES = ("v_des", "density", "dynamic_speed")

#: Most envs one batch takes (the simulator's): memory (0.1-0.2 MB an env) runs out long
#: before, and a larger count would fail inside an allocation, not with a message.
MAX_ENVS = _core.MAX_ENVS
#: Fastest desired speed taken, m/s: the speed terms of the reward square the difference to
#: it, and a quadrotor flies far below this.
MAX_DESIRED_SPEED = 100.0
_FLOAT32_MAX = float(np.finfo(np.float32).max)

#: Field names of the simulator's messages that are not keywords: the keyword that sets them.
_FIELD_KEYWORD = {"latency_min_s": "latency", "latency_max_s": "latency"}

_Config = Mapping[str, Any]

#: The simulator's task rules (they name no value) in words: {rule as the simulator states it:
#: {keyword it may blame: what the keyword must do, given the config the batch was built
#: with}}. Where a rule ties several keywords the first one the user gave is blamed.
_TASK_RULES: Mapping[str, Mapping[str, Callable[[_Config], str]]] = {
    "path_length > 0": {"path_length": lambda c: "be > 0"},
    "width > 0": {"width": lambda c: "be > 0"},
    "0 <= density.0 <= density.1": {
        "density": lambda c: "be >= 0 (one density, or a range (low, high) with 0 <= low <= high)"
    },
    "0 < side.0 <= side.1": {"side": lambda c: "be (low, high) with 0 < low <= high"},
    "0 < height.0 <= height.1": {"height": lambda c: "be (low, high) with 0 < low <= high"},
    "0 < v_des.0 <= v_des.1": {
        "v_des": lambda c: "be > 0 (one speed, or a range (low, high) with 0 < low <= high)"
    },
    "0 <= lateral <= width / 2": {
        "lateral": lambda c: f"lie in [0, width / 2] = [0, {_show(c['width'] / 2)}]",
        "width": lambda c: f"be >= 2 lateral = {_show(2 * c['lateral'])}",
    },
    "2 lateral < flight_half_width": {
        "lateral": lambda c: f"be < flight_half_width / 2 = {_show(c['flight_half_width'] / 2)}",
        "flight_half_width": lambda c: f"be > 2 lateral = {_show(2 * c['lateral'])}",
    },
    "vehicle_radius < flight_height < ceiling": {
        "vehicle_radius": lambda c: "be smaller than the height the vehicle starts and ends at"
    },
    "goal_radius > 0": {"goal_radius": lambda c: "be > 0"},
    "0 < dynamic_speed.0 <= dynamic_speed.1": {
        "dynamic_speed": lambda c: "be > 0 (one speed, or a range (low, high) with 0 < low <= high)"
    },
    "dynamic_obstacles <= 100": {"dynamic_obstacles": lambda c: "be <= 100"},
    "vehicle_radius > 0": {
        "vehicle_radius": lambda c: "be > 0",
        "vehicle_body": lambda c: "have three sides > 0",
    },
    "vehicle_body sides > 0": {"vehicle_body": lambda c: "have three sides > 0"},
}

#: Rules the simulator states in its field names, in the keyword's terms.
_RULE_WORDS = {
    "satisfy 0 <= latency_min_s <= latency_max_s": "be (min, max) with 0 <= min <= max",
}

_PREFIX = "invalid simulator configuration: "
_VIOLATED = re.compile(r"^(?:task|reward): (?P<rule>.+) is violated$")
_MUST = re.compile(r"\b(?P<field>[a-z_]+) must (?P<rule>.+?), got (?P<got>.+)$")


def label(keyword: str) -> str:
    """``keyword`` in words with its unit: "desired speed (v_des, m/s)"."""
    k = KEYWORDS.get(keyword)
    if k is None or not k.words:
        return keyword
    return f"{k.words} ({keyword}, {k.unit})" if k.unit else f"{k.words} ({keyword})"


def _show(value: Any) -> str:
    """A value as a user wrote it: 0.0 as 0, (1.0, 4.0) as (1, 4), strings quoted."""
    if isinstance(value, bool | np.bool_):
        return str(bool(value))
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        return f"{float(value):g}"
    if isinstance(value, tuple | list | np.ndarray):
        return "(" + ", ".join(_show(v) for v in value) + ")"
    return repr(value)


def _is_real(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool | np.bool_)


def _is_whole(v: Any) -> bool:
    """An integer the simulator's u64 holds."""
    return (
        isinstance(v, numbers.Integral) and not isinstance(v, bool | np.bool_) and (0 <= v < 2**64)
    )


def _check_int(keyword: str, value: Any, lowest: int) -> None:
    if not isinstance(value, numbers.Integral) or isinstance(value, bool | np.bool_):
        raise TypeError(f"{label(keyword)} must be an integer, got {_show(value)}")
    if value < lowest:
        raise ValueError(f"{label(keyword)} must be >= {lowest}, got {_show(value)}")
    if value >= 2**64:  # the simulator's u64
        raise ValueError(f"{label(keyword)} must be < 2^64, got {_show(value)}")


def _check_num_envs(value: Any) -> None:
    _check_int("num_envs", value, 1)
    if value > MAX_ENVS:
        raise ValueError(
            f"{label('num_envs')} must be <= {MAX_ENVS:,} (an env holds about 0.1-0.2 MB), "
            f"got {_show(value)}"
        )


def _check_kind(keyword: str, value: Any, default: Any) -> None:
    """TypeError unless ``value`` has the kind of the keyword's ``default`` (a bool, an
    integer, a name, a number or a tuple of n numbers); ValueError for a NaN or inf."""
    if isinstance(default, bool):
        if not isinstance(value, bool | np.bool_):
            raise TypeError(f"{label(keyword)} must be True or False, got {_show(value)}")
    elif isinstance(default, int):
        _check_int(keyword, value, 0)
    elif isinstance(default, str):
        if not isinstance(value, str):
            raise TypeError(f"{label(keyword)} must be a name (str), got {_show(value)}")
    elif isinstance(default, float):
        if not _is_real(value):
            raise TypeError(f"{label(keyword)} must be a number, got {_show(value)}")
    elif isinstance(default, tuple) and all(isinstance(d, int) for d in default):
        n = len(default)
        if not (isinstance(value, tuple) and len(value) == n and all(_is_whole(v) for v in value)):
            raise TypeError(f"{label(keyword)} must be {n} integers >= 0, got {_show(value)}")
    elif isinstance(default, tuple):
        n = len(default)
        if not (isinstance(value, tuple) and len(value) == n and all(map(_is_real, value))):
            what = "a number or a range (low, high)" if keyword in _RANGES else f"{n} numbers"
            raise TypeError(f"{label(keyword)} must be {what}, got {_show(value)}")
    numbers_in = value if isinstance(value, tuple) else (value,)
    if any(_is_real(v) and not math.isfinite(v) for v in numbers_in):
        raise ValueError(f"{label(keyword)} must be finite, got {_show(value)}")
    # The simulator holds most keywords in float32, where these would become inf.
    if any(_is_real(v) and abs(v) > _FLOAT32_MAX for v in numbers_in):
        raise ValueError(
            f"{label(keyword)} must lie within float32's range (|x| <= 3.4e38), got {_show(value)}"
        )


def check_keywords(num_envs: Any, kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """The keywords as the simulator takes them, or TypeError / ValueError naming the keyword
    and the value: lists and arrays become tuples (JSON and TOML configs have no tuples), a
    single desired speed ``v_des`` or ``density`` becomes the range (v, v), a ``vehicle``
    mapping becomes :class:`~asyncnav.QuadrotorParams` (:func:`asyncnav.vehicle.as_vehicle`),
    None stays None (the default).
    Keywords the simulator's defaults do not list pass unchecked (the simulator names an
    unknown one)."""
    _check_num_envs(num_envs)
    out: dict[str, Any] = {}
    for k, v in kwargs.items():
        if isinstance(v, list | np.ndarray):
            v = tuple(v.tolist() if isinstance(v, np.ndarray) else v)
        if k in _RANGES and _is_real(v):
            if not math.isfinite(v):
                raise ValueError(f"{label(k)} must be finite, got {_show(v)}")
            v = (float(v), float(v))
        if k == "vehicle":
            out[k] = None if v is None else as_vehicle(v, label(k))
            continue
        if k == "world":
            out[k] = v  # resolved by world_keywords before this
            continue
        default = _KIND.get(k, NAV_DEFAULTS.get(k))
        if v is not None and default is not None:
            _check_kind(k, v, default)
        if (
            k == "v_des"
            and isinstance(v, tuple)
            and any(_is_real(s) and s > MAX_DESIRED_SPEED for s in v)
        ):
            raise ValueError(f"{label(k)} must be <= {MAX_DESIRED_SPEED:g} m/s, got {_show(v)}")
        out[k] = v
    return out


def world_keywords(kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """The keywords with ``world`` resolved, or ValueError naming the keyword: a world file's
    path or an :class:`~asyncnav.worlds.WorldFile` becomes the ``world``, ``start`` and
    ``goal`` the simulator takes (a ``start`` or ``goal`` given beside it overrides the
    file's); an :class:`asyncnav.World` passes with the start and goal it needs."""
    from asyncnav._core import World
    from asyncnav.worlds import as_world_file

    out = dict(kwargs)
    world = out.get("world")
    if world is None:
        for key in ("start", "goal"):
            if out.get(key) is not None:
                raise ValueError(f"{label(key)} must come with world, got {_show(out[key])}")
        return out
    if isinstance(world, World):
        if out.get("start") is None or out.get("goal") is None:
            raise ValueError(
                f"{label('world')} must come with start and goal when it is an asyncnav.World "
                f"(a world file holds its own), got {_show(world)}"
            )
        return out
    try:
        wf = as_world_file(world)
    except ValueError as e:
        raise ValueError(
            f"{label('world')} must be a readable world file, got {_show(world)}: {e}"
        ) from e
    out["world"] = wf.world
    for key, value in (("start", wf.start), ("goal", wf.goal)):
        if out.get(key) is None:
            out[key] = value
    return out


def _blame(keywords: list[str], given: Mapping[str, Any]) -> str:
    """The keyword to name among ``keywords``: the first the user gave, else the first."""
    return next((k for k in keywords if given.get(k) is not None), keywords[0])


def explain(message: str, given: Mapping[str, Any]) -> str:
    """The simulator's refusal ``message`` in the terms of the keywords ``given`` (as the user
    passed them): the keyword in words, the rule, the value. A refusal that names no keyword
    comes back as it is."""
    text = message.removeprefix(_PREFIX)
    config = {**NAV_DEFAULTS, **{k: v for k, v in given.items() if v is not None}}
    violated = _VIOLATED.match(text)
    if violated and violated["rule"] in _TASK_RULES:
        rules = _TASK_RULES[violated["rule"]]
        k = _blame(list(rules), given)
        return f"{label(k)} must {rules[k](config)}, got {_show(config[k])}"
    must = _MUST.search(text)
    if must:
        k = _FIELD_KEYWORD.get(must["field"], must["field"])
        if k in KEYWORDS:
            rule = _RULE_WORDS.get(must["rule"], must["rule"])
            got = _show(given[k]) if given.get(k) is not None else must["got"]
            return f"{label(k)} must {rule}, got {got}"
    # A rule in other words: name the first keyword it mentions and the value given.
    for field in re.findall(r"[a-z_]+", text):
        k = _FIELD_KEYWORD.get(field, field)
        if k in KEYWORDS and k in config:
            return f"{label(k)} = {_show(config[k])} is refused: {text}"
    return message
