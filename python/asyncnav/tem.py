"""The Temporal Encoding Module's code of the age of information (paper Eq. TEM).

Phi(aoi) = [sin t_j, cos t_j, sin(t_j / 100), cos(t_j / 100)] with j = round(aoi / 0.01) and
t_j = 0.01 j: the AoI re-quantised to the 100 Hz control tick, then encoded at two frequencies.

``frequency`` w (rad/s) scales the phase to w t_j: the paper's code is w = 1, under which
10 Hz ages (0-0.13 s) move sin t by about 0.12 and the other channels barely at all; w = 10
spreads the same ages over most of sin and cos (a variant, not the paper's).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

#: Re-quantisation step of the AoI, seconds (the paper's Delta t = 0.01 s).
AOI_RESOLUTION_S = 0.01
#: Width of the encoding.
TEM_DIM = 4
#: The paper's phase rate of the code, rad/s.
TEM_FREQUENCY = 1.0


def is_frequency(frequency: object) -> bool:
    """Whether ``frequency`` is a usable TEM phase rate: a finite number > 0 (rad/s)."""
    try:
        w = float(frequency)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return False
    return bool(np.isfinite(w) and w > 0)


def check_frequency(frequency: float) -> float:
    """``frequency`` as a float; ValueError unless it :func:`is_frequency`."""
    if not is_frequency(frequency):
        raise ValueError(f"the TEM frequency must be finite and > 0 rad/s, got {frequency}")
    return float(frequency)


def temporal_encoding(
    aoi: npt.ArrayLike, frequency: float = TEM_FREQUENCY
) -> npt.NDArray[np.float32]:
    """Encode ages of information ``aoi`` (seconds, any shape S, >= 0) as float32 (*S, 4), at
    phase rate ``frequency`` (rad/s; the paper's 1).

    ``j = round(aoi / 0.01)`` rounds half to even (numpy's and torch's rule), so the numpy and
    torch versions agree bit for bit on the quantised step. Raises ValueError for a negative or
    non-finite age, which would otherwise reach the policy as a silent NaN or a wrong code, and
    for a frequency that is not finite and > 0.
    """
    w = check_frequency(frequency)
    a = np.asarray(aoi, dtype=np.float64)
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise ValueError(f"aoi must be finite and >= 0 seconds, got {a.ravel()[:5]}...")
    t = w * (np.rint(a / AOI_RESOLUTION_S) * AOI_RESOLUTION_S)
    return np.stack([np.sin(t), np.cos(t), np.sin(t / 100), np.cos(t / 100)], axis=-1).astype(
        np.float32
    )
