"""Measuring pilots: success rates over fixed worlds, student-teacher disagreement, flights.

- :func:`evaluate` (:mod:`.evaluate`): success, collision, limit and timeout rates over
  ``trials`` worlds of a seed, and :func:`evaluate_trials` what each trial ended with
  (:class:`TrialResults`), on local processes or a Ray cluster (:mod:`.parallel`);
- :func:`disagreement` (:mod:`.diagnostics`): a student's action gaps to a teacher on the
  student's own flights;
- :func:`shield_rejections` (:mod:`.clearance`): how often a clearance test (the shield's,
  the refinement barrier's) rejects a pilot's own commands;
- :func:`aoi_sensitivity` (:mod:`.tem_use`): how much a policy's actions move when its TEM
  is fed another age than the frame's;
- :func:`fly` and :func:`flights_picture` (:mod:`.flights`): single episodes and their
  pictures.

Each takes a :class:`~asyncnav.pilots.Pilot` (or a TEMPolicy or a scripted pilot, adapted by
:func:`~asyncnav.pilots.as_pilot`).
"""

from asyncnav.evaluation.clearance import shield_rejections
from asyncnav.evaluation.diagnostics import disagreement
from asyncnav.evaluation.evaluate import evaluate, evaluate_trials, make_eval_env
from asyncnav.evaluation.flights import flights_picture, fly
from asyncnav.evaluation.trials import TrialResults


def __getattr__(name: str):
    # The TEM diagnostic imports torch: only when asked for.
    if name == "aoi_sensitivity":
        from asyncnav.evaluation.tem_use import aoi_sensitivity

        return aoi_sensitivity
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "TrialResults",
    "aoi_sensitivity",
    "disagreement",
    "evaluate",
    "evaluate_trials",
    "flights_picture",
    "fly",
    "make_eval_env",
    "shield_rejections",
]
