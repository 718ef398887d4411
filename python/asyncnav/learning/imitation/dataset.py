"""The imitation data set (observations and the teacher's labels) and its mirror augmentation."""

from __future__ import annotations

import numpy as np
import torch

from asyncnav.spec import STATE, STATE_DIM

#: Labels are kept this far inside (-1, 1), where the Beta density is finite.
LABEL_LIMIT = 0.995

#: The arrays of a sample, in the order :class:`Dataset` stores and :func:`fit` reads them.
FIELDS = ("image", "state", "aoi", "label")


class Dataset:
    """Aggregated (image, state, aoi, label) samples; images stored as float16 (ranges <= 10 m
    keep about 3 decimal digits, far finer than the 5 cm the pillars resolve)."""

    def __init__(self):
        self.parts: dict[str, list[np.ndarray]] = {k: [] for k in FIELDS}

    def add(self, image, state, aoi, label) -> None:
        """Append N samples: image (N, 1, n_phi, n_theta) m, state (N, 17), aoi (N,) s,
        label (N, 3) in [-1, 1]."""
        self.parts["image"].append(image.astype(np.float16))
        self.parts["state"].append(state.astype(np.float32))
        self.parts["aoi"].append(aoi.astype(np.float32))
        self.parts["label"].append(label.astype(np.float32))

    def __len__(self) -> int:
        return sum(len(a) for a in self.parts["state"])

    def parts_added(self) -> int:
        """How many ``add`` calls the data set holds (a mark for :meth:`arrays`)."""
        return len(self.parts["state"])

    def arrays(self, since: int = 0) -> dict[str, torch.Tensor]:
        """The samples of the ``add`` calls from mark ``since`` on, concatenated (a copy)."""
        return {k: torch.from_numpy(np.concatenate(v[since:])) for k, v in self.parts.items()}


#: Sign of each quantity's entries under the mirror y -> -y: a vector's y flips; the
#: quaternion's x and z (a reflected rotation turns the other way); the angular velocity's x
#: and z (a pseudo-vector); the desired speed stays.
_MIRROR_SIGNS = {
    "goal_offset": (1, -1, 1),
    "quaternion": (1, -1, 1, -1),
    "velocity": (1, -1, 1),
    "angular_velocity": (-1, 1, -1),
    "previous_action": (1, -1, 1),
    "desired_speed": (1,),
}


def _state_signs() -> torch.Tensor:
    signs = torch.ones(STATE_DIM)
    for name, where in STATE.items():
        signs[where] = torch.tensor(_MIRROR_SIGNS[name], dtype=torch.float32)
    return signs


#: Sign of each state entry (:data:`~asyncnav.spec.STATE`) under the mirror y -> -y, (17,).
MIRROR_STATE_SIGNS = _state_signs()
#: Sign of each action entry (heading-frame x, y, z) under the mirror.
MIRROR_ACTION_SIGNS = torch.tensor([1.0, -1.0, 1.0])


def mirror_samples(image, state, label, flip):
    """The samples where ``flip`` (B,) is True reflected across the x-z plane: image columns
    reversed (azimuth theta -> -theta on the symmetric default grid), state and label signs
    from :data:`MIRROR_STATE_SIGNS` and :data:`MIRROR_ACTION_SIGNS`."""
    f = flip[:, None]
    image = torch.where(f[:, :, None, None], image.flip(-1), image)
    state = torch.where(f, state * MIRROR_STATE_SIGNS, state)
    label = torch.where(f, label * MIRROR_ACTION_SIGNS, label)
    return image, state, label
