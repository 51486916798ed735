"""Analog Butterworth low-pass on the command (report Section 5.3: 3rd order, 5 Hz).

The analog filter (scipy.signal.butter, analog=True) is put in state space and discretized
exactly for the step by zero-order hold, so that a held input gives the analog filter's
exact response at the sample instants. The channel count is fixed at build time.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from fmu_kit.description import Continuous, Description, Lti
from fmu_kit.lti import zoh
from fmu_kit.ports import Core, Port, vector_ports


@lru_cache(maxsize=32)
def analog_ss(order: int, cutoff_hz: float) -> tuple[np.ndarray, ...]:
    """State space (A, B, C, D) of the analog Butterworth low-pass."""
    if order < 1:
        raise ValueError(f"Butterworth order must be >= 1, got {order}")
    if cutoff_hz <= 0:
        raise ValueError(f"Butterworth cutoff must be > 0 Hz, got {cutoff_hz}")
    import scipy.signal as sig  # here, not at the top: importing it takes about 1 s

    z, p, k = sig.butter(order, 2 * np.pi * cutoff_hz, analog=True, output="zpk")
    return tuple(np.real_if_close(m) for m in sig.zpk2ss(z, p, k))


def response(order: int, cutoff_hz: float, f_hz: np.ndarray | float) -> np.ndarray:
    """Complex analog frequency response H(j 2 pi f)."""
    import scipy.signal as sig

    b, a = sig.butter(order, 2 * np.pi * cutoff_hz, analog=True)
    return sig.freqs(b, a, 2 * np.pi * np.atleast_1d(f_hz))[1]


def phase_delay(order: int, cutoff_hz: float, f_hz: np.ndarray | float) -> np.ndarray:
    """Phase delay -arg H / omega (s) of the analog filter, phase unwrapped from 0 Hz."""
    f = np.atleast_1d(np.asarray(f_hz, dtype=float))
    grid = np.linspace(0.0, f.max(), 2001)[1:]
    ph = np.unwrap(np.angle(response(order, cutoff_hz, grid)))
    return -np.interp(f, grid, ph) / (2 * np.pi * f)


class _ButterworthCore(Core):
    CHANNELS = 1
    DESCRIPTION = "Analog Butterworth low-pass, exact ZOH discretization"

    @classmethod
    def ports(cls) -> list[Port]:
        n = cls.CHANNELS
        return (
            [Port("order", "parameter", "", "Filter order", 3, type="Integer", min=1, max=10),
             Port("cutoff", "parameter", "Hz", "Cutoff (-3 dB) frequency", 5.0, min=0.01,
                  max=1e4)]
            + vector_ports("u", n, "input", "", "Filter input, channel {i}")
            + vector_ports("y", n, "output", "", "Filter output, channel {i}")
        )

    def setup(self) -> None:
        self.a, self.b, self.c, self.d = analog_ss(int(self.params["order"]),
                                                   float(self.params["cutoff"]))
        self.x = np.zeros((self.a.shape[0], self.CHANNELS))
        self._h = None

    def outputs(self, u: np.ndarray) -> np.ndarray:
        return (self.c @ self.x)[0]  # strictly proper: D = 0

    def advance(self, t: float, h: float, u: np.ndarray) -> None:
        if h != self._h:
            self._ad, self._bd = zoh(self.a, self.b, h)
            self._h = h
        self.x = self._ad @ self.x + self._bd * u

    def describe(self, h: float, stop: float | None = None) -> Description:
        """One Lti, the exact ZOH of the analog filter per channel (block diagonal, state
        channel by channel)."""
        ad, bd = zoh(self.a, self.b, h)
        eye = np.eye(self.CHANNELS)
        lti = Lti("filter", self.input_names, self.output_names, np.kron(eye, ad),
                  np.kron(eye, bd), np.kron(eye, self.c), np.kron(eye, self.d),
                  self.x.T.ravel())
        return Description(self.MODEL, h, self.t, self.input_names, self.output_names, [lti])


    def continuous(self) -> Continuous:
        """The analog filter per channel (block diagonal, state channel by channel), before
        the ZOH; states x_<channel>[i], nominal 1 (the signal's own scale)."""
        eye = np.eye(self.CHANNELS)
        no = self.a.shape[0]
        states = [f"x_{ch}[{i}]" for ch in range(1, self.CHANNELS + 1) for i in range(1, no + 1)]
        return Continuous(self.MODEL, self.input_names, self.output_names, states,
                          np.kron(eye, self.a), np.kron(eye, self.b), np.kron(eye, self.c),
                          np.kron(eye, self.d), self.x.T.ravel().copy(), np.ones(len(states)))


class ButterworthCore(_ButterworthCore):
    """One-channel Butterworth filter."""

    MODEL = "Butterworth"
    CHANNELS = 1


class Butterworth6Core(_ButterworthCore):
    """Six-channel Butterworth filter (e.g. the three drifts and drift velocities)."""

    MODEL = "Butterworth6"
    CHANNELS = 6
