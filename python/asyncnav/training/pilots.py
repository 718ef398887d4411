"""The scripted pilots by name, for the command line and the flight pictures.

A scripted pilot has ``act_in(env, obs) -> actions (N, 3)`` for a ForestNavVectorEnv and its
latest observation: the :class:`GapFollower` reads only the observation (a baseline and the
first teacher), the :class:`ForestPlanner` the true world (a privileged teacher).
"""

from __future__ import annotations

from asyncnav.training.expert import GapFollower
from asyncnav.training.planner import ForestPlanner

SCRIPTED = {
    "gap": (GapFollower, "scripted gap follower"),
    "planner": (ForestPlanner, "privileged forest planner (sees the true world)"),
}


def scripted_pilot(name: str) -> tuple[GapFollower | ForestPlanner, str] | None:
    """(a new pilot, its description) for a name in :data:`SCRIPTED`, else None."""
    if name not in SCRIPTED:
        return None
    cls, description = SCRIPTED[name]
    return cls(), description
