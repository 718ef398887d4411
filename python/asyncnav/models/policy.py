"""The paper's network (Section III-D): CNN(image) -> z, TEM(AoI), shared MLP, Beta actor, critic.

The CNN is a separate method (:meth:`TEMPolicy.encode`) because it is the expensive part on a
CPU: a rollout runs it once per perception frame and reuses z for the control steps that share
the frame, exactly what the deployed asynchronous policy does.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.distributions import Beta

from asyncnav.geometry import heading_matrix_torch, quaternion_matrix_torch
from asyncnav.spec import DEFAULT_GRID, IMAGE_SHAPE, POINT_ACTIONS, STATE, STATE_DIM
from asyncnav.tem import AOI_RESOLUTION_S, TEM_DIM, TEM_FREQUENCY, check_frequency

#: Channel widths of the CNN's three convolutions (the small, PPO-friendly default).
CNN_CHANNELS = (8, 16, 32)

#: Added after softplus + 1 so that alpha, beta > 1 strictly: a unimodal Beta (no U shape).
BETA_EPSILON = 1e-6


class _ExpELUFunction(torch.autograd.Function):
    """ELU's value and gradient from ``exp``: the gradient reuses the output,
    d/dx = 1 for x > 0 and y + 1 = e^x otherwise."""

    @staticmethod
    def forward(ctx, x: torch.Tensor) -> torch.Tensor:
        y = _exp_elu(x)
        ctx.save_for_backward(y)
        return y

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:
        (y,) = ctx.saved_tensors
        return grad * y.clamp_max(0.0).add_(1.0)


def _exp_elu(x: torch.Tensor) -> torch.Tensor:
    return torch.exp(x.clamp_max(0.0)).sub_(1.0).add_(x.clamp_min(0.0))


class ELU(nn.Module):
    """ELU (alpha 1), the network's activation: ``nn.ELU``'s numbers to 6e-8, computed from a
    vectorised ``exp`` instead of ``expm1``, which torch's CPU kernel evaluates an element at
    a time: 7x faster forward, and with it the CNN and the PPO update (BENCHMARKS.md). Export
    and compilation see ``nn.functional.elu``. No parameters: state dicts are ``nn.ELU``'s."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if torch.onnx.is_in_onnx_export() or torch.compiler.is_compiling():
            return nn.functional.elu(x)
        if x.requires_grad and torch.is_grad_enabled():
            return _ExpELUFunction.apply(x)
        return _exp_elu(x)


def temporal_encoding_torch(aoi: torch.Tensor, frequency: float = TEM_FREQUENCY) -> torch.Tensor:
    """:func:`asyncnav.temporal_encoding` in torch: aoi (..., ) seconds -> (..., 4), at phase
    rate ``frequency`` rad/s (the paper's 1)."""
    t = frequency * (torch.round(aoi / AOI_RESOLUTION_S) * AOI_RESOLUTION_S)
    return torch.stack([torch.sin(t), torch.cos(t), torch.sin(t / 100), torch.cos(t / 100)], -1)


class PerceptionCNN(nn.Module):
    """Pseudo-image (B, 1, n_phi, n_theta) of ranges in metres -> feature z (B, feature_dim).

    Ranges are scaled by 1 / r_max first so that the input lies in (0, 1].
    """

    def __init__(
        self,
        image_shape=IMAGE_SHAPE,
        feature_dim: int = 32,
        r_max: float = DEFAULT_GRID.r_max,
        channels: tuple[int, int, int] = CNN_CHANNELS,
    ):
        super().__init__()
        if r_max <= 0:
            raise ValueError(f"r_max must be > 0, got {r_max}")
        if len(channels) != 3 or min(channels) < 1:
            raise ValueError(f"channels must be three positive widths, got {channels}")
        self.image_shape = tuple(image_shape)
        self.input_scale = 1.0 / r_max
        c1, c2, c3 = (int(c) for c in channels)
        self.channels = (c1, c2, c3)
        # Small by default: on a CPU the CNN's backward pass bounds PPO's throughput. Striding
        # the azimuth at once (60 -> 30 columns) and 8/16/32 channels cost about 0.3 M
        # multiply-adds per image, a ninth of a 16/32/32 stack at full resolution.
        self.conv = nn.Sequential(
            nn.Conv2d(self.image_shape[0], c1, kernel_size=3, stride=(1, 2), padding=1),
            ELU(),
            nn.Conv2d(c1, c2, kernel_size=3, stride=2, padding=1),
            ELU(),
            nn.Conv2d(c2, c3, kernel_size=3, stride=2, padding=1),
            ELU(),
            nn.Flatten(),
        )
        with torch.no_grad():
            flat = self.conv(torch.zeros(1, *self.image_shape)).shape[1]
        self.head = nn.Sequential(nn.Linear(flat, feature_dim), ELU())
        self.feature_dim = feature_dim

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        if tuple(image.shape[1:]) != self.image_shape:
            raise ValueError(
                f"image must be (B, {', '.join(map(str, self.image_shape))}), "
                f"got {tuple(image.shape)}"
            )
        return self.head(self.conv(image * self.input_scale))


class BetaActionHead(nn.Module):
    """Hidden features -> a Beta distribution per action dimension, actions in [-1, 1].

    alpha, beta = 1 + softplus(.) + 1e-6 > 1, so every marginal is unimodal.
    """

    def __init__(self, hidden_dim: int, action_dim: int):
        super().__init__()
        self.linear = nn.Linear(hidden_dim, 2 * action_dim)
        self.action_dim = action_dim

    def concentrations(self, hidden: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(alpha, beta), each (..., action_dim), both > 1."""
        alpha, beta = (nn.functional.softplus(self.linear(hidden)) + 1.0 + BETA_EPSILON).chunk(
            2, dim=-1
        )
        return alpha, beta

    def forward(self, hidden: torch.Tensor) -> Beta:
        return Beta(*self.concentrations(hidden))

    @staticmethod
    def mode(alpha: torch.Tensor, beta: torch.Tensor) -> torch.Tensor:
        """The Beta's mode (alpha - 1) / (alpha + beta - 2) in (0, 1), defined since both
        exceed 1."""
        return (alpha - 1) / (alpha + beta - 2)

    @staticmethod
    def mean(alpha: torch.Tensor, beta: torch.Tensor) -> torch.Tensor:
        """The Beta's mean alpha / (alpha + beta) in (0, 1)."""
        return alpha / (alpha + beta)

    @staticmethod
    def to_action(unit: torch.Tensor) -> torch.Tensor:
        """Beta sample in (0, 1) -> action in (-1, 1)."""
        return 2.0 * unit - 1.0

    @staticmethod
    def log_prob(dist: Beta, action: torch.Tensor) -> torch.Tensor:
        """Log density of actions in [-1, 1] (summed over dimensions), including the Jacobian
        of the affine map: log p(a) = log p_beta((a + 1) / 2) - log 2 per dimension."""
        unit = ((action + 1.0) / 2.0).clamp(1e-6, 1.0 - 1e-6)
        return (dist.log_prob(unit) - torch.log(torch.tensor(2.0))).sum(-1)


#: Distance to the goal beyond which the policy sees only its direction, m.
GOAL_DISTANCE_SCALE = 10.0
#: Divisor of each state quantity but the goal offset, bringing it to order one (velocity and
#: desired speed m/s, angular velocity rad/s).
STATE_SCALES = {
    "quaternion": 1.0,
    "velocity": 4.0,
    "angular_velocity": 2.0,
    "previous_action": 1.0,
    "desired_speed": 4.0,
}
#: The divisors per entry, in the order :func:`state_features` lays the quantities out.
_STATE_SCALES = tuple(
    STATE_SCALES[name]
    for name, s in STATE.items()
    if name != "goal_offset"
    for _ in range(s.start, s.stop)
)


#: Frames the policy can see the goal offset and the velocity in: "body" (as the env gives
#: them; policy files written before the choice existed), "heading" (yaw only, the frame of
#: the action) or "heading_offset" (heading, plus the goal offset in the world frame in
#: metres, scaled by :data:`WORLD_OFFSET_SCALES`: how far the flight is from the goal's y is
#: how far it is from the flight area's edges, which the clipped direction cannot tell
#: beyond 10 m).
FEATURE_FRAMES = ("body", "heading", "heading_offset")
#: Divisors of the world-frame goal offset (x, y) of ``"heading_offset"``, m: the default
#: task's length and flight-area half-width. The scaled values are clipped to +-2.
WORLD_OFFSET_SCALES = (20.0, 5.0)


def feature_width(frame: str) -> int:
    """Length of :func:`state_features`' output for ``frame``."""
    return STATE_DIM + 1 + (2 if frame == "heading_offset" else 0)


def body_to_heading(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Body-frame vectors v (..., 3) in the heading frame (x forward, y left, z up, rotated by
    yaw only) of attitudes q (..., 4) (w x y z, world-from-body): R_z(-yaw) R(q) v."""
    heading = heading_matrix_torch(quaternion_matrix_torch(q))
    return (heading @ v[..., None])[..., 0]


def state_features(state: torch.Tensor, frame: str = "body") -> torch.Tensor:
    """The env's state (B, 17) -> network input (B, :func:`feature_width`: 18, or 20 for
    ``"heading_offset"``): the goal offset p_rel becomes its unit direction plus
    min(|p_rel|, 10 m) / 10 m, and the other entries are scaled to order one. With
    ``frame="heading"`` (or ``"heading_offset"``) the offset and the velocity are first rotated
    out of the tilted body frame into the heading frame; ``"heading_offset"`` appends the
    world-frame goal offset (x, y) / :data:`WORLD_OFFSET_SCALES`, clipped to +-2.

    A raw offset of up to 20 m beside unit-sized entries slowed learning; the direction is what
    steering needs and the clipped distance what braking near the goal needs. In the body frame
    a 10 deg pitch swings the z of a goal 20 m away by 3.5 m and a roll moves its bearing: the
    network had to undo the tilt from the quaternion before it could steer.
    """
    if frame not in FEATURE_FRAMES:
        raise ValueError(f"frame must be one of {FEATURE_FRAMES}, got {frame!r}")
    p_body, q = state[..., STATE.goal_offset], state[..., STATE.quaternion]
    v_body = state[..., STATE.velocity]
    if frame == "body":
        p_rel, velocity = p_body, v_body
    else:
        # One rotation matrix per state moves the offset and the velocity together.
        r = quaternion_matrix_torch(q)
        moved = heading_matrix_torch(r) @ torch.stack([p_body, v_body], dim=-1)
        p_rel, velocity = moved[..., 0], moved[..., 1]
    # Every quantity but the goal offset, in the state's order, the velocity in the chosen frame.
    pieces = []
    for name, part in STATE.items():
        if name == "velocity":
            pieces.append(velocity)
        elif name != "goal_offset":
            pieces.append(state[..., part])
    rest = torch.cat(pieces, dim=-1)
    dist = p_rel.norm(dim=-1, keepdim=True)
    direction = p_rel / dist.clamp_min(1e-6)
    near = (dist / GOAL_DISTANCE_SCALE).clamp_max(1.0)
    scales = rest.new_tensor(_STATE_SCALES)
    parts = [direction, near, rest / scales]
    if frame == "heading_offset":
        offset = (r[..., :2, :] @ p_body[..., None])[..., 0]
        parts.append((offset / rest.new_tensor(WORLD_OFFSET_SCALES)).clamp(-2.0, 2.0))
    return torch.cat(parts, dim=-1)


class TEMPolicy(nn.Module):
    """Actor-critic over [z, state, TEM(AoI)] (paper Eq. state vector).

    state: (B, state_dim) = [p_rel (3, body), q (4, w x y z), v (3, body), omega (3, body),
    a_prev (3), v_des (1)] = 17, the env's layout (:data:`asyncnav.spec.STATE`; see
    :func:`state_features`); aoi: (B,) or
    (B, 1) seconds. ``use_tem=False`` is the paper's ablation: the AoI is not an input at all.
    ``tem_frequency`` (rad/s) is the TEM code's phase rate (:mod:`asyncnav.tem`; the paper's 1).
    ``default_point_action`` is the point action it flies unless told otherwise ("mode" or
    "mean", :meth:`point_action`): the mode for a Beta fitted by imitation, the mean for one
    trained by PPO, whose samples it was trained to fly. Policy files record it.
    """

    def __init__(
        self,
        *,
        image_shape=IMAGE_SHAPE,
        action_dim: int = 3,
        feature_dim: int = 32,
        hidden_dims=(256, 256),
        use_tem: bool = True,
        r_max: float = DEFAULT_GRID.r_max,
        cnn_channels: tuple[int, int, int] = CNN_CHANNELS,
        feature_frame: str = "heading",
        tem_frequency: float = TEM_FREQUENCY,
        default_point_action: str = "mode",
    ):
        super().__init__()
        self.tem_frequency = check_frequency(tem_frequency)
        if default_point_action not in POINT_ACTIONS:
            raise ValueError(
                f"default_point_action must be one of {POINT_ACTIONS}, got {default_point_action!r}"
            )
        self.default_point_action = default_point_action
        if feature_frame not in FEATURE_FRAMES:
            raise ValueError(
                f"feature_frame must be one of {FEATURE_FRAMES}, got {feature_frame!r}"
            )
        self.feature_frame = feature_frame
        self.cnn = PerceptionCNN(image_shape, feature_dim, r_max, tuple(cnn_channels))
        self.use_tem = use_tem
        self.state_dim = STATE_DIM
        layers: list[nn.Module] = []
        width = feature_dim + feature_width(feature_frame) + (TEM_DIM if use_tem else 0)
        for h in hidden_dims:
            layers += [nn.Linear(width, h), ELU()]
            width = h
        self.trunk = nn.Sequential(*layers)
        self.actor = BetaActionHead(width, action_dim)
        self.critic = nn.Linear(width, 1)

    def encode(self, image: torch.Tensor) -> torch.Tensor:
        """Perception feature z (B, feature_dim) of images (B, 1, n_phi, n_theta)."""
        return self.cnn(image)

    def hidden(self, z: torch.Tensor, state: torch.Tensor, aoi: torch.Tensor) -> torch.Tensor:
        if state.shape[-1] != self.state_dim:
            raise ValueError(f"state must be (B, {self.state_dim}), got {tuple(state.shape)}")
        parts = [z, state_features(state, self.feature_frame)]
        if self.use_tem:
            code = temporal_encoding_torch(aoi.reshape(-1), self.tem_frequency)
            parts.append(code.to(z.dtype))
        return self.trunk(torch.cat(parts, dim=-1))

    def forward(
        self, z: torch.Tensor, state: torch.Tensor, aoi: torch.Tensor
    ) -> tuple[Beta, torch.Tensor]:
        """(action distribution over the unit box, value (B,)) from a feature z."""
        h = self.hidden(z, state, aoi)
        return self.actor(h), self.critic(h).squeeze(-1)

    @torch.no_grad()
    def act(
        self, z: torch.Tensor, state: torch.Tensor, aoi: torch.Tensor, deterministic: bool = False
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(action in [-1, 1] (B, action_dim), its log-probability (B,), value (B,)).

        ``deterministic`` takes the Beta's mode (alpha - 1) / (alpha + beta - 2), defined since
        both exceed 1.
        """
        dist, value = self(z, state, aoi)
        if deterministic:
            unit = BetaActionHead.mode(dist.concentration1, dist.concentration0)
        else:
            unit = dist.sample()
        action = BetaActionHead.to_action(unit)
        return action, BetaActionHead.log_prob(dist, action), value

    @torch.inference_mode()
    def mode_action(self, z: torch.Tensor, state: torch.Tensor, aoi: torch.Tensor) -> torch.Tensor:
        """The deterministic action (B, action_dim) in [-1, 1] (the Beta's mode), the same
        numbers as ``act(..., deterministic=True)[0]`` without the distribution object, the
        log-probability or the critic: the evaluation's and the flight's hot path."""
        return self.point_action(z, state, aoi, "mode")

    @torch.inference_mode()
    def point_action(
        self, z: torch.Tensor, state: torch.Tensor, aoi: torch.Tensor, statistic: str = "mode"
    ) -> torch.Tensor:
        """One action (B, action_dim) in [-1, 1] per state, the Beta's ``statistic``: "mode"
        (what :meth:`mode_action` flies) or "mean". A policy trained by PPO acts by samples
        from broad, skewed Betas, whose modes lie far beyond their means; its mean is the point
        action nearer what it was trained to do. Pilots and exports fly
        :attr:`default_point_action`."""
        if statistic not in POINT_ACTIONS:
            raise ValueError(f"statistic must be one of {POINT_ACTIONS}, got {statistic!r}")
        alpha, beta = self.actor.concentrations(self.hidden(z, state, aoi))
        unit = getattr(BetaActionHead, statistic)(alpha, beta)
        return BetaActionHead.to_action(unit)
