"""asyncnav: asynchronous end-to-end learning for LiDAR quadrotor navigation.

The Rust core (``asyncnav._core``) holds the kernels; this package re-exports them, the task's
shared facts (:mod:`asyncnav.spec`) and :func:`load_policy`. The parts: :mod:`asyncnav.envs`
(the gymnasium envs), :mod:`asyncnav.models` (the policy and its files), :mod:`asyncnav.pilots`
(what flies an env), :mod:`asyncnav.evaluation`, :mod:`asyncnav.learning`,
:mod:`asyncnav.safety`.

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
from asyncnav.spec import (
    ACTION_SCALE,
    CONTROL_DT,
    DEFAULT_GRID,
    REWARD_TERM_NAMES,
    STATE,
    STATE_DIM,
    V_MAX,
    Outcome,
)
from asyncnav.tem import temporal_encoding

__version__: str = _core.__version__


def load_policy(source="pretrained"):
    """A trained TEMPolicy (torch) in eval mode from a policy file, a training checkpoint or
    "pretrained" (:func:`asyncnav.models.io.load_policy`)."""
    from asyncnav.models.io import load_policy as _load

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
    "ACTION_SCALE",
    "CONTROL_DT",
    "DEFAULT_GRID",
    "Lidar",
    "Outcome",
    "REWARD_TERM_NAMES",
    "STATE",
    "STATE_DIM",
    "V_MAX",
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
