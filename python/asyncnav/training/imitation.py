"""Deprecated alias of :mod:`asyncnav.learning.imitation` (the old private names included)."""

from asyncnav.training import moved_module

__getattr__, __dir__ = moved_module(
    __name__,
    "asyncnav.learning.imitation",
    renamed={
        "_FIELDS": "FIELDS",
        "_Dataset": "Dataset",
        "_Rollout": "Rollout",
        "_collect_in_workers": "collect_in_workers",
        "_collect_worker": "collect_worker",
        "_final_fit": "final_fit",
    },
)
