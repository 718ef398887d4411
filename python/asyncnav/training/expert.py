"""Deprecated alias of :mod:`asyncnav.pilots.gap`."""

from asyncnav.training import moved_module

__getattr__, __dir__ = moved_module(__name__, "asyncnav.pilots.gap")
