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
- :data:`REWARD_TERM_NAMES`: the columns of ``info["reward_terms"]``.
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

#: How an episode ended: ``info["outcome"]`` holds one of these codes where an episode ended
#: in that step, else 0.
Outcome = IntEnum(
    "Outcome", {name.upper(): int(code) for code, name in sorted(_core.OUTCOMES.items())}
)
Outcome.__doc__ = "How an episode ended (GOAL, COLLISION, LIMIT violation or TIMEOUT)."
Outcome.__module__ = __name__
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
#: Action scale: heading-frame velocity command (m/s) per unit action, (x, y, z).
V_MAX: tuple[float, float, float] = tuple(float(v) for v in NAV_DEFAULTS["v_max"])
ACTION_SCALE = V_MAX
#: Control period, s (the policy acts once per control step).
CONTROL_DT: float = 1.0 / float(NAV_DEFAULTS["control_hz"])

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
    "V_MAX",
]
