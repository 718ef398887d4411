"""Type stubs of the Rust extension ``asyncnav._core``."""

import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
from numpy.typing import ArrayLike, NDArray

__version__: str
#: Most envs one dynamics or simulator batch takes.
MAX_ENVS: int
#: Digest (16 hex digits) of the Rust sources this extension was built from.
SOURCE_DIGEST: str

def set_num_threads(n: int) -> None:
    """Set the worker threads of every batched kernel (n >= 1)."""

def get_num_threads() -> int:
    """Number of worker threads batched kernels run on."""

# --- pillar ---

class PillarGrid:
    """Spherical pillar grid (paper Eq. 1-2); angles in rad, ranges in m; shape (n_phi, n_theta).

    A bound left out or None is the default grid's: theta [-pi/2, pi/2) in pi/60 steps, phi
    [35, 100) deg in pi/36 steps, ranges 0.1..10 m, shape (13, 60).
    """

    def __init__(
        self,
        *,
        theta_min: float | None = None,
        theta_max: float | None = None,
        dtheta: float | None = None,
        phi_min: float | None = None,
        phi_max: float | None = None,
        dphi: float | None = None,
        r_min: float | None = None,
        r_max: float | None = None,
    ) -> None: ...
    @property
    def theta_min(self) -> float: ...
    @property
    def theta_max(self) -> float: ...
    @property
    def dtheta(self) -> float: ...
    @property
    def phi_min(self) -> float: ...
    @property
    def phi_max(self) -> float: ...
    @property
    def dphi(self) -> float: ...
    @property
    def r_min(self) -> float: ...
    @property
    def r_max(self) -> float: ...
    @property
    def n_phi(self) -> int: ...
    @property
    def n_theta(self) -> int: ...
    @property
    def shape(self) -> tuple[int, int]: ...
    def pillarize(self, points: npt.ArrayLike) -> npt.NDArray[np.float32]:
        """(N, C>=3) points -> (n_phi, n_theta) float32 min-range image."""
    def pillarize_batch(
        self, clouds: Sequence[npt.ArrayLike] | npt.ArrayLike
    ) -> npt.NDArray[np.float32]:
        """B clouds (N_b, C>=3) -> (B, n_phi, n_theta) float32, in parallel."""

def pillarize(points: npt.ArrayLike, grid: PillarGrid | None = None) -> npt.NDArray[np.float32]:
    """(N, C>=3) points -> (n_phi, n_theta) float32 image on ``grid`` (default PillarGrid())."""

class RayPillarizer:
    """Pillarizer bound to fixed ray directions (R, 3): ranges (R,) -> image, no angles."""

    def __init__(self, directions: npt.ArrayLike, grid: PillarGrid | None = None) -> None: ...
    @property
    def grid(self) -> PillarGrid: ...
    @property
    def num_rays(self) -> int: ...
    @property
    def rays_in_view(self) -> npt.NDArray[np.int64]: ...
    def image(self, ranges: npt.ArrayLike) -> npt.NDArray[np.float32]: ...

# --- world and lidar ---

_F32 = npt.NDArray[np.float32]
_ArrayLike = npt.ArrayLike

_ShapeTuple = tuple[str, Sequence[float], Sequence[float], Sequence[float]]

class World:
    """Upright boxes (cx, cy, cz, sx, sy, sz, yaw), shapes (solid), triangle meshes (surfaces),
    moving boxes and the ground z = 0 (SI units, world frame x forward, y left, z up).
    Returned arrays are float32."""

    def __init__(
        self,
        boxes: _ArrayLike | None = None,
        *,
        shapes: Sequence[_ShapeTuple] | None = None,
        meshes: Sequence[tuple[_ArrayLike, _ArrayLike]] | None = None,
    ) -> None:
        """shapes: (kind, centre (3,), rotation (w, x, y, z), dims), kind "box" (full sides),
        "cylinder" / "capsule" (radius, height), "sphere" (radius,); meshes: (vertices (V, 3),
        triangles (T, 3) int)."""
    @staticmethod
    def from_boxes(boxes: _ArrayLike) -> World:
        """Static boxes (M, 7): centre (m), full sides (m), yaw (rad)."""
    @staticmethod
    def from_shapes(
        shapes: Sequence[Mapping[str, object]], *, boxes: _ArrayLike | None = None
    ) -> World:
        """Shape dicts (asyncnav.worlds) beside static boxes (M, 7)."""
    @staticmethod
    def from_mesh(
        path: str | os.PathLike[str],
        *,
        scale: float | Sequence[float] = 1.0,
        translation: Sequence[float] = (0.0, 0.0, 0.0),
        rotation: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
    ) -> World:
        """The mesh of an OBJ / PLY / STL file, scaled, turned, moved; and the ground."""
    @property
    def shapes(self) -> list[tuple[str, list[float], list[float], list[float]]]:
        """The shapes as (kind, centre, rotation, dims) tuples."""
    @property
    def meshes(self) -> list[tuple[_F32, npt.NDArray[np.uint32]]]:
        """(vertices (V, 3), triangles (T, 3)) of every mesh."""
    @property
    def num_triangles(self) -> int: ...
    def add_mover(self, shape: _ShapeTuple, motion: str, values: Sequence[float] = ()) -> None:
        """A rapier body placed at time 0: motion "straight" (velocity), "back_and_forth" (far
        end, speed), "hanging" (anchor) or "falling" ()."""
    @property
    def movers(
        self,
    ) -> list[tuple[tuple[str, list[float], list[float], list[float]], str, list[float]]]:
        """((kind, centre, rotation, dims) now, motion, values) of every mover."""
    def without_movers(self) -> World: ...
    @staticmethod
    def forest(
        *,
        length: float | None = None,
        width: float | None = None,
        density: float | None = None,
        side: tuple[float, float] | None = None,
        height: tuple[float, float] | None = None,
        keep_clear: Sequence[tuple[float, float, float]] | None = None,
        seed: int | None = None,
        trunk: str | None = None,
    ) -> World:
        """round(density * length * width) prisms over x in [0, length], y in [-width/2,
        width/2], none touching a keep-clear disc (x, y, radius); same seed, same forest.
        Defaults (None): 20 x 10 m, 0.2 prisms/m^2, sides 0.4..0.6 m, heights 3..6 m, no
        keep-clear disc, seed 0, trunk "prism" ("cylinder": inscribed cylinders)."""
    @property
    def boxes(self) -> _F32:
        """(M, 7): static boxes, then moving boxes at the current time."""
    @property
    def num_static(self) -> int: ...
    @property
    def num_moving(self) -> int: ...
    @property
    def velocities(self) -> _F32:
        """(M, 3) m/s per row of `boxes`, zero for static boxes."""
    time: float
    """World time (s); moving boxes are where their velocity has taken them."""
    def step(self, dt: float) -> None:
        """Advance the clock by dt seconds."""
    def add_moving(self, box: _ArrayLike, velocity: _ArrayLike) -> int:
        """Add a (7,) box, where it is at the current time, moving at (3,) m/s; its index."""
    def cast_rays(
        self,
        origins: _ArrayLike,
        directions: _ArrayLike,
        max_range: float,
        *,
        backend: str = "kernel",
    ) -> _F32:
        """(R,) distance (m) to the first surface within max_range, inf where none; origins
        (R, 3) or (3,), directions (R, 3) (normalised inside); backend "kernel" or "parry"."""
    def distance(self, points: _ArrayLike, *, backend: str = "kernel", ground: bool = True) -> _F32:
        """(P,) distance (m) from each point (P, 3) to the nearest surface, ground included
        unless ground=False; 0 inside a solid."""
    def collides(self, points: _ArrayLike, radius: float) -> npt.NDArray[np.bool_]:
        """(P,) whether a sphere of `radius` m at each point touches a surface."""
    def box_collides(
        self,
        center: tuple[float, float, float],
        rotation: tuple[float, float, float, float],
        sides: tuple[float, float, float],
    ) -> bool:
        """Whether a box of full sides (m) at center (m), turned by the unit quaternion
        rotation (w, x, y, z), touches a surface: the vehicle's body at its attitude."""
    def __len__(self) -> int: ...

_Worlds = World | Sequence[World]

class Lidar:
    """A simulated LiDAR: "mid360" (Livox Mid-360-like non-repetitive pattern) or "grid".

    A keyword left out or None takes the sensor's default: 10 Hz, 200,000 points/s, ranges
    0.1..40 m, no noise or dropout, mounted at the body origin, seed 0; the grid's azimuth
    (-pi/2, pi/2, pi/60) and elevation (-10, 55, 5) deg, one ray per pillar of the default
    image grid (the default PillarGrid's, as ``image_grid``).
    """

    def __init__(
        self,
        pattern: str = "mid360",
        *,
        rate_hz: float | None = None,
        points_per_second: float | None = None,
        min_range: float | None = None,
        max_range: float | None = None,
        range_noise_std: float | None = None,
        dropout: float | None = None,
        mount: tuple[_ArrayLike, _ArrayLike] | None = None,
        seed: int | None = None,
        azimuth: tuple[float, float, float] | None = None,
        elevation: tuple[float, float, float] | None = None,
        image_grid: tuple[float, float, float, float, float, float, float, float] | None = None,
    ) -> None: ...
    @property
    def rays_per_frame(self) -> int: ...
    @property
    def cycle_frames(self) -> int: ...
    @property
    def image_shape(self) -> tuple[int, int]: ...
    def frame_index(self, t: float) -> int: ...
    def directions(self, t: float, *, frame: str = "sensor") -> _F32:
        """(R, 3) unit ray directions of the frame at time t (sensor or body frame)."""
    def scan(
        self, world: World, position: _ArrayLike, quaternion: _ArrayLike, t: float, *, env: int = 0
    ) -> _F32:
        """(N, 3) body-frame points (m) of the returns; rays without one left out."""
    def scan_ranges(
        self, world: World, position: _ArrayLike, quaternion: _ArrayLike, t: float, *, env: int = 0
    ) -> _F32:
        """(R,) ranges (m) along directions(t), inf where no return."""
    def scan_image(
        self, world: World, position: _ArrayLike, quaternion: _ArrayLike, t: float, *, env: int = 0
    ) -> _F32:
        """(n_phi, n_theta) min-range pseudo-image (sensor frame), fused in Rust."""
    def scan_ranges_batch(
        self, worlds: _Worlds, positions: _ArrayLike, quaternions: _ArrayLike, t: _ArrayLike
    ) -> _F32:
        """(E, R) ranges for E envs in parallel; t a float or (E,)."""
    def scan_batch(
        self, worlds: _Worlds, positions: _ArrayLike, quaternions: _ArrayLike, t: _ArrayLike
    ) -> _F32:
        """(E, R, 3) body-frame points, NaN rows where no return."""
    def scan_image_batch(
        self, worlds: _Worlds, positions: _ArrayLike, quaternions: _ArrayLike, t: _ArrayLike
    ) -> _F32:
        """(E, n_phi, n_theta) pseudo-images for E envs in parallel."""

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
    def to_dict(self) -> dict[str, Any]:
        """The keywords that rebuild these parameters (``QuadrotorParams(**p.to_dict()) ==
        p``): floats as the shortest decimals of their float32, tuples for three-axis values;
        ``randomize`` and the ``*_range`` widths only when a width is non-zero. Pickling uses
        them too."""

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
        physics_dt: float | None = None,
        seed: int | None = None,
        integrator: str | None = None,
    ) -> None:
        """``physics_dt``: longest physics substep, s (None: 0.01); ``seed``: of the per-env
        randomisation (None: 0); ``integrator``: "rk4" (the default, None) or
        "semi_implicit_euler"."""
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
        self, velocity_cmd: ArrayLike, dt: float | None = None, *, yaw_rate: ArrayLike | None = None
    ) -> None:
        """velocity_cmd (N, 3) m/s in the heading frame; yaw_rate (N,) rad/s or yaw hold; ``dt``
        the control step, s (None: 0.01)."""
    def step_rotors(self, thrusts: ArrayLike, dt: float | None = None) -> None:
        """Open loop: thrusts (N, 4) N, clamped to [0, max_rotor_thrust], for ``dt`` s
        (None: 0.01)."""
    def substeps(self, dt: float | None = None) -> int:
        """Physics substeps of a control step of ``dt`` s (None: 0.01)."""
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

# --- navigation simulator (used by asyncnav.envs) ---

STATE_DIM: int
"""Width of the observation's state vector (17)."""
STATE_LAYOUT: dict[str, tuple[int, int]]
"""{quantity: (start, stop)} of the state vector: goal_offset (body frame, m), quaternion
(w, x, y, z, world-from-body), velocity (body, m/s), angular_velocity (body, rad/s),
previous_action ([-1, 1]), desired_speed (m/s)."""
OUTCOMES: dict[int, str]
"""{code: name} of the ways an episode ends, as ``NavBatch.info()["outcome"]`` reports them
(0 while it runs): {1: "goal", 2: "collision", 3: "limit", 4: "timeout"}."""
REWARD_TERMS: tuple[str, ...]
"""Names of the columns of ``NavBatch.info()["reward_terms"]``."""

def nav_defaults() -> dict[str, object]:
    """Every NavBatch keyword's default, keyed by keyword (the simulator's own defaults)."""

class NavBatch:
    """N navigation envs stepped together in Rust; see asyncnav.envs.nav for the gymnasium API.

    Every keyword left out or None takes its default from :func:`nav_defaults`. Lengths in m,
    speeds in m/s, times in s, rates in Hz.
    """

    def __init__(
        self,
        num_envs: int,
        *,
        seed: int | None = None,
        timing: str | None = None,
        control_hz: float | None = None,
        perception_hz: float | None = None,
        latency: tuple[float, float] | None = None,
        latency_distribution: str | None = None,
        drop_prob: float | None = None,
        path_length: float | None = None,
        width: float | None = None,
        density: tuple[float, float] | None = None,
        side: tuple[float, float] | None = None,
        height: tuple[float, float] | None = None,
        v_des: tuple[float, float] | None = None,
        lidar: str | None = None,
        range_noise_std: float | None = None,
        dropout: float | None = None,
        physics_dt: float | None = None,
        v_max: tuple[float, float, float] | None = None,
        goal_radius: float | None = None,
        vehicle_radius: float | None = None,
        vehicle_body: tuple[float, float, float] | None = None,
        lateral: float | None = None,
        flight_half_width: float | None = None,
        reward_weights: tuple[float, float, float, float] | None = None,
        terminal_rewards: tuple[float, float, float] | None = None,
        randomize_vehicle: bool | None = None,
        trial_streams: tuple[int, int] | None = None,
        vehicle: QuadrotorParams | dict[str, Any] | None = None,
        lidar_offset: tuple[float, float, float] | None = None,
        trunk: str | None = None,
        world: World | None = None,
        start: tuple[float, float, float] | None = None,
        goal: tuple[float, float, float] | None = None,
        dynamic_obstacles: int | None = None,
        dynamic_speed: tuple[float, float] | None = None,
    ) -> None: ...
    @property
    def vehicle(self) -> QuadrotorParams:
        """The vehicle the envs fly (the ``vehicle`` keyword, or the default)."""
    @property
    def num_envs(self) -> int: ...
    @property
    def image_shape(self) -> tuple[int, int, int]: ...
    @property
    def control_dt(self) -> float: ...
    @property
    def v_max(self) -> tuple[float, float, float]: ...
    @property
    def forest_width(self) -> float:
        """Width of the forest across y, m (centred on y = 0)."""
    @property
    def flight_half_width(self) -> float:
        """|y - y_goal| beyond it, m, is a limit violation."""
    @property
    def vehicle_radius(self) -> float:
        """The collision radius, m: the sphere's, or a body box's half-diagonal."""
    def reset(self, seed: int | None = None) -> None: ...
    def step(self, actions: _ArrayLike) -> None: ...
    def snapshot(self) -> bytes:
        """The envs' whole changing state (episodes, clocks, frames, streams, vehicles)."""
    def restore(self, snapshot: bytes) -> None:
        """Continue from a snapshot of a batch built with the same keywords; ValueError,
        changing nothing, for anything else."""
    def observation(self) -> tuple[_F32, _F32, _F32]: ...
    def transition(self) -> tuple[_F32, npt.NDArray[np.bool_], npt.NDArray[np.bool_]]: ...
    def info(self) -> dict[str, np.ndarray]: ...
    def boxes(self, env: int) -> _F32: ...
    def world(self, env: int) -> World: ...
    def start_goal(
        self, env: int
    ) -> tuple[tuple[float, float, float], tuple[float, float, float]]: ...

class ShieldKernel:
    """The safety filter with fixed, validated parameters; see asyncnav.safety.SafetyShield."""

    def __init__(
        self,
        *,
        radius: float,
        horizon: float,
        dt: float,
        delay: float,
        tau: float,
        a_max: float,
        n_dirs: int,
        speed_fractions: Sequence[float],
        half_width: float | None,
        theta_min: float,
        dtheta: float,
        r_max: float,
        v_max: tuple[float, float, float],
    ) -> None: ...
    def filter(
        self, actions: _ArrayLike, images: _ArrayLike, states: _ArrayLike, aois: _ArrayLike
    ) -> tuple[_F32, npt.NDArray[np.bool_]]:
        """(safe actions (N, 3), overridden (N,)) for actions (N, 3), images
        (N, 1, n_phi, n_theta), states (N, STATE_DIM) and aois (N,)."""

def fuse_frame(
    log_odds: npt.NDArray[np.float64],
    ends: npt.NDArray[np.float64],
    returns: npt.NDArray[np.bool_],
    level: npt.NDArray[np.bool_],
    position: Sequence[float],
    *,
    origin: Sequence[float],
    cell: float,
    ground_cut: float,
    hit_depth: float,
    carve_dz: float,
    carve_margin: float,
    hit: float,
    miss: float,
    bounds: tuple[float, float],
) -> None:
    """Fuse one LiDAR frame into a 2-D log-odds grid (H, W) float64, C-contiguous, in place
    (row i, column j centred at origin + cell (j, i), m). ends (K, 3) float64: the world end
    points of the frame's pixels seen from position (3,); returns (K,): returns above the
    ground (their cells, and up to hit_depth m behind them, gain ``hit``); level (K,): the
    rays whose cells, sampled every half cell up to carve_margin m short of their end and
    within carve_dz m of the sensor's height, gain ``miss``; once per cell and frame, clipped
    to bounds. See asyncnav.pilots.mapping."""

def smooth_path(
    points: npt.NDArray[np.float64],
    grid: npt.NDArray[np.float64],
    origin: tuple[float, float],
    cell: float,
    *,
    clearance: float,
    floor: float,
    iterations: int,
    smoothing: float,
) -> npt.NDArray[np.float64]:
    """The kinodynamic planner's elastic band: the path (P, 2) world m, its ends fixed,
    smoothed for ``iterations`` inside the clearance grid (H, W) m (cell (0, 0) centred on
    ``origin``, square cells of ``cell`` m): each inner point pulled ``smoothing`` of the way
    to its neighbours' mean where that keeps it ``floor`` m from every prism or no closer than
    it was, then pushed up the clearance gradient by its shortfall below ``clearance`` where
    that takes it farther. Returns (P, 2)."""

def grid_cost_to_go(cost: npt.NDArray[np.float64], cell: float, goal: int) -> npt.NDArray[np.int64]:
    """The next cell (H * W,) towards the flat cell index ``goal`` of every cell of a
    per-metre cost grid (H, W) float64 (>= 0) of square cells of ``cell`` m, by Dijkstra on
    8 neighbours (a step costs its length times the mean of its cells' costs); -9999 at the
    goal and where it cannot be reached."""
