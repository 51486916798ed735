"""Exact zero-order-hold discretization of linear time-invariant systems."""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla


def zoh(a: np.ndarray, b: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretization: (exp(A h), int_0^h exp(A s) ds B).

    Computed as one matrix exponential of the augmented matrix [[A, B], [0, 0]] h
    (Van Loan 1978), exact for inputs held constant over the step.
    """
    a = np.atleast_2d(a)
    b = np.atleast_2d(b)
    n, m = a.shape[0], b.shape[1]
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = a
    aug[:n, n:] = b
    e = sla.expm(aug * h)
    return e[:n, :n], e[:n, n:]


def lag_coefficient(bandwidth_hz: float, h: float) -> float:
    """exp(-2 pi f h): the exact ZOH pole of the first-order lag 1 / (1 + s / (2 pi f))."""
    return float(np.exp(-2.0 * np.pi * bandwidth_hz * h))
