"""Array arguments at the Python edge: real numbers or a ValueError that names the argument."""

from __future__ import annotations

from typing import Any

import numpy as np


def real_array(name: str, x: Any) -> np.ndarray:
    """x as a float64 array; ValueError naming ``name`` for None, complex numbers (numpy would drop
    the imaginary part with only a warning) and entries that are not numbers. A float64 array
    comes back as it is, other real input is converted as ``np.asarray(x, dtype=float)`` does."""
    if x is None:
        raise ValueError(f"{name} is None: expected an array of real numbers")
    try:
        a = np.asarray(x)
    except (TypeError, ValueError) as e:  # ragged nested sequences
        raise ValueError(f"{name} is not an array of numbers: {e}") from None
    if np.iscomplexobj(a):
        raise ValueError(
            f"{name} holds complex numbers ({a.dtype}): expected real numbers (the imaginary "
            "part would be dropped)"
        )
    if a.dtype == np.float64:
        return a
    if a.dtype == object and any(isinstance(v, complex) for v in a.flat):
        raise ValueError(f"{name} holds complex numbers: expected real numbers")
    try:
        return np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name} must hold real numbers: {e}") from None


def real_scalar(name: str, x: Any) -> float:
    """x as a float; ValueError naming ``name`` for None, complex numbers and non-numbers."""
    a = real_array(name, x)
    if a.ndim != 0:
        raise ValueError(f"{name} has shape {a.shape}: expected a single number")
    return float(a)
