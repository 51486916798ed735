"""Test helpers."""

from __future__ import annotations

import numpy as np


def steady_state_fit(t: np.ndarray, y: np.ndarray, f: float) -> complex:
    """Least-squares complex amplitude A of y ~ Re(A exp(i 2 pi f t)) + c."""
    w = 2 * np.pi * f
    basis = np.column_stack([np.cos(w * t), -np.sin(w * t), np.ones_like(t)])
    (a, b, _), *_ = np.linalg.lstsq(basis, y, rcond=None)
    return complex(a, b)
