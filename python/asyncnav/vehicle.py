"""The vehicle an env flies, in the user's terms: its dynamics and controller limits
(:class:`~asyncnav.QuadrotorParams`) and its collision shape: the sphere of ``vehicle_radius``
(m), or with ``vehicle_body=(x, y, z)`` a box of those full sides (m, body frame: arms and
guards) at the vehicle's attitude.

``ForestNav-v0`` and :func:`asyncnav.envs.make_vec` take ``vehicle=`` as a
``QuadrotorParams`` or as a mapping of its keywords (what a JSON or TOML config holds, and what
a policy file records): ``{"max_tilt": 1.05, "mass": 1.2}``; keywords left out keep the default
vehicle's values. :func:`vehicle_record` is the record of a vehicle that policy files and
results keep, and :func:`as_vehicle` reads one back.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from asyncnav import _core

QuadrotorParams = _core.QuadrotorParams

#: The keywords of QuadrotorParams: those ``to_dict`` gives a randomising vehicle (the
#: randomisation widths among them).
VEHICLE_KEYWORDS: tuple[str, ...] = tuple(QuadrotorParams(randomize=True).to_dict())


def as_vehicle(value: Any, name: str = "vehicle") -> QuadrotorParams:
    """``value`` (a QuadrotorParams, or a mapping of its keywords) as QuadrotorParams; a
    TypeError or ValueError that starts with ``name`` (the keyword, in the caller's words),
    says what is wrong and what was expected, and ends with the value given."""
    if isinstance(value, QuadrotorParams):
        return value
    if not isinstance(value, Mapping):
        raise TypeError(
            f"{name} must be an asyncnav.QuadrotorParams or a mapping of its keywords (such as "
            f"{{'max_tilt': 1.05}}), got {value!r}"
        )
    unknown = sorted(set(value) - set(VEHICLE_KEYWORDS))
    if unknown:
        raise ValueError(
            f"{name} has no parameter {', '.join(map(repr, unknown))} (its parameters: "
            f"{', '.join(VEHICLE_KEYWORDS)}), got {dict(value)!r}"
        )
    kwargs = {k: tuple(v) if isinstance(v, list | tuple) else v for k, v in value.items()}
    for k, v in kwargs.items():
        numbers_in = v if isinstance(v, tuple) else (v,)
        if any(isinstance(x, float) and not math.isfinite(x) for x in numbers_in):
            raise ValueError(f"{name}: {k} must be finite, got {v}")
    try:
        return QuadrotorParams(**kwargs)
    except (TypeError, ValueError) as e:
        raise type(e)(f"{name}: {e}") from e


def body_radius(vehicle_body: Any) -> float:
    """The half-diagonal (m) of a body box of full sides ``vehicle_body`` (x, y, z): the
    sphere that holds it, which the env's rules on start, goal and clearance use."""
    return 0.5 * math.sqrt(sum(float(v) ** 2 for v in vehicle_body))


def vehicle_record(
    vehicle: Any = None, vehicle_radius: float | None = None, vehicle_body: Any = None
) -> dict[str, Any]:
    """The JSON-ready record of a vehicle: ``{"params": QuadrotorParams keywords,
    "collision_radius": m, "collision_box": [x, y, z] m or None}``; None takes the env's
    defaults. With a box, the radius is the box's half-diagonal."""
    from asyncnav.spec import NAV_DEFAULTS

    params = as_vehicle(NAV_DEFAULTS["vehicle"] if vehicle is None else vehicle)
    if vehicle_body is not None:
        radius = body_radius(vehicle_body)
    else:
        radius = NAV_DEFAULTS["vehicle_radius"] if vehicle_radius is None else vehicle_radius
    return {
        "params": {k: list(v) if isinstance(v, tuple) else v for k, v in params.to_dict().items()},
        "collision_radius": float(radius),
        "collision_box": None if vehicle_body is None else [float(v) for v in vehicle_body],
    }
