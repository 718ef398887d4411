"""Deprecated alias of :mod:`asyncnav.pilots` (the scripted pilots by name)."""

from asyncnav.training import moved_module

__getattr__, __dir__ = moved_module(__name__, "asyncnav.pilots")
