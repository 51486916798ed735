"""Phase-shift time-delay compensation of modal feedback gains (report Section 4, eq. 4-2).

A modal feedback u_i = -g1 eta(t) - g2 eta'(t) applied with a delay tau becomes
u_i = -g1' eta(t - tau) - g2' eta'(t - tau). For harmonic motion at the modal frequency w,
eta(t - tau) = cos(w tau) eta - sin(w tau)/w eta' and
eta'(t - tau) = cos(w tau) eta' + w sin(w tau) eta, so the delayed law acts like the gains

    [g1 g2] = [g1' g2'] N,  N = [[cos, -sin/w], [w sin, cos]]   (arguments w tau),

and asking it to give the designed active stiffness and damping g1, g2 gives eq. 4-2 as
printed: [g1' g2'] = [g1 g2] N^-1 with N^-1 = [[cos, sin/w], [-w sin, cos]] (det N = 1).
Exact for harmonic motion at w; approximate for a damped mode.
"""

from __future__ import annotations

import numpy as np


def compensate(g1: np.ndarray, g2: np.ndarray, omega: np.ndarray,
               tau: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """Compensated modal gains (g1', g2') for delays ``tau`` at modal frequencies ``omega``.

    Parameters
    ----------
    g1, g2 : array
        Designed displacement and velocity gains per mode (any trailing shape broadcasts).
    omega : array
        Modal circular frequencies (rad/s), one per mode.
    tau : float or array
        Delay (s), one for all modes or one per mode.
    """
    w = np.asarray(omega)
    th = w * np.asarray(tau)
    c, s = np.cos(th), np.sin(th)
    return g1 * c - g2 * w * s, g1 * s / w + g2 * c
