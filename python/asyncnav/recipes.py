"""The shipped training recipes: one per model of the paper's Fig. 4, in ``asyncnav/data/recipes``.

Each recipe is two stages: an :class:`~asyncnav.learning.imitation.ImitationConfig` file
(``NAME.json``) and a :class:`~asyncnav.learning.refine.RefineConfig` file (``NAME-refine.json``);
the four differ only in what the paper varies (perception timing, the TEM), and where a sync
decision, ten control ticks, must be counted as such.
``asyncnav recipe NAME`` runs both (``asyncnav imitate --recipe NAME`` the first alone), and the
shipped policy file of the same name (:func:`asyncnav.load_policy`) is what it made. The sync
model's imitation flies 40 decisions an iteration (the others' 400 ticks), keeps every
decision (the others one tick in 8: 1.47 M samples against 1.84 M) and correlates its DART
noise by 0.6 a decision (0.95 a tick, 0.95^10); its refinement flies 600 decisions a flight and
no ideal flights, the same 48,000 control ticks per env as the others'.
This module imports nothing heavy: the command line reads it to build its parser.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

#: The paper's four models (Fig. 4) by the names of their recipes and shipped policy files:
#: Proposed (async 10 Hz, TEM), Ideal Case (ideal 100 Hz perception), Ablation (async, no TEM),
#: Baseline (sync: one decision per LiDAR frame, the command held between frames).
FIG4_MODELS = ("proposed", "ideal", "no-tem", "sync")
#: The shipped PPO recipes (:class:`~asyncnav.learning.trainer.TrainConfig` files): the paper's
#: method from random weights, and PPO as a second stage on an imitation policy.
PPO_RECIPES = ("ppo-scratch", "ppo-finetune")


def recipe_path(name: str) -> Path:
    """The JSON file of the shipped recipe ``name`` (one of :data:`FIG4_MODELS`)."""
    if name not in FIG4_MODELS:
        raise ValueError(f"recipe must be one of {', '.join(FIG4_MODELS)}, got {name!r}")
    return Path(str(resources.files("asyncnav") / "data" / "recipes" / f"{name}.json"))


def refine_recipe_path(name: str) -> Path:
    """The JSON file of the refinement stage of the shipped recipe ``name``."""
    path = recipe_path(name)
    return path.with_name(f"{name}-refine.json")


def ppo_recipe_path(name: str) -> Path:
    """The JSON file of the shipped PPO recipe ``name`` (one of :data:`PPO_RECIPES`)."""
    if name not in PPO_RECIPES:
        raise ValueError(f"PPO recipe must be one of {', '.join(PPO_RECIPES)}, got {name!r}")
    return Path(str(resources.files("asyncnav") / "data" / "recipes" / f"{name}.json"))
