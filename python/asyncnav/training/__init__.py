"""Deprecated package: its modules moved to :mod:`asyncnav.learning`, :mod:`asyncnav.models`,
:mod:`asyncnav.pilots` and :mod:`asyncnav.evaluation`.

Every old module path still imports and gives the same objects as the new one, with a
:class:`DeprecationWarning` that names the new path; so does ``from asyncnav.training import
PPOConfig`` (and the other PPO names this package exported).
"""

from __future__ import annotations

import importlib
import sys
import warnings
from collections.abc import Callable
from types import ModuleType

#: The names this package exported, and the module that holds them now.
_EXPORTS = {
    "PPOConfig": "asyncnav.learning",
    "PPOLearner": "asyncnav.learning",
    "RolloutBatch": "asyncnav.learning",
    "RunningMeanStd": "asyncnav.learning",
    "compute_gae": "asyncnav.learning",
}

__all__ = list(_EXPORTS)


def _importer_stacklevel() -> int:
    """The ``stacklevel`` of a warning raised by the caller of this function that points at
    the first frame outside this package and ``importlib``: the user's import line.
    ``warnings`` itself skips the import machinery's frames when it counts, so they are not
    counted here."""
    frame, level = sys._getframe(2), 2
    while frame is not None and (
        _is_import_machinery(frame)
        or frame.f_globals.get("__name__", "").startswith((__name__, "importlib"))
    ):
        if not _is_import_machinery(frame):
            level += 1
        frame = frame.f_back
    return level


def _is_import_machinery(frame) -> bool:
    """The test ``warnings`` uses for the frames it leaves out of ``stacklevel``."""
    filename = frame.f_code.co_filename
    return "importlib" in filename and "_bootstrap" in filename


def _warn_moved(old: str, new: str) -> None:
    warnings.warn(
        f"{old} is deprecated; import it from {new}",
        DeprecationWarning,
        stacklevel=_importer_stacklevel(),
    )


def moved_module(
    old: str, new: str, renamed: dict[str, str] | None = None
) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """The ``__getattr__`` and ``__dir__`` of a deprecated module ``old`` whose contents moved
    to module ``new``: every attribute is looked up in ``new`` (under its new name where
    ``renamed`` maps an old name to one). Warns once, at the import of ``old``.

    Use in the old module: ``__getattr__, __dir__ = moved_module(__name__, "asyncnav.x.y")``.
    """
    _warn_moved(old, new)
    target: ModuleType = importlib.import_module(new)
    renamed = dict(renamed or {})

    def __getattr__(name: str) -> object:
        try:
            return getattr(target, renamed.get(name, name))
        except AttributeError:
            raise AttributeError(f"module {old!r} has no attribute {name!r}") from None

    def __dir__() -> list[str]:
        return sorted(set(dir(target)) | set(renamed))

    return __getattr__, __dir__


def __getattr__(name: str) -> object:
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    # ``from asyncnav.training import name`` asks twice (the import machinery's hasattr,
    # then the import itself): one warning, from the second.
    if not _is_import_machinery(sys._getframe(1)):
        _warn_moved(f"{__name__}.{name}", _EXPORTS[name])
    return getattr(importlib.import_module(_EXPORTS[name]), name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
