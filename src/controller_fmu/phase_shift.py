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

from typing import Any

import numpy as np

from fmu_kit.ports import Port, vector_from, vector_ports
from structure_fmu.butterworth import phase_delay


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


def compensation_delays(tau: float | np.ndarray, f_hz: np.ndarray, filter_order: int = 0,
                        filter_cutoff: float = 5.0) -> np.ndarray:
    """Delay to compensate per mode: ``tau`` plus the Butterworth phase delay at ``f_hz``.

    ``filter_order`` 0 means no filter. The filter is the analog low-pass of
    :mod:`structure_fmu.butterworth` (its phase delay -arg H(j w) / w).
    """
    out = np.broadcast_to(np.asarray(tau, dtype=float), np.shape(f_hz)).copy()
    if filter_order > 0:
        out += phase_delay(int(filter_order), float(filter_cutoff), np.asarray(f_hz))
    return out


def compensation_ports(n: int, which: str = "every mode") -> list[Port]:
    """The delay-compensation parameters every controller FMU declares."""
    return ([Port("delay", "parameter", "s", f"Delay compensated by phase shift (eq. 4-2) in "
                  f"{which} (0: none)", 0.0, min=0.0, max=1.0),
             Port("filter_order", "parameter", "", "Also compensate the phase delay of a "
                  "Butterworth filter of this order at each mode's frequency (0: none)", 0,
                  type="Integer", min=0, max=10),
             Port("filter_cutoff", "parameter", "Hz", "Cutoff of that Butterworth filter", 5.0,
                  min=0.01, max=1e4),
             Port("delay_per_mode", "parameter", "", "Use delay_mode[i] instead of delay and "
                  "the filter", False, type="Boolean")]
            + vector_ports("delay_mode", n, "parameter", "s",
                           "Delay compensated in mode {i} when delay_per_mode", 0.0, min=0.0,
                           max=1.0))


def compensation_from(p: dict[str, Any], n: int) -> tuple[Any, int, float]:
    """(delay: one, or one per mode of all ``n``; filter order; filter cutoff) from the
    parameters of :func:`compensation_ports`."""
    if p["delay_per_mode"]:
        return vector_from(p, "delay_mode", n), 0, float(p["filter_cutoff"])
    return float(p["delay"]), int(p["filter_order"]), float(p["filter_cutoff"])
