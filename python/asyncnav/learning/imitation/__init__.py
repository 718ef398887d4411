"""Behaviour cloning of a scripted teacher (DAgger or DART): how the shipped policy is trained.

The paper trains with PPO from scratch on 4000 GPU environments; on a few CPU cores PPO from
scratch learns far too slowly (BENCHMARKS.md), so the policy here imitates a teacher: the
privileged :class:`~asyncnav.pilots.ForestPlanner` (true world; the default) or the
:class:`~asyncnav.pilots.GapFollower` (the policy's own observation). DAgger (Ross et al.,
2011) labels the states the *student* visits with the teacher's action, so the student learns
to recover from its own mistakes: iteration i flies with the teacher's action with probability
``expert_decay ** i`` per step and the student's otherwise, adds every ``keep_every``-th step
to the data set, and fits the student's Beta policy to the labels by maximum likelihood (on
each sample or its mirror image). With ``expert_decay=1`` and ``action_noise`` it is DART
instead (Laskey et al., 2017): the teacher always flies, its actions perturbed by noise, and
the labels are its clean actions; through the forest that gave the better students
(BENCHMARKS.md). DART data do not depend on the student, so ``collect_workers`` processes can
fly them in parallel and the student is fitted once at the end (``final_gradient_steps``).
Teacher and student fly through the :class:`~asyncnav.pilots.Pilot` protocol.

Modules: :mod:`.config` (the run's settings), :mod:`.dataset` (samples and their mirror
images), :mod:`.collection` (flying and labelling), :mod:`.fit` (the loss and the fits),
:mod:`.history` (per-iteration records), :mod:`.workers` (parallel DART collection) and
:mod:`.run` (:func:`imitate`, the loop).
"""

from asyncnav.learning.imitation.collection import Rollout
from asyncnav.learning.imitation.config import ImitationConfig
from asyncnav.learning.imitation.dataset import (
    FIELDS,
    LABEL_LIMIT,
    MIRROR_ACTION_SIGNS,
    MIRROR_STATE_SIGNS,
    Dataset,
    mirror_samples,
)
from asyncnav.learning.imitation.fit import (
    behaviour_loss,
    beta_mode,
    final_fit,
    fit,
    make_student,
    mode_error,
)
from asyncnav.learning.imitation.run import imitate, make_teacher
from asyncnav.learning.imitation.workers import collect_in_workers, collect_worker

__all__ = [
    "FIELDS",
    "LABEL_LIMIT",
    "MIRROR_ACTION_SIGNS",
    "MIRROR_STATE_SIGNS",
    "Dataset",
    "ImitationConfig",
    "Rollout",
    "behaviour_loss",
    "beta_mode",
    "collect_in_workers",
    "collect_worker",
    "final_fit",
    "fit",
    "imitate",
    "make_student",
    "make_teacher",
    "mirror_samples",
    "mode_error",
]
