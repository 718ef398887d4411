"""Refine an imitation student on its own flights with a clearance barrier (DAgger without labels).

The student fitted to the privileged planner (``asyncnav imitate``) collides where its
teacher would not, and every kind of *label* tried on its own states cost it precision
everywhere (BENCHMARKS.md): the planner's depend on prisms the image does not show, and the
:class:`~asyncnav.safety.SafetyShield`'s jump where a predicted path crosses its radius. This
stage uses no labels. Each round:

1. the current student flies bare (its Beta's mode) and its states are kept: every step whose
   command the shield at ``flag_radius`` would change, and one in ``keep`` of the others (the
   last ``ideal_rounds`` rounds fly a second time with ideal timing);
2. the student is fine-tuned on the latest ``pool_rounds`` rounds' states to minimise
   ``KL(anchor || student) + barrier_weight * penalty(student's mode) + goal_weight *
   goal_penalty(student's mode)``, where the anchor is the student before the first round,
   :func:`clearance_penalty` is a smooth version of the shield's test, so that its gradient
   moves the command continuously away from what the image shows, and :func:`goal_penalty`
   pays for closing in on a goal less than ``goal_zone`` away (the barrier alone left the
   students hovering 1-2 m short of it).

The penalty reads only what the policy reads (pseudo-image, state, AoI), with the shield's
forward model of the velocity tracking. The rounds matter: one fine-tune alone moves the
student to states it was never fitted on (at rest near prisms, or backing up) and it flies
worse there; fitted again on those states it flies better than the anchor. The defaults are
the recipe of the shipped policy file (its figures: BENCHMARKS.md). A round costs 4-6 min on
two cores, 6-7 with the ideal flight.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch
from torch.distributions import Beta, kl_divergence

from asyncnav.checkpoint import load_checkpoint, save_checkpoint
from asyncnav.envs.nav import ForestNavVectorEnv, control_ticks_per_step
from asyncnav.files import write_atomically
from asyncnav.geometry import quaternion_yaw_torch
from asyncnav.learning.config_files import config_from_dict, training_env
from asyncnav.learning.imitation.fit import beta_mode
from asyncnav.learning.work_dir import claim_work_dir
from asyncnav.models.policy import TEMPolicy
from asyncnav.pilots.learned import LearnedPilot
from asyncnav.safety import SafetyShield
from asyncnav.spec import STATE

#: Image columns whose nearest return lies within this of r_max are empty (as the Rust filter).
_EMPTY_TOLERANCE = 1e-3


def _scene(shield: SafetyShield, image: torch.Tensor, state: torch.Tensor, aoi: torch.Tensor):
    """Obstacle points (B, n_theta, 2) in the body frame moved by -v * AoI, their mask, v0
    (B, 2) and the band position (y - y_goal, sin yaw, cos yaw), in float64."""
    r = image[:, 0].double().min(dim=1).values
    valid = r < shield.r_max - _EMPTY_TOLERANCE
    theta = shield.theta_min + (torch.arange(r.shape[1], dtype=r.dtype) + 0.5) * shield.dtheta
    s = state.double()
    v0 = s[:, STATE.velocity][:, :2]
    moved = v0 * aoi.double().reshape(-1, 1)
    points = torch.stack([r * torch.cos(theta), r * torch.sin(theta)], -1) - moved[:, None, :]
    px, py, pz = s[:, STATE.goal_offset].unbind(-1)
    w, x, y, z = s[:, STATE.quaternion].unbind(-1)
    yaw = quaternion_yaw_torch(s[:, STATE.quaternion])
    goal_y = 2 * (x * y + w * z) * px + (1 - 2 * (x * x + z * z)) * py + 2 * (y * z - w * x) * pz
    return points, valid, v0, (-goal_y, torch.sin(yaw), torch.cos(yaw))


def _path(shield: SafetyShield, v0: torch.Tensor, command: torch.Tensor) -> torch.Tensor:
    """Predicted horizontal positions (B, steps, 2) under the shield's tracking model."""
    v, pos, out = v0, torch.zeros_like(v0), []
    for t in range(max(round(shield.horizon / shield.dt), 1)):
        if t * shield.dt >= shield.delay:
            acc = (command - v) / shield.tau
            norm = acc.norm(dim=-1, keepdim=True).clamp_min(1e-12)
            v = v + acc * torch.clamp(shield.a_max / norm, max=1.0) * shield.dt
        pos = pos + v * shield.dt
        out.append(pos)
    return torch.stack(out, 1)


def _clearances(shield: SafetyShield, action: torch.Tensor, scene):
    """(least distance to a point, least distance to the band's edges, path) per sample."""
    points, valid, v0, (lateral, sin_yaw, cos_yaw) = scene
    v_max = torch.tensor(shield.v_max[:2], dtype=torch.float64)
    path = _path(shield, v0, action[:, :2].double().clamp(-1, 1) * v_max)
    gap = ((path[:, :, None, :] - points[:, None, :, :]) ** 2).sum(-1).clamp_min(1e-12).sqrt()
    gap = torch.where(valid[:, None, :], gap, torch.full_like(gap, math.inf))
    point = gap.flatten(1).min(1).values
    if shield.half_width is None:
        wall = torch.full_like(point, math.inf)
    else:
        y = lateral[:, None] + sin_yaw[:, None] * path[..., 0] + cos_yaw[:, None] * path[..., 1]
        wall = (shield.half_width - y.abs()).min(1).values
    return point, wall, path


def path_clearance(
    shield: SafetyShield, action: torch.Tensor, image: torch.Tensor, state: torch.Tensor, aoi
) -> torch.Tensor:
    """The shield's clearance (B,) in m of the path each action (B, 3) in [-1, 1] would fly:
    the least distance to a return and to the band's edges. The shield passes an action
    exactly when this is at least its radius. Image (B, 1, n_phi, n_theta) in m, state (B, 17),
    aoi (B,) s."""
    point, wall, _ = _clearances(shield, action, _scene(shield, image, state, torch.as_tensor(aoi)))
    return torch.minimum(point, wall)


def clearance_penalty(
    shield: SafetyShield, action: torch.Tensor, image: torch.Tensor, state: torch.Tensor, aoi
) -> torch.Tensor:
    """Smooth penalty (B,): relu(radius - clearance)^2 in m^2, differentiable in ``action``.

    Its clearance also counts the vehicle's rear as a wall (x = 0 of the body frame), and a
    backward command pays relu(-forward)^2 in action units: the image sees only the front
    half, so a barrier without these learns to brake by backing into what it cannot see.
    """
    point, wall, path = _clearances(
        shield, action, _scene(shield, image, state, torch.as_tensor(aoi))
    )
    rear = path[..., 0].min(1).values + shield.radius
    least = torch.minimum(torch.minimum(point, wall), rear)
    return torch.relu(shield.radius - least) ** 2 + torch.relu(-action[:, 0].double()) ** 2


def goal_penalty(
    action: torch.Tensor,
    state: torch.Tensor,
    v_max: tuple[float, float, float],
    zone: float,
    speed: float,
) -> torch.Tensor:
    """Penalty (B,) relu(speed - u . e)^2 in (m/s)^2 on the states within ``zone`` m of the
    goal, 0 elsewhere: u is the commanded velocity (B, 3) in m/s (``action`` in [-1, 1] times
    ``v_max``) and e the unit goal offset, both in the body frame (``STATE.goal_offset``).

    Most of the refined students' timeouts hover at rest 1-2 m from the goal in an empty view
    (the episode ends only within its 1 m radius): the KL term holds them to the anchor's
    braking there, which the clearance barrier never touches. This term pays for closing in.
    """
    offset = state[:, STATE.goal_offset].double()
    dist = offset.norm(dim=-1)
    toward = (action.double() * action.new_tensor(v_max, dtype=torch.float64) * offset).sum(-1)
    toward = toward / dist.clamp_min(1e-6)
    return torch.where(dist < zone, torch.relu(speed - toward) ** 2, torch.zeros_like(dist))


@dataclass
class RefineConfig:
    """One refinement (module docstring). Radii in m, the learning rate per AdamW step."""

    #: Eight: with the goal term, an eighth round still gained on the selection worlds over
    #: seven (BENCHMARKS.md); with 256-env flights the eight take about 47 min on two cores.
    rounds: int = 8
    #: Flights per round: envs x steps control steps at 100 Hz with async 10 Hz perception,
    #: v_des drawn. 256 envs fly the 1.02 M steps in half the time 64 envs take (the policy's
    #: per-call overhead is shared): 40 s each, some four 20 m episodes.
    num_envs: int = 256
    steps: int = 4000
    #: The last this many rounds (all, if more) fly as much again with ideal timing (100 Hz
    #: perception, AoI 0), the Table I setting the async flights never show the student.
    ideal_rounds: int = 4
    v_des: tuple[float, float] = (1.75, 3.25)
    #: Timing of the flights ("async", "ideal" or "sync": the model's own), and extra
    #: ForestNav keyword arguments of every flight (a density range, the vehicle, the LiDAR).
    timing: str = "async"
    env: dict[str, Any] | None = None
    seed: int = 5000
    #: Which states are kept: those the shield at flag_radius would change, 1 in keep others.
    flag_radius: float = 0.45
    keep: int = 4
    #: The fine-tune of each round is on the states of the latest this many rounds (None: all).
    pool_rounds: int | None = 3
    gradient_steps: int = 3000
    learning_rate: float = 1e-5
    batch_size: int = 256
    barrier_weight: float = 300.0
    barrier_radius: float = 0.4
    #: Seconds of the constant-command path the barrier checks (None: the shield's 0.8 s).
    #: The policy acts again every 10 ms, so a long path forbids what the vehicle can fly: at
    #: 4 m/s the oracle's own commands break a 0.8 s barrier on 23-26 % of its steps (0.4 s:
    #: 0.8-1.4 %; 2.5 m/s: 0.7 % at 0.8 s), and a student held to it learns to slow.
    barrier_horizon: float | None = None
    #: Share of each batch drawn from states where the anchor's own mode breaks the barrier.
    unsafe_fraction: float = 0.3
    #: Within goal_zone m of the goal the student's mode pays goal_weight * relu(goal_speed -
    #: its speed toward the goal)^2 (:func:`goal_penalty`); goal_weight 0 turns it off.
    goal_weight: float = 30.0
    goal_zone: float = 3.0
    goal_speed: float = 1.0

    def env_steps(self) -> int:
        """Env steps the refinement flies, over all rounds and timings, in control ticks (a sync
        step is a decision of a perception period's ticks), as imitation counts them."""
        ticks = control_ticks_per_step({**(self.env or {}), "timing": self.timing})
        ideal = min(self.ideal_rounds, self.rounds)
        return (self.rounds * ticks + ideal) * self.num_envs * self.steps

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RefineConfig:
        return config_from_dict(cls, data, "refine")

    def __post_init__(self) -> None:
        positive = ("rounds", "num_envs", "steps", "keep", "gradient_steps", "batch_size")
        bad = [name for name in positive if getattr(self, name) < 1]
        if self.pool_rounds is not None and self.pool_rounds < 1:
            bad.append("pool_rounds")
        if self.ideal_rounds < 0:
            bad.append("ideal_rounds")
        if self.goal_weight < 0 or self.goal_zone <= 0 or self.goal_speed < 0:
            bad.append("goal_weight, goal_zone, goal_speed")
        if self.timing not in ("async", "ideal", "sync"):
            bad.append("timing (async, ideal or sync)")
        if self.barrier_horizon is not None and not self.barrier_horizon > 0:
            bad.append("barrier_horizon")
        if bad or not 0.0 <= self.unsafe_fraction < 1.0 or self.learning_rate <= 0:
            raise ValueError(
                f"RefineConfig: {', '.join(bad) or 'values'} out of range (counts >= 1, "
                "ideal_rounds >= 0, 0 <= unsafe_fraction < 1, learning_rate > 0, "
                "barrier_horizon > 0 or None, "
                f"goal_weight >= 0, goal_zone > 0, goal_speed >= 0); got {self}"
            )


@torch.no_grad()
def collect_states(
    policy: TEMPolicy, config: RefineConfig, seed: int, timing: str | None = None
) -> dict[str, np.ndarray]:
    """Fly ``policy``'s mode bare (a :class:`~asyncnav.pilots.LearnedPilot`: its CNN run once
    per perception frame) and keep its observations (image float16, state, aoi): those whose
    command a shield at ``config.flag_radius`` would change, and one in ``config.keep`` of the
    others at random. ``timing`` (None: ``config.timing``) sets the flights' timing."""
    timing = timing or config.timing
    rng = np.random.default_rng(seed)
    env = ForestNavVectorEnv(
        config.num_envs,
        seed=seed,
        **{**training_env(config.env), "timing": timing, "v_des": config.v_des},
    )
    flag = dataclasses.replace(SafetyShield(), radius=config.flag_radius).for_env(env)
    pilot = LearnedPilot(policy)
    obs, _ = env.reset(seed=seed)
    kept: dict[str, list[np.ndarray]] = {"image": [], "state": [], "aoi": []}
    for _ in range(config.steps):
        action = pilot.act(obs, env)
        _, changed = flag.filter(action, obs["image"], obs["state"], obs["aoi"])
        keep = changed | (rng.random(config.num_envs) < 1.0 / config.keep)
        kept["image"].append(obs["image"][keep].astype(np.float16))
        kept["state"].append(obs["state"][keep])
        kept["aoi"].append(obs["aoi"][keep, 0])
        obs, _, _, _, _ = env.step(action)
    return {k: np.concatenate(v) for k, v in kept.items()}


class AnchorTargets(NamedTuple):
    """What the fine-tune needs of the anchor on each state: its Beta's parameters (N, 3)
    and whether its mode comes within the barrier's radius (N,) bool."""

    alpha: torch.Tensor
    beta: torch.Tensor
    unsafe: np.ndarray

    @staticmethod
    def concat(parts: list[AnchorTargets]) -> AnchorTargets:
        """The targets of several rounds' states, in order, joined in one copy."""
        return AnchorTargets(
            torch.cat([p.alpha for p in parts]),
            torch.cat([p.beta for p in parts]),
            np.concatenate([p.unsafe for p in parts]),
        )


def anchor_targets(
    anchor: TEMPolicy,
    data: dict[str, np.ndarray],
    config: RefineConfig,
    shield: SafetyShield | None = None,
) -> AnchorTargets:
    """The anchor's targets on ``data`` (image, state, aoi arrays). The anchor never changes,
    so :func:`refine` computes them once per round's states rather than once per fine-tune."""
    barrier = barrier_shield(config, shield)
    alpha, beta, unsafe = [], [], []
    with torch.no_grad():
        for i in range(0, len(data["aoi"]), 4096):
            image = torch.from_numpy(data["image"][i : i + 4096]).float()
            state = torch.from_numpy(data["state"][i : i + 4096])
            aoi = torch.from_numpy(data["aoi"][i : i + 4096])
            dist, _ = anchor(anchor.encode(image), state, aoi)
            alpha.append(dist.concentration1)
            beta.append(dist.concentration0)
            clear = path_clearance(barrier, beta_mode(dist), image, state, aoi)
            unsafe.append(clear < barrier.radius)
    return AnchorTargets(torch.cat(alpha), torch.cat(beta), torch.cat(unsafe).numpy())


def barrier_shield(config: RefineConfig, shield: SafetyShield | None = None) -> SafetyShield:
    """The shield (``shield``, None: the default one) whose test the barrier smooths, at
    ``config``'s radius and horizon."""
    barrier = dataclasses.replace(shield or SafetyShield(), radius=config.barrier_radius)
    if config.barrier_horizon is not None:
        barrier = dataclasses.replace(barrier, horizon=config.barrier_horizon)
    return barrier


def fine_tune(
    policy: TEMPolicy,
    anchor: TEMPolicy,
    data: dict[str, np.ndarray],
    config: RefineConfig,
    *,
    seed: int = 0,
    shield: SafetyShield | None = None,
    targets: AnchorTargets | None = None,
    log=print,
) -> list[dict[str, float]]:
    """Fine-tune ``policy`` in place on ``data`` (image, state, aoi arrays) to minimise
    KL(anchor || policy) + barrier_weight * clearance_penalty(policy's mode) + goal_weight *
    goal_penalty(policy's mode); AdamW with the learning rate decayed to zero on a cosine.
    Non-finite losses are skipped. Returns the mean KL and penalties of every 500 steps.
    ``targets``: the anchor's on ``data``, when already computed (:func:`anchor_targets`)."""
    barrier = barrier_shield(config, shield)
    if targets is None:
        targets = anchor_targets(anchor, data, config, shield)
    alpha, beta, unsafe = targets
    unsafe_idx, safe_idx = np.flatnonzero(unsafe), np.flatnonzero(~unsafe)
    n_unsafe = round(config.unsafe_fraction * config.batch_size) if len(unsafe_idx) else 0
    if len(safe_idx) == 0:
        n_unsafe = config.batch_size
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    images, states, aois = (torch.from_numpy(data[k]) for k in ("image", "state", "aoi"))
    policy.train()
    optimizer = torch.optim.AdamW(policy.parameters(), lr=config.learning_rate)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=config.gradient_steps)
    history, window = [], []
    for step in range(config.gradient_steps):
        idx = np.concatenate(
            [rng.choice(unsafe_idx, n_unsafe), rng.choice(safe_idx, config.batch_size - n_unsafe)]
        )
        idx = torch.from_numpy(idx)
        image, state, aoi = images[idx].float(), states[idx], aois[idx]
        dist, _ = policy(policy.encode(image), state, aoi)
        mode = beta_mode(dist)
        kl = kl_divergence(Beta(alpha[idx], beta[idx]), dist).sum(-1).mean()
        penalty = clearance_penalty(barrier, mode, image, state, aoi).float().mean()
        goal = goal_penalty(mode, state, barrier.v_max, config.goal_zone, config.goal_speed)
        goal = goal.float().mean()
        loss = kl + config.barrier_weight * penalty + config.goal_weight * goal
        if torch.isfinite(loss):
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(policy.parameters(), 5.0)
            optimizer.step()
            window.append([float(t.detach()) for t in (kl, penalty, goal)])
        schedule.step()
        if (step + 1) % 500 == 0 or step + 1 == config.gradient_steps:
            kl_mean, pen_mean, goal_mean = np.mean(window, 0) if window else [math.nan] * 3
            history.append(
                {"step": step + 1, "kl": kl_mean, "penalty": pen_mean, "goal": goal_mean}
            )
            log(
                f"refine: step {step + 1}: KL {kl_mean:.3f}, penalty {pen_mean:.5f}, "
                f"goal {goal_mean:.4f}"
            )
            window = []
    policy.eval()
    return history


def refine(
    policy: TEMPolicy,
    config: RefineConfig,
    *,
    log=print,
    work_dir: str | Path | None = None,
) -> TEMPolicy:
    """Run ``config.rounds`` rounds (module docstring) from ``policy``; returns the refined
    copy, the input untouched. Round k (from 0) flies seed ``config.seed + 1000 k`` async
    and, among the last ``ideal_rounds``, ``config.seed + 1000 k + 500`` ideal.

    With ``work_dir`` each finished round leaves its states and the student there, and the
    same call on the same directory resumes after the last finished round (a round stopped
    midway is run again); a directory of another config or another starting policy is
    refused. It holds every round's states (about 1.6 kB each, some 0.5 GB a flight):
    delete it once the policy is saved."""
    anchor, student = policy, copy.deepcopy(policy)
    # The states and anchor targets of the rounds the next fine-tune pools, oldest first.
    rounds: list[tuple[dict[str, np.ndarray], AnchorTargets]] = []
    finished = 0
    if work_dir is not None:
        work_dir = Path(work_dir)
        claim = {**dataclasses.asdict(config), "anchor_sha256": _weights_digest(policy)}
        claim_work_dir(work_dir, claim)
        finished, rounds = _finished_rounds(work_dir, student, config)
        if finished:
            log(f"refine: resumed after round {finished} from {work_dir}")
    for k in range(finished, config.rounds):
        started = time.monotonic()
        timings = [config.timing] + ["ideal"] * (k >= config.rounds - config.ideal_rounds)
        flights = [
            collect_states(student, config, config.seed + 1000 * k + 500 * i, timing)
            for i, timing in enumerate(timings)
        ]
        flown = {key: np.concatenate([f[key] for f in flights]) for key in flights[0]}
        rounds.append((flown, anchor_targets(anchor, flown, config)))
        if config.pool_rounds:
            rounds = rounds[-config.pool_rounds :]
        data = {key: np.concatenate([r[0][key] for r in rounds]) for key in flown}
        targets = AnchorTargets.concat([r[1] for r in rounds])
        log(f"refine: round {k + 1}: {len(flown['aoi'])} states kept, {len(data['aoi'])} in all")
        fine_tune(student, anchor, data, config, seed=k, targets=targets, log=log)
        if work_dir is not None:
            _save_round(work_dir, k, rounds[-1], student)
        log(f"refine: round {k + 1} took {time.monotonic() - started:.0f} s")
    return student


def _weights_digest(policy: TEMPolicy) -> str:
    digest = hashlib.sha256()
    for name, tensor in sorted(policy.state_dict().items()):
        digest.update(name.encode())
        digest.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return digest.hexdigest()


def _round_paths(work_dir: Path, k: int) -> tuple[Path, Path]:
    return work_dir / f"round{k + 1}_states.npz", work_dir / f"round{k + 1}_student.ckpt"


def _save_round(work_dir: Path, k: int, flown, student: TEMPolicy) -> None:
    """The round's states and targets, then the student: the student's file marks the round
    finished, and both are written atomically."""
    states_path, student_path = _round_paths(work_dir, k)
    data, targets = flown
    arrays = dict(data, alpha=targets.alpha.numpy(), beta=targets.beta.numpy())
    arrays["unsafe"] = targets.unsafe
    write_atomically(states_path, lambda f: np.savez(f, **arrays))
    save_checkpoint(student_path, {"model": student.state_dict(), "round": k + 1})


def _finished_rounds(work_dir: Path, student: TEMPolicy, config: RefineConfig):
    """How many rounds ``work_dir`` holds finished, and the states and targets of those of
    them the next fine-tune pools; the student is loaded with the last one's weights."""
    finished = 0
    while finished < config.rounds and all(p.is_file() for p in _round_paths(work_dir, finished)):
        finished += 1
    first = max(finished - config.pool_rounds, 0) if config.pool_rounds else 0
    rounds = []
    for k in range(first, finished):
        with np.load(_round_paths(work_dir, k)[0]) as f:
            data = {key: f[key] for key in ("image", "state", "aoi")}
            targets = AnchorTargets(
                torch.from_numpy(f["alpha"]), torch.from_numpy(f["beta"]), f["unsafe"]
            )
        rounds.append((data, targets))
    if finished:
        student.load_state_dict(load_checkpoint(_round_paths(work_dir, finished - 1)[1])["model"])
    return finished, rounds
