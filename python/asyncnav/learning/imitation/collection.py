"""Flying the imitation data: the teacher (or, under DAgger, at times the student) flies and
the teacher labels every state kept. Both fly through the :class:`~asyncnav.pilots.Pilot`
protocol."""

from __future__ import annotations

import numpy as np

from asyncnav.envs.nav import ForestNavVectorEnv
from asyncnav.learning.config_files import training_env
from asyncnav.learning.imitation.config import ImitationConfig
from asyncnav.learning.imitation.dataset import LABEL_LIMIT, Dataset
from asyncnav.pilots import Pilot
from asyncnav.spec import DESIRED_SPEED, OUTCOME_CODES


class Rollout:
    """The envs the data is flown in (the student's, and the teacher's lockstep twin when its
    timing differs) and the per-env DART noise process."""

    def __init__(self, config: ImitationConfig, rng: np.random.Generator):
        self.config, self.rng = config, rng
        self.env = self._make_env(config.timing)
        self.obs, _ = self.env.reset(seed=config.seed)
        self.teacher_env, self.teacher_obs = None, self.obs
        if config.teacher_timing not in (None, config.timing):
            # Same seed, same actions: the same worlds and flights, only the perception differs.
            self.teacher_env = self._make_env(config.teacher_timing)
            self.teacher_obs, _ = self.teacher_env.reset(seed=config.seed)
        self.noise_scale = np.linspace(0.0, config.action_noise, config.num_envs)[:, None]
        self.noise = np.zeros((config.num_envs, 3))

    def _make_env(self, timing: str) -> ForestNavVectorEnv:
        cfg = self.config
        env = training_env(cfg.env)
        return ForestNavVectorEnv(cfg.num_envs, seed=cfg.seed, timing=timing, **env)

    def speed_factor(self, state: np.ndarray) -> np.ndarray | float:
        """Per-env factor (N, 1) on the noise std: min(1, (reference / v_des)^2) with the
        config's ``noise_reference_speed``, 1 without one. ``state`` (N, 17)."""
        reference = self.config.noise_reference_speed
        if reference is None:
            return 1.0
        v_des = np.maximum(state[:, DESIRED_SPEED : DESIRED_SPEED + 1], 1e-6)
        return np.minimum(1.0, (reference / v_des) ** 2)

    def run(
        self, steps: int, teacher: Pilot, student: Pilot | None, p_expert: float, data: Dataset
    ) -> np.ndarray:
        """Fly ``steps`` batch steps (the teacher's action with probability ``p_expert`` per
        env and step, the student's otherwise, plus the noise), labelling every
        ``keep_every``-th into ``data``; returns the count of episodes per outcome code
        (indexed by :class:`~asyncnav.spec.Outcome`). ``student`` may be None when
        ``p_expert`` is 1 (it never flies). The teacher labels from its lockstep twin's
        observation where there is one; the student flies the student's env."""
        cfg, rng = self.config, self.rng
        rho = cfg.noise_correlation
        outcomes = np.zeros(max(OUTCOME_CODES) + 1, dtype=np.int64)
        for step in range(steps):
            label = teacher.act(self.teacher_obs, self.teacher_env or self.env)
            action = label
            if p_expert < 1.0:
                use_expert = rng.random(cfg.num_envs) < p_expert
                action = np.where(use_expert[:, None], label, student.act(self.obs, self.env))
            if cfg.action_noise > 0:
                shock = rng.standard_normal(self.noise.shape)
                scale = self.noise_scale * self.speed_factor(self.obs["state"])
                self.noise = rho * self.noise + np.sqrt(1 - rho**2) * scale * shock
                action = np.clip(action + self.noise, -1.0, 1.0).astype(np.float32)
            if step % cfg.keep_every == 0:
                obs = self.obs
                data.add(
                    obs["image"],
                    obs["state"],
                    obs["aoi"][:, 0],
                    np.clip(label, -LABEL_LIMIT, LABEL_LIMIT),
                )
            self.obs, _, term, trunc, info = self.env.step(action)
            if self.teacher_env is None:
                self.teacher_obs = self.obs
            else:
                self.teacher_obs, _, t_term, _, t_info = self.teacher_env.step(action)
                if not (
                    np.array_equal(term, t_term)
                    and np.allclose(info["position"], t_info["position"], atol=1e-4)
                ):
                    raise RuntimeError("the teacher's env left the student's lockstep")
            ended = term | trunc
            np.add.at(outcomes, info["outcome"][ended], 1)
        return outcomes

    def close(self) -> None:
        self.env.close()
        if self.teacher_env is not None:
            self.teacher_env.close()
