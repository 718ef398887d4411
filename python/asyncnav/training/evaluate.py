"""Deprecated alias of :mod:`asyncnav.evaluation.evaluate` (``policy_action``: of
:mod:`asyncnav.pilots.learned`)."""

from asyncnav.training import moved_module

_moved, _dir = moved_module(__name__, "asyncnav.evaluation.evaluate")


def __getattr__(name: str) -> object:
    if name == "policy_action":
        from asyncnav.pilots.learned import policy_action

        return policy_action
    return _moved(name)


def __dir__() -> list[str]:
    return sorted({*_dir(), "policy_action"})
