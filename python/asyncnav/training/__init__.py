"""PPO for the asynchronous policy (imported on demand: torch is heavy)."""

from asyncnav.training.ppo import PPOConfig, PPOLearner, RolloutBatch, RunningMeanStd, compute_gae

__all__ = ["PPOConfig", "PPOLearner", "RolloutBatch", "RunningMeanStd", "compute_gae"]
