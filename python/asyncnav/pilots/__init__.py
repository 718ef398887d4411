"""Pilots: what flies a ForestNav vector env, one action per env and control step.

Every pilot follows :class:`Pilot` (``reset()``, ``act(obs, env) -> (N, 3)`` float32 in
[-1, 1]):

- :class:`LearnedPilot`: a trained :class:`~asyncnav.models.TEMPolicy`, its CNN run once per
  perception frame (imports torch; loaded on first use);
- :class:`GapFollower`: scripted, it reads only the observation (a baseline and a teacher);
- :class:`ForestPlanner`: scripted and privileged, it reads the true world (a teacher);
- :class:`KinodynamicPlanner`: scripted and privileged, a trajectory within the vehicle's
  limits through the true world (the oracle of the evaluation tables);
- :class:`MappingPlanner`: scripted, a classical mapping planner on a map of the LiDAR frames
  it is shown (a baseline);
- :class:`ShieldedPilot`: any pilot with its actions passed through the safety shield.

:func:`make_pilot` builds one from a name (:data:`SCRIPTED`) or a policy source, and
:func:`as_pilot` adapts a policy or an older ``act_in(env, obs)`` pilot.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from asyncnav.pilots.adapt import ActInPilot, CallablePilot, as_pilot
from asyncnav.pilots.base import Pilot, frame_is_new
from asyncnav.pilots.gap import GapFollower
from asyncnav.pilots.kinodynamic import KinodynamicPlanner
from asyncnav.pilots.mapping import MappingPlanner
from asyncnav.pilots.planner import ForestPlanner
from asyncnav.pilots.shielded import ShieldedPilot

if TYPE_CHECKING:
    from asyncnav.pilots.learned import LearnedPilot, encode_new_frames, policy_action

#: The scripted pilots by name: (class, description).
SCRIPTED: dict[str, tuple[type, str]] = {
    "gap": (GapFollower, "scripted gap follower"),
    "planner": (ForestPlanner, "privileged forest planner (sees the true world)"),
    "kinodynamic": (
        KinodynamicPlanner,
        "privileged kinodynamic planner (sees the true world, plans within the vehicle's limits)",
    ),
    "mapping": (MappingPlanner, "classical mapping planner (local map from the LiDAR frames)"),
}


def scripted_pilot(
    name: str,
) -> tuple[GapFollower | ForestPlanner | KinodynamicPlanner | MappingPlanner, str] | None:
    """(a new pilot, its description) for a name in :data:`SCRIPTED`, else None."""
    if name not in SCRIPTED:
        return None
    cls, description = SCRIPTED[name]
    return cls(), description


def make_pilot(
    source: str,
    shield: bool = False,
    *,
    deterministic: bool = True,
    fixed_aoi: float | None = None,
    point_action: str | None = None,
) -> Pilot:
    """A pilot from a scripted pilot's name ("gap" | "planner" | "kinodynamic" | "mapping",
    :data:`SCRIPTED`),
    or from a policy source ("pretrained", a policy file or a training checkpoint) as a
    :class:`LearnedPilot` (its Beta's ``point_action``, "mode" or "mean", by default the one
    the policy file records, unless not ``deterministic``; its TEM fed ``fixed_aoi`` seconds
    when given); with ``shield`` its actions pass through a default
    :class:`~asyncnav.safety.SafetyShield`. ValueError for ``fixed_aoi`` or a
    ``point_action`` other than the mode with a scripted pilot."""
    scripted = scripted_pilot(source)
    if scripted is not None:
        if fixed_aoi is not None:
            raise ValueError(f"fixed_aoi applies to a learned policy; {source!r} has no TEM")
        if point_action not in (None, "mode"):
            raise ValueError(f"point_action applies to a learned policy; {source!r} has no Beta")
        pilot: Pilot = scripted[0]
    else:
        from asyncnav.models.io import load_policy
        from asyncnav.pilots.learned import LearnedPilot

        pilot = LearnedPilot(
            load_policy(source),
            deterministic=deterministic,
            fixed_aoi=fixed_aoi,
            point_action=point_action,
        )
    return ShieldedPilot(pilot) if shield else pilot


def pilot_description(source: str, shield: bool = False) -> str:
    """What :func:`make_pilot` ``(source, shield)`` flies, in words."""
    scripted = SCRIPTED.get(source)
    name = scripted[1] if scripted else f"policy {source}"
    return f"{name}, with the safety shield" if shield else name


def __getattr__(name: str) -> Any:
    # The learned pilot imports torch: only when asked for.
    if name in ("LearnedPilot", "encode_new_frames", "policy_action"):
        from asyncnav.pilots import learned

        return getattr(learned, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "SCRIPTED",
    "ActInPilot",
    "CallablePilot",
    "ForestPlanner",
    "GapFollower",
    "KinodynamicPlanner",
    "LearnedPilot",
    "MappingPlanner",
    "Pilot",
    "ShieldedPilot",
    "as_pilot",
    "encode_new_frames",
    "frame_is_new",
    "make_pilot",
    "pilot_description",
    "policy_action",
    "scripted_pilot",
]
