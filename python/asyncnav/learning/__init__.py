"""Learning the policy: PPO with its two-stage curriculum, imitation of a teacher, refinement.

Modules: :mod:`.ppo` (the PPO update), :mod:`.rollout` (rollouts that run the CNN once per
perception frame), :mod:`.trainer` (the resumable curriculum), :mod:`.imitation` (DAgger and
DART), :mod:`.refine` (fine-tuning on the student's own flights), and the files they keep:
:mod:`.config_files`, :mod:`.work_dir` (checkpoints are :mod:`asyncnav.checkpoint`, shared
with the policy files). The PPO names are re-exported here; importing this package imports
torch.
"""

from asyncnav.learning.ppo import PPOConfig, PPOLearner, RolloutBatch, RunningMeanStd, compute_gae

__all__ = ["PPOConfig", "PPOLearner", "RolloutBatch", "RunningMeanStd", "compute_gae"]
