from asyncnav._core import QuadrotorBatch, QuadrotorParams
from asyncnav._core import __version__ as __version__
