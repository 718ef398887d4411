"""The settings of one imitation run (DAgger or DART) and their validation."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from asyncnav.learning.config_files import config_from_dict
from asyncnav.models.policy import CNN_CHANNELS
from asyncnav.tem import TEM_FREQUENCY, is_frequency


@dataclass
class ImitationConfig:
    """One imitation run (DAgger, or DART: see ``action_noise``). ``env`` holds extra ForestNav
    keyword arguments."""

    seed: int = 0
    num_envs: int = 64
    iterations: int = 12
    steps_per_iteration: int = 400
    keep_every: int = 2
    expert_decay: float = 0.5
    gradient_steps: int = 400
    #: Gradient steps of a last fit over the whole data set after the last iteration, the
    #: learning rate decayed from ``learning_rate`` to zero on a cosine (0: none). Under DART
    #: the data do not depend on the student, so this is where most fitting can go.
    final_gradient_steps: int = 0
    batch_size: int = 256
    learning_rate: float = 1e-3
    #: Weight of the squared error between the Beta's mode (the action flown at evaluation)
    #: and the label, added to the negative log-likelihood.
    mode_loss_weight: float = 0.0
    #: Train on each sample or its mirror image (y -> -y) at random: the task is symmetric.
    mirror: bool = True
    #: Noise injection (DART, Laskey et al. 2017): the action flown is the chosen one plus a
    #: per-env noise process whose standard deviation (action units) is spread evenly over
    #: the envs from 0 to ``action_noise``; its step-to-step correlation is
    #: ``noise_correlation`` (0.95 at 100 Hz: about 0.2 s). The labels stay clean, so the
    #: data shows the teacher recovering from the deviations a student makes.
    action_noise: float = 0.0
    noise_correlation: float = 0.95
    #: Above this desired speed (m/s) an env's noise std shrinks as (this / v_des)^2 (None:
    #: never). The teacher at 4 m/s and 0.3 /m^2 reaches 88 % of goals under noise 0.05, 55 %
    #: under 0.1 and 10 % under 0.2: fixed noise fills the fast data with crashes.
    noise_reference_speed: float | None = None
    timing: str = "ideal"
    #: "planner": the privileged :class:`~asyncnav.pilots.ForestPlanner` (true world and
    #: position); "kinodynamic": the privileged
    #: :class:`~asyncnav.pilots.KinodynamicPlanner` (true world and position, a trajectory
    #: within the vehicle's limits); "gap": the :class:`~asyncnav.pilots.GapFollower` (the
    #: student's own observation).
    teacher: str = "planner"
    #: Keyword arguments of the teacher's class (for example the planner's ``margin``).
    teacher_options: dict[str, Any] | None = None
    #: Timing of a second env that flies in lockstep and whose observation the pilot labels
    #: from (None: the student's env): "ideal" under an "async" student makes the pilot a
    #: privileged teacher that sees the current frame while the student sees the stale one.
    teacher_timing: str | None = None
    #: A policy file whose weights start the student (for example an ideal-timing student).
    init_policy: str | None = None
    use_tem: bool = True
    #: The TEM code's phase rate, rad/s (asyncnav.tem; the paper's 1).
    tem_frequency: float = TEM_FREQUENCY
    hidden_dims: tuple[int, ...] = (256, 256)
    cnn_channels: tuple[int, int, int] = CNN_CHANNELS
    #: Frame of the goal offset and velocity the network sees (models.policy.FEATURE_FRAMES).
    feature_frame: str = "heading"
    torch_threads: int = 2
    #: Processes that fly the data in parallel (one core each). Worker k flies its own
    #: ``num_envs`` envs with seed ``seed + k``; the data sets are joined in worker order.
    #: Only for DART with no per-iteration fitting (``expert_decay`` 1, ``gradient_steps``
    #: 0, ``final_gradient_steps`` > 0): then the student never flies and is fitted once every
    #: flight is in. More workers means more data (each flies ``num_envs``), not only speed.
    #: Workers are spawned processes: a script that calls :func:`imitate` with them needs the
    #: ``if __name__ == "__main__":`` guard. At most one worker per core runs at a time (the
    #: others wait their turn). Memory: a worker holds about twice its data while it saves it
    #: (768,000 samples: about 2.4 GB), then the main process the joined copy (8 x 768,000
    #: samples, the earlier grid recipe's: about 10.6 GB; the shipped recipe joins 1.84 M).
    collect_workers: int = 1
    env: dict[str, Any] | None = None

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ImitationConfig:
        return config_from_dict(cls, data, "imitation")

    def method(self) -> str:
        """The recipe's name: DART when the teacher always flies with noise, else DAgger."""
        return "DART" if self.expert_decay == 1.0 and self.action_noise > 0 else "DAgger"

    def validate(self) -> None:
        rules = {
            "num_envs >= 1": self.num_envs >= 1,
            "iterations >= 1": self.iterations >= 1,
            "steps_per_iteration >= 1": self.steps_per_iteration >= 1,
            "keep_every >= 1": self.keep_every >= 1,
            "0 <= expert_decay <= 1": 0 <= self.expert_decay <= 1,
            "gradient_steps >= 0": self.gradient_steps >= 0,
            "final_gradient_steps >= 0": self.final_gradient_steps >= 0,
            "batch_size >= 1": self.batch_size >= 1,
            "learning_rate > 0": self.learning_rate > 0,
            "mode_loss_weight >= 0": self.mode_loss_weight >= 0,
            "tem_frequency finite and > 0": is_frequency(self.tem_frequency),
            "action_noise >= 0": self.action_noise >= 0,
            "0 <= noise_correlation < 1": 0 <= self.noise_correlation < 1,
            "noise_reference_speed None or > 0": (
                self.noise_reference_speed is None or self.noise_reference_speed > 0
            ),
            "timing in ideal/async/sync": self.timing in ("ideal", "async", "sync"),
            "teacher_timing in None/ideal/async": self.teacher_timing in (None, "ideal", "async"),
            "teacher in planner/kinodynamic/gap": self.teacher in ("planner", "kinodynamic", "gap"),
            "collect_workers >= 1": self.collect_workers >= 1,
            "collect_workers > 1 needs expert_decay 1, gradient_steps 0, final_gradient_steps"
            " > 0": (
                self.collect_workers == 1
                or (
                    self.expert_decay == 1
                    and self.gradient_steps == 0
                    and self.final_gradient_steps > 0
                )
            ),
        }
        bad = [rule for rule, ok in rules.items() if not ok]
        if bad:
            raise ValueError(f"invalid imitation config: {', '.join(bad)}")
