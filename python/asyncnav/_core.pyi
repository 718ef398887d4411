"""Type stubs of the Rust extension ``asyncnav._core``."""

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

__version__: str

def set_num_threads(n: int) -> None:
    """Set the worker threads of every batched kernel (n >= 1)."""

def get_num_threads() -> int:
    """Number of worker threads batched kernels run on."""

# --- pillar ---

class PillarGrid:
    """Spherical pillar grid (paper Eq. 1-2); angles in rad, ranges in m; shape (n_phi, n_theta)."""

    def __init__(
        self,
        *,
        theta_min: float = ...,
        theta_max: float = ...,
        dtheta: float = ...,
        phi_min: float = ...,
        phi_max: float = ...,
        dphi: float = ...,
        r_min: float = 0.1,
        r_max: float = 10.0,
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

class World:
    """Upright boxes (cx, cy, cz, sx, sy, sz, yaw), moving boxes and the ground z = 0 (SI units,
    world frame x forward, y left, z up). Returned arrays are float32."""

    def __init__(self, boxes: _ArrayLike | None = None) -> None: ...
    @staticmethod
    def from_boxes(boxes: _ArrayLike) -> World:
        """Static boxes (M, 7): centre (m), full sides (m), yaw (rad)."""
    @staticmethod
    def forest(
        *,
        length: float = 20.0,
        width: float = 10.0,
        density: float = 0.2,
        side: tuple[float, float] = (0.4, 0.6),
        height: tuple[float, float] = (3.0, 6.0),
        keep_clear: Sequence[tuple[float, float, float]] = (),
        seed: int = 0,
    ) -> World:
        """round(density * length * width) prisms over x in [0, length], y in [-width/2,
        width/2], none touching a keep-clear disc (x, y, radius); same seed, same forest."""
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
    def distance(self, points: _ArrayLike, *, backend: str = "kernel") -> _F32:
        """(P,) distance (m) from each point (P, 3) to the nearest surface, ground included;
        0 inside."""
    def collides(self, points: _ArrayLike, radius: float) -> npt.NDArray[np.bool_]:
        """(P,) whether a sphere of `radius` m at each point touches a surface."""
    def __len__(self) -> int: ...

_Worlds = World | Sequence[World]

class Lidar:
    """A simulated LiDAR: "mid360" (Livox Mid-360-like non-repetitive pattern) or "grid"."""

    def __init__(
        self,
        pattern: str = "mid360",
        *,
        rate_hz: float = 10.0,
        points_per_second: float = 200_000,
        min_range: float = 0.1,
        max_range: float = 40.0,
        range_noise_std: float = 0.0,
        dropout: float = 0.0,
        mount: tuple[_ArrayLike, _ArrayLike] | None = None,
        seed: int = 0,
        azimuth: tuple[float, float, float] = ...,
        elevation: tuple[float, float, float] = ...,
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

# --- navigation simulator (used by asyncnav.envs) ---

class NavBatch:
    """N navigation envs stepped together in Rust; see asyncnav.envs.nav for the gymnasium API."""

    def __init__(self, num_envs: int, **kwargs: object) -> None: ...
    @property
    def num_envs(self) -> int: ...
    @property
    def image_shape(self) -> tuple[int, int, int]: ...
    @property
    def control_dt(self) -> float: ...
    @property
    def v_max(self) -> tuple[float, float, float]: ...
    def reset(self, seed: int | None = None) -> None: ...
    def step(self, actions: _ArrayLike) -> None: ...
    def observation(self) -> tuple[_F32, _F32, _F32]: ...
    def transition(self) -> tuple[_F32, npt.NDArray[np.bool_], npt.NDArray[np.bool_]]: ...
    def info(self) -> dict[str, np.ndarray]: ...
    def boxes(self, env: int) -> _F32: ...
    def start_goal(
        self, env: int
    ) -> tuple[tuple[float, float, float], tuple[float, float, float]]: ...
