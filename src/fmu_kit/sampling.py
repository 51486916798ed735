"""The one sample-and-hold rule of every clocked (sampled) controller.

Samples fall at t_j = start + j T whatever the communication step h, including a T that h does
not divide. A communication step from t to t + h processes every sample instant in [t, t + h)
with the inputs held over that step (their values at t), in order. The output computed at an
instant takes effect at the first communication point at or after it: an instant at t itself
gives the output at t (direct feedthrough from the inputs at t); an instant strictly inside the
step gives the output held from t + h on. T = 0 means one sample at every communication point.

Instants are compared with a relative tolerance of 1e-9 (of max(T, |t_j|)), so a T that is a
multiple of h samples exactly at communication points despite rounding of t.
"""

from __future__ import annotations

import math

#: relative tolerance of the comparison of a sample instant with a communication point
TOL = 1e-9


class SampleClock:
    """Sample instants start + j T and the index j of the next one not yet processed.

    Parameters
    ----------
    start : float
        Time of the first instant (the component's start time).
    period : float
        T >= 0 (s); 0: one sample at every communication point.
    t : float, optional
        Current time: instants before it (beyond the tolerance) count as processed.
    """

    def __init__(self, start: float, period: float, t: float | None = None) -> None:
        if not period >= 0:
            raise ValueError(f"sample period must be >= 0, got {period}")
        self.start, self.period = float(start), float(period)
        self.j = 0
        if t is not None and self.period > 0 and t > start:
            self.j = max(0, math.ceil((t - start) / self.period - TOL))

    def instant(self, j: int | None = None) -> float:
        """Time of instant ``j`` (default: the next one)."""
        return self.start + (self.j if j is None else j) * self.period

    def _tol(self, ts: float) -> float:
        return TOL * max(self.period, abs(ts))

    def due(self, t: float) -> bool:
        """True if an unprocessed instant lies at (or before) ``t``: the output at ``t`` is a
        fresh sample of the inputs at ``t``, not the held value."""
        if self.period == 0:
            return True
        ts = self.instant()
        return ts <= t + self._tol(ts)

    def take(self, t: float, h: float) -> int:
        """Number of instants in [t, t + h) (the step from ``t``); marks them processed."""
        if self.period == 0:
            return 1
        n = 0
        while True:
            ts = self.instant()
            if ts < t + h - self._tol(ts):
                self.j += 1
                n += 1
            else:
                return n
