"""Deprecated alias of :mod:`asyncnav.learning.work_dir`."""

from asyncnav.training import moved_module

__getattr__, __dir__ = moved_module(__name__, "asyncnav.learning.work_dir")
