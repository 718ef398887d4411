# Type stubs of the Rust extension module asyncnav._core.

import numpy as np
from numpy.typing import ArrayLike, NDArray

__version__: str

# --- dynamics ---

class QuadrotorParams:
    """Vehicle, controller and randomisation parameters (SI units); kw-only constructor.

    Defaults: the NavRL/OmniDrones "Hummingbird" (0.716 kg, inertia diag(0.007, 0.007, 0.012)
    kg m^2, 0.17 m arms in a + layout, 6.0 N per rotor, 33 ms motor lag) with its Lee gains.
    Rotors: 0 front (+x), 1 left (+y), 2 back (-x), 3 right (-y); 0 and 2 spin clockwise seen
    from above. ``randomize=True`` turns on per-env randomisation: each quantity is
    nominal * (1 + r * u), u ~ U[-1, 1) from the env's own (seed, env index) stream, with r the
    ``*_range`` given or its default (mass 0.2, inertia 0.2, motor constants 0.1, motor time
    constant 0.3, drag 0.5, gains 0.1). The controller always assumes the nominal vehicle.
    """

    mass: float  # kg
    inertia: tuple[float, float, float]  # kg m^2, body x, y, z
    arm_length: float  # m
    thrust_coefficient: float  # N/(rad/s)^2
    moment_coefficient: float  # N m/(rad/s)^2
    max_rotor_speed: float  # rad/s
    motor_time_constant: float  # s
    drag_linear: tuple[float, float, float]  # N s/m, body axes
    drag_quadratic: float  # N s^2/m^2
    gravity: float  # m/s^2
    velocity_gain: tuple[float, float, float]  # 1/s
    integral_gain: tuple[float, float, float]  # 1/s^2
    integral_limit: float  # m/s^2
    attitude_gain: tuple[float, float, float]  # N m/rad
    rate_gain: tuple[float, float, float]  # N m s/rad
    max_tilt: float  # rad
    max_rate: tuple[float, float, float]  # rad/s
    min_vertical_accel_fraction: float  # of g
    mass_range: float
    inertia_range: float
    motor_constants_range: float
    motor_time_constant_range: float
    drag_range: float
    gains_range: float
    def __init__(
        self,
        *,
        mass: float | None = None,
        inertia: tuple[float, float, float] | None = None,
        arm_length: float | None = None,
        thrust_coefficient: float | None = None,
        moment_coefficient: float | None = None,
        max_rotor_speed: float | None = None,
        motor_time_constant: float | None = None,
        drag_linear: tuple[float, float, float] | None = None,
        drag_quadratic: float | None = None,
        gravity: float | None = None,
        velocity_gain: tuple[float, float, float] | None = None,
        integral_gain: tuple[float, float, float] | None = None,
        integral_limit: float | None = None,
        attitude_gain: tuple[float, float, float] | None = None,
        rate_gain: tuple[float, float, float] | None = None,
        max_tilt: float | None = None,
        max_rate: tuple[float, float, float] | None = None,
        min_vertical_accel_fraction: float | None = None,
        randomize: bool = False,
        mass_range: float | None = None,
        inertia_range: float | None = None,
        motor_constants_range: float | None = None,
        motor_time_constant_range: float | None = None,
        drag_range: float | None = None,
        gains_range: float | None = None,
    ) -> None: ...
    @property
    def randomize(self) -> bool: ...
    @property
    def max_rotor_thrust(self) -> float:
        """Largest thrust of one rotor, N."""

class QuadrotorBatch:
    """num_envs quadrotors with Lee velocity controllers, stepped together in Rust.

    Velocity commands are in each vehicle's heading frame (x forward = body x projected on the
    ground, y left, z up). State getters return float32 copies.
    """

    def __init__(
        self,
        num_envs: int,
        *,
        params: QuadrotorParams | None = None,
        physics_dt: float = 0.01,
        seed: int = 0,
        integrator: str = "rk4",
    ) -> None: ...
    def reset(
        self,
        positions: ArrayLike,
        yaws: ArrayLike,
        *,
        velocities: ArrayLike | None = None,
        angular_velocities: ArrayLike | None = None,
        rotor_thrusts: ArrayLike | None = None,
    ) -> None:
        """positions (N, 3) m, yaws (N,) rad; optional velocities (N, 3) m/s world, angular
        velocities (N, 3) rad/s body, rotor thrusts (N, 4) N (default hover)."""
    def step(
        self, velocity_cmd: ArrayLike, dt: float = 0.01, *, yaw_rate: ArrayLike | None = None
    ) -> None:
        """velocity_cmd (N, 3) m/s in the heading frame; yaw_rate (N,) rad/s or yaw hold."""
    def step_rotors(self, thrusts: ArrayLike, dt: float = 0.01) -> None:
        """Open loop: thrusts (N, 4) N, clamped to [0, max_rotor_thrust]."""
    def substeps(self, dt: float = 0.01) -> int: ...
    def sampled_params(self) -> dict[str, NDArray[np.float32]]:
        """Per-env vehicles and gains: (N,) or (N, 3) float32 arrays."""
    @property
    def num_envs(self) -> int: ...
    @property
    def physics_dt(self) -> float: ...
    @property
    def seed(self) -> int: ...
    @property
    def integrator(self) -> str: ...
    @property
    def params(self) -> QuadrotorParams: ...
    @property
    def position(self) -> NDArray[np.float32]:
        """(N, 3) m, world."""
    @property
    def velocity(self) -> NDArray[np.float32]:
        """(N, 3) m/s, world."""
    @property
    def quaternion(self) -> NDArray[np.float32]:
        """(N, 4) (w, x, y, z), world-from-body."""
    @property
    def angular_velocity(self) -> NDArray[np.float32]:
        """(N, 3) rad/s, body."""
    @property
    def rotor_thrust(self) -> NDArray[np.float32]:
        """(N, 4) N."""
    @property
    def rotor_speed(self) -> NDArray[np.float32]:
        """(N, 4) rad/s."""
