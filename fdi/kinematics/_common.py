"""What the kinematics modules share: the float array type and the wording of error messages."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def fmt3(v: Any) -> str:
    """A 3-vector as ``(x, y, z)`` with six significant digits."""
    return f"({float(v[0]):.6g}, {float(v[1]):.6g}, {float(v[2]):.6g})"


def where(index: tuple[int, ...], times: FloatArray | None) -> str:
    """Describe the position of one sample in a batch: its index and time."""
    if not index:
        return ""
    text = f" at index {index[0] if len(index) == 1 else index}"
    if times is not None:
        text += f" (t = {float(times[index]):.6g} s)"
    return text
