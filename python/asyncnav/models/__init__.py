"""Torch models of the paper's asynchronous policy and their files (imported on demand: torch
is heavy).

- :mod:`.policy`: :class:`TEMPolicy` (CNN, temporal encoding, MLP, Beta actor, critic);
- :mod:`.io`: policy files (:func:`save_policy`, :func:`load_policy`, :func:`export_policy`,
  :func:`policy_provenance`, :func:`policy_flight_record`, :func:`load_weights_into`).
"""

from asyncnav.models.io import (
    export_policy,
    load_policy,
    load_weights_into,
    policy_flight_record,
    policy_provenance,
    save_policy,
)
from asyncnav.models.policy import (
    BetaActionHead,
    PerceptionCNN,
    TEMPolicy,
    temporal_encoding_torch,
)

__all__ = [
    "BetaActionHead",
    "PerceptionCNN",
    "TEMPolicy",
    "export_policy",
    "load_policy",
    "load_weights_into",
    "policy_flight_record",
    "policy_provenance",
    "save_policy",
    "temporal_encoding_torch",
]
