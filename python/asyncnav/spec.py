"""The facts of the ForestNav task that several modules share, read from the Rust core.

The simulator (``asyncnav._core``) owns the observation's state layout, the outcome codes, the
reward terms, the default pillar grid and every ``NavBatch`` default; this module turns them
into Python names so that no other module types a number or a raw slice such as
``state[:, 16]``:

- :data:`STATE`: the 17-d state vector as named slices (:class:`StateLayout`), e.g.
  ``state[:, STATE.velocity]`` (body-frame velocity, m/s, (N, 3)); :data:`STATE_DIM`;
  :data:`DESIRED_SPEED`, the index of the one-entry ``desired_speed`` slice;
- :class:`Outcome`: how an episode ended, as ``info["outcome"]`` reports it (0 while it runs);
- :data:`DEFAULT_GRID`: the pillar grid of the env's pseudo-image (``_core.PillarGrid()``);
- :data:`NAV_DEFAULTS`: every ``NavBatch`` keyword's default; :data:`V_MAX` (= :data:`ACTION_SCALE`,
  heading-frame m/s per unit action) and :data:`CONTROL_DT` (s) among them;
- :data:`REWARD_TERM_NAMES`: the columns of ``info["reward_terms"]``;
- :data:`TABLE_I_SPEED`: the desired speed of the paper's Table I evaluation (m/s).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from enum import IntEnum
from types import MappingProxyType

from asyncnav import _core


@dataclass(frozen=True)
class StateLayout:
    """Where each quantity lies in the env's state vector (slices of its last axis).

    Frames: ``goal_offset`` (goal minus position, m), ``velocity`` (m/s) and
    ``angular_velocity`` (rad/s) are in the body frame; ``quaternion`` is the attitude
    (w, x, y, z, world from body); ``previous_action`` is the last action in [-1, 1];
    ``desired_speed`` is the episode's v_des, m/s.
    """

    goal_offset: slice
    quaternion: slice
    velocity: slice
    angular_velocity: slice
    previous_action: slice
    desired_speed: slice

    @classmethod
    def from_table(cls, table: Mapping[str, tuple[int, int]], dim: int) -> StateLayout:
        """The layout of a {name: (start, stop)} table of a ``dim``-long vector; ValueError
        unless it names exactly this class's fields and tiles 0..dim without gaps."""
        names = [f.name for f in fields(cls)]
        if set(table) != set(names):
            raise ValueError(f"state layout names {sorted(table)}, expected {sorted(names)}")
        spans = sorted((int(a), int(b)) for a, b in table.values())
        ends = [0] + [b for _, b in spans]
        if any(a != end or b <= a for (a, b), end in zip(spans, ends, strict=False)) or (
            ends[-1] != dim
        ):
            raise ValueError(f"state layout {dict(table)} does not tile 0..{dim}")
        return cls(**{name: slice(*map(int, table[name])) for name in names})

    def width(self, name: str) -> int:
        """Number of entries of quantity ``name``."""
        s = getattr(self, name)
        return s.stop - s.start

    def items(self) -> list[tuple[str, slice]]:
        """(name, slice) pairs in the order they lie in the vector."""
        pairs = [(f.name, getattr(self, f.name)) for f in fields(self)]
        return sorted(pairs, key=lambda p: p[1].start)


#: Length of the env's state vector.
STATE_DIM: int = int(_core.STATE_DIM)
#: Named slices of the state vector.
STATE: StateLayout = StateLayout.from_table(_core.STATE_LAYOUT, STATE_DIM)
#: Index of the desired speed (m/s) in the state vector: ``state[:, DESIRED_SPEED]`` is (N,).
DESIRED_SPEED: int = STATE.desired_speed.start


class Outcome(IntEnum):
    """How an episode ended: ``info["outcome"]`` holds one of these codes where an episode
    ended in that step, else 0. A checked mirror of ``_core.OUTCOMES`` (the simulator's
    table is the source; importing this module fails if the two differ)."""

    #: The vehicle came within goal_radius (m) of the goal.
    GOAL = 1
    #: The vehicle (a sphere of vehicle_radius, m) touched a pillar or the ground.
    COLLISION = 2
    #: The vehicle left the flight area or the height limits.
    LIMIT = 3
    #: The episode reached its time limit (a truncation: no terminal reward).
    TIMEOUT = 4


def _check_outcomes(table: Mapping[int, str]) -> None:
    """ImportError unless ``table`` ({code: lower-case name}) is :class:`Outcome`."""
    expected = {int(o): o.name.lower() for o in Outcome}
    found = {int(code): str(name) for code, name in table.items()}
    if found != expected:
        raise ImportError(
            f"asyncnav.spec.Outcome {expected} differs from the simulator's outcome table "
            f"_core.OUTCOMES {found}: the extension and the Python package do not match "
            "(rebuild the extension, or update Outcome to the simulator's table)"
        )


_check_outcomes(_core.OUTCOMES)

#: The outcome codes, for ``np.isin(info["outcome"], OUTCOME_CODES)``.
OUTCOME_CODES: tuple[int, ...] = tuple(int(o) for o in Outcome)
#: {code: lower-case name}, e.g. {1: "goal", ...}.
OUTCOME_NAMES: Mapping[int, str] = MappingProxyType({int(o): o.name.lower() for o in Outcome})

#: Names of the reward terms, the columns of ``info["reward_terms"]`` (N, len).
REWARD_TERM_NAMES: tuple[str, ...] = tuple(_core.REWARD_TERMS)

#: The pillar grid of the env's pseudo-images (azimuth theta, polar angle phi, ranges, m).
DEFAULT_GRID = _core.PillarGrid()
#: Shape (channels, n_phi, n_theta) of one observation's image.
IMAGE_SHAPE: tuple[int, int, int] = (1, DEFAULT_GRID.n_phi, DEFAULT_GRID.n_theta)

#: Every ``NavBatch`` keyword's default (read-only).
NAV_DEFAULTS: Mapping[str, object] = MappingProxyType(dict(_core.nav_defaults()))
#: The point actions a learned policy can fly, one per state: its Beta's mode or its mean.
POINT_ACTIONS = ("mode", "mean")
#: Action scale: heading-frame velocity command (m/s) per unit action, (x, y, z).
V_MAX: tuple[float, float, float] = tuple(float(v) for v in NAV_DEFAULTS["v_max"])
ACTION_SCALE = V_MAX
#: Control period, s (the policy acts once per control step).
CONTROL_DT: float = 1.0 / float(NAV_DEFAULTS["control_hz"])

#: The fixed desired speed (m/s) of the paper's Table I evaluation, the default speed of
#: evaluations and flights. Not an env default: the env draws v_des from ``NAV_DEFAULTS["v_des"]``.
TABLE_I_SPEED: float = 2.5

#: The ForestNav keywords every trainer (imitation, refinement, PPO) adds to its config's
#: ``env`` where that does not set them: the Mid-360-like LiDAR (the env's default) with the
#: vendor's range precision, 2 cm (1 sigma at 10 m). The vendor publishes no dropout rate and
#: the mount is the user's (``lidar_offset``), so both stay at the env's defaults (none, the
#: body origin).
TRAINING_SENSOR: Mapping[str, object] = MappingProxyType(
    {"lidar": "mid360", "range_noise_std": 0.02}
)

__all__ = [
    "ACTION_SCALE",
    "CONTROL_DT",
    "DEFAULT_GRID",
    "DESIRED_SPEED",
    "IMAGE_SHAPE",
    "NAV_DEFAULTS",
    "OUTCOME_CODES",
    "OUTCOME_NAMES",
    "Outcome",
    "REWARD_TERM_NAMES",
    "STATE",
    "STATE_DIM",
    "StateLayout",
    "TABLE_I_SPEED",
    "TRAINING_SENSOR",
    "V_MAX",
]
