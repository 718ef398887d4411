from asyncnav._core import QuadrotorBatch, QuadrotorParams
from asyncnav._core import __version__ as __version__

__all__ = ["QuadrotorBatch", "QuadrotorParams", "__version__"]
