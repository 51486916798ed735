"""A transport delay of one signal, on any communication step grid.

It realises a delayed connection of a scenario as a component, for hosts that have no
connection delays (an SSP exported by ``mdof export-ssp`` runs in fmpy or libcosim):

    y(t) = u(t - delay)  for t >= start + delay,    y(t) = y0  before,

where u is the input as the host holds it: the value set before the step from t_j holds over
[t_j, t_(j+1)). On a fixed step h with delay = n h this is y(t_k) = u(t_(k-n)); a step size
that changes, or a delay that is not a multiple of the step, is the same rule (the output at a
communication point is the input held at that point minus the delay), so the FMU declares
``canHandleVariableCommunicationStepSize``. The output does not depend on the current input
(delay > 0), so the delay is the same in a Gauss-Seidel master (ours) and in a Jacobi master
(fmpy's SSP runner, libcosim): in both, the input held over step j is the source's output at
t_j when the source output has no direct feedthrough. This is exactly the master's delayed
connection (docs/master.md), whose prehistory is ``y0``.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from fmu_kit.description import DelayLine, Description
from fmu_kit.ports import Core, Port


class DelayCore(Core):
    """y(t) = u(t - delay) of the input held by the host, on any step grid."""

    MODEL = "Delay"
    DESCRIPTION = "Transport delay of one signal (the input as the host holds it)"
    DEFAULT_EXPERIMENT = (0.0, 1.0, 0.001)

    @classmethod
    def ports(cls) -> list[Port]:
        return [
            Port("delay", "parameter", "s", "Transport delay (> 0)", 0.035, min=1e-6, max=10.0),
            Port("y0", "parameter", "", "Output before start + delay", 0.0),
            Port("u", "input", "", "Signal in"),
            Port("y", "output", "", "Signal delayed by 'delay'"),
        ]

    def setup(self) -> None:
        self._delay = float(self.params["delay"])
        if not self._delay > 0:
            raise ValueError(f"delay must be positive, got {self._delay}")
        self._y0 = float(self.params["y0"])
        #: (t_j, u_j): the input held from t_j on, oldest first; only the newest entry at or
        #: before t - delay and the later ones are kept
        self._hist: deque[tuple[float, float]] = deque()

    def _tol(self, t: float) -> float:
        return 1e-9 * max(self._delay, abs(t))

    def value_at(self, t: float) -> float:
        """y(t): the input held at t - delay (y0 before the first step), for ``t`` at or after
        the current time (older inputs are not kept)."""
        tau = t - self._delay
        tol = self._tol(t)
        out = self._y0
        for tj, uj in self._hist:
            if tj > tau + tol:
                break
            out = uj
        return out

    def describe(self, h: float, stop: float | None = None) -> Description:
        """One DelayLine of delay / h steps (its current contents)."""
        n = round(self._delay / h)
        if n < 1 or abs(n * h - self._delay) > 1e-9 * max(self._delay, h):
            raise ValueError(f"delay {self._delay} s is not a positive multiple of the step "
                             f"{h} s (a DelayLine needs whole steps)")
        init = [self.value_at(self.t + i * h) for i in range(n)]
        line = DelayLine("line", "u", "y", n, init)
        return Description(self.MODEL, h, self.t, ["u"], ["y"], [line], {"y0": "line.init"})

    def outputs(self, u: np.ndarray) -> np.ndarray:
        hist = self._hist
        if hist and hist[0][0] <= self.t - self._delay + self._tol(self.t):
            return np.array([hist[0][1]])
        return np.array([self._y0])

    def advance(self, t: float, h: float, u: np.ndarray) -> None:
        hist = self._hist
        hist.append((t, float(u[0])))
        tau = t + h - self._delay + self._tol(t + h)
        while len(hist) > 1 and hist[1][0] <= tau:
            hist.popleft()
