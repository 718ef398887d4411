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
