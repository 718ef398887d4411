"""A run-time safety filter that reads only what the policy reads.

A learnt student collides where its teacher would not: its failures are imitation error, and
most are visible in its own pseudo-image a few hundred milliseconds before they happen.
:class:`SafetyShield` sits between the policy and the low-level controller, as a deployment
would put it on the vehicle:

1. The latest pseudo-image becomes one 2-D obstacle point per azimuth column (the nearest
   return over the rows; the forest's prisms are vertical), moved by ``-v * AoI`` for the
   vehicle's own motion since the frame was taken.
2. A forward model of the velocity tracking (dead time, then a first-order approach to the
   command with the acceleration norm capped; fitted to the simulator's Lee controller, within
   0.15-0.2 m over 0.8 s) predicts the horizontal path the command would fly over ``horizon``
   (sampled every ``dt``: round(horizon / dt) positions).
3. If that path keeps ``radius`` from every point (and ``radius`` inside the flight band's
   edges, when its half width is given), the policy's action passes unchanged, bit for bit.
4. Otherwise the shield takes, among candidate commands (``n_dirs`` directions within 90 deg of
   the nose, at fractions of the commanded speed, clipped to the action box), the safe one
   nearest the policy's command. It stops only when no candidate that moves is safe. When no
   candidate at all is safe, it takes the one with the most clearance.

The vertical command always passes unchanged. Frames: the image, ``state``'s velocity and
``p_rel`` are in the body frame, the action in the heading frame. These two differ by the
vehicle's tilt only, which the filter neglects (a few degrees at these speeds).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from asyncnav import _core
from asyncnav.spec import DEFAULT_GRID, NAV_DEFAULTS, STATE_DIM, V_MAX


@dataclass(frozen=True)
class SafetyShield:
    """Parameters of the filter (m, s, rad). Defaults suit ForestNav's defaults."""

    #: Least predicted distance (m) from the vehicle's centre to any return: the vehicle's
    #: radius (0.3 m) plus a margin, chosen on the selection worlds (seed 777).
    radius: float = 0.33
    #: How far ahead (s) a command's path is predicted, and the step of that prediction.
    horizon: float = 0.8
    dt: float = 0.05
    #: The tracking model: dead time (s), time constant (s) and acceleration cap (m/s^2).
    #: dt <= tau is required. At dt = 0.05 s, a 60 ms delay first moves v in the third step.
    delay: float = 0.06
    tau: float = 0.3
    a_max: float = 4.5
    #: Candidate directions, evenly from -90 to +90 deg of the nose (the default image's field
    #: of view), and fractions of the commanded speed.
    n_dirs: int = 37
    speed_fractions: tuple[float, ...] = (1.0, 0.7, 0.4)
    #: Half width (m) of the flight band |y - y_goal| (ForestNav's flight area); the path must
    #: keep ``radius`` inside its edges. None: no band.
    half_width: float | None = float(NAV_DEFAULTS["flight_half_width"])
    #: The image's azimuth grid and empty-bin range: ForestNav's default PillarGrid.
    theta_min: float = DEFAULT_GRID.theta_min
    dtheta: float = DEFAULT_GRID.dtheta
    r_max: float = DEFAULT_GRID.r_max
    #: Action scale of the env (heading-frame m/s per unit action).
    v_max: tuple[float, float, float] = V_MAX

    def __post_init__(self) -> None:
        # The Rust kernel validates the parameters: one rule set, in asyncnav-shield.
        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        try:
            kernel = _core.ShieldKernel(**fields)
        except (TypeError, ValueError, OverflowError) as e:
            raise ValueError(f"SafetyShield: {e}; got {self}") from None
        object.__setattr__(self, "_kernel", kernel)

    def for_env(self, env) -> SafetyShield:
        """This shield with the action scale (v_max) and, unless it has none, the flight band's
        half width of ``env`` (a ForestNavVectorEnv), so that its commands are read in the
        env's units."""
        batch = env.batch
        half_width = None if self.half_width is None else float(batch.flight_half_width)
        return dataclasses.replace(
            self, v_max=tuple(float(v) for v in batch.v_max), half_width=half_width
        )

    def __reduce__(self):
        # The Rust kernel does not pickle; the parameters rebuild it.
        return (type(self), tuple(getattr(self, f.name) for f in dataclasses.fields(self)))

    @property
    def columns(self) -> int:
        """Image columns the azimuth grid has: it spans [theta_min, -theta_min]."""
        return round(-2 * self.theta_min / self.dtheta)

    def filter(
        self, action: np.ndarray, image: np.ndarray, state: np.ndarray, aoi: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(safe actions (N, 3) float32, overridden (N,) bool) for the policy's actions (N, 3)
        in [-1, 1] on ForestNav observations: image (N, 1, n_phi, n_theta) ranges in m,
        state (N, 17) (:data:`asyncnav.spec.STATE`), aoi (N,) or (N, 1) s. Bad shapes and
        non-finite inputs raise ValueError."""
        action, image, state = np.asarray(action), np.asarray(image), np.asarray(state)
        aoi = np.asarray(aoi)
        n = len(action) if action.ndim else -1
        if aoi.shape == (n, 1):
            aoi = aoi[:, 0]
        if (
            action.shape != (n, 3)
            or image.ndim != 4
            or image.shape[:2] != (n, 1)
            or state.shape != (n, STATE_DIM)
            or aoi.shape != (n,)
        ):
            raise ValueError(
                "expected action (N, 3), image (N, 1, n_phi, n_theta), "
                f"state (N, {STATE_DIM}) and aoi (N,) or (N, 1); got {action.shape}, "
                f"{image.shape}, {state.shape} and {aoi.shape}"
            )
        if image.shape[-1] != self.columns:
            raise ValueError(
                f"the shield's azimuth grid has {self.columns} columns (theta_min "
                f"{self.theta_min:.4f}, dtheta {self.dtheta:.4f} rad); the image has "
                f"{image.shape[-1]}"
            )
        return self._kernel.filter(action, image, state, aoi)
