"""asyncnav: asynchronous end-to-end learning for LiDAR quadrotor navigation.

The Rust core (``asyncnav._core``) holds the kernels; this package re-exports them.

>>> import numpy as np, asyncnav
>>> asyncnav.pillarize(np.array([[1.0, 0.0, 0.0]], dtype=np.float32)).shape
(13, 60)
"""

from asyncnav import _core
from asyncnav._core import (
    Lidar,
    PillarGrid,
    QuadrotorBatch,
    QuadrotorParams,
    RayPillarizer,
    World,
    get_num_threads,
    pillarize,
    set_num_threads,
)
from asyncnav.tem import temporal_encoding

__version__: str = _core.__version__


def load_policy(source="pretrained"):
    """A trained TEMPolicy (torch) from a policy file, a checkpoint or "pretrained"."""
    from asyncnav.training.policy_io import load_policy as _load

    return _load(source)


def _register_environments() -> None:
    import gymnasium

    if "asyncnav/ForestNav-v0" not in gymnasium.registry:
        gymnasium.register(
            id="asyncnav/ForestNav-v0",
            entry_point="asyncnav.envs.nav:ForestNavEnv",
            vector_entry_point="asyncnav.envs.nav:ForestNavVectorEnv",
        )


_register_environments()

__all__ = [
    "Lidar",
    "PillarGrid",
    "QuadrotorBatch",
    "QuadrotorParams",
    "RayPillarizer",
    "World",
    "__version__",
    "get_num_threads",
    "load_policy",
    "pillarize",
    "set_num_threads",
    "temporal_encoding",
]
