"""Deprecated alias of :mod:`asyncnav.checkpoint`."""

from asyncnav.training import moved_module

__getattr__, __dir__ = moved_module(__name__, "asyncnav.checkpoint")
