"""asyncnav: asynchronous end-to-end learning for LiDAR quadrotor navigation (Rust core)."""

from asyncnav import _core
from asyncnav._core import Lidar, World, get_num_threads, set_num_threads

__all__ = ["Lidar", "World", "get_num_threads", "set_num_threads"]
__version__ = _core.__version__
