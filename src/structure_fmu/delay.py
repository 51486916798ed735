"""A transport delay of one signal by a whole number of communication steps.

It realises a delayed connection of a scenario as a component, for hosts that have no
connection delays (an SSP exported by ``mdof export-ssp`` runs in fmpy or libcosim):

    y(t_k) = u(t_(k-n))  for k >= n,    y(t_k) = y0  for k < n,    n = delay / h,

where u(t_j) is the input held over step j (from t_j to t_(j+1)) and h the step size of the
host (fixed; a different step size later fails the step). The output does not depend on the
current input (n >= 1), so the delay is the same in a Gauss-Seidel master (ours) and in a
Jacobi master (fmpy's SSP runner, libcosim): in both, the input held over step j is the
source's output at t_j when the source output has no direct feedthrough. This is exactly the
master's delayed connection (docs/master.md), whose pre-history is the destination input's
start value (``y0``).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from fmu_kit.description import DelayLine, Description
from fmu_kit.ports import Core, Port


class DelayCore(Core):
    """y(t) = u(t - delay) on the host's fixed step grid."""

    MODEL = "Delay"
    DESCRIPTION = "Transport delay of one signal by a whole number of communication steps"
    DEFAULT_EXPERIMENT = (0.0, 1.0, 0.001)

    @classmethod
    def ports(cls) -> list[Port]:
        return [
            Port("delay", "parameter", "s", "Transport delay, a positive multiple of the host's "
                 "step size", 0.035),
            Port("y0", "parameter", "", "Output before start + delay", 0.0),
            Port("u", "input", "", "Signal in"),
            Port("y", "output", "", "Signal delayed by 'delay'"),
        ]

    def setup(self) -> None:
        self._delay = float(self.params["delay"])
        if not self._delay > 0:
            raise ValueError(f"delay must be positive, got {self._delay}")
        self._y0 = float(self.params["y0"])
        self._buf: deque[float] | None = None
        self._h = 0.0

    def describe(self, h: float, stop: float | None = None) -> Description:
        """One DelayLine of delay / h steps (its current contents)."""
        if self._buf is None:
            n = round(self._delay / h)
            if n < 1 or abs(n * h - self._delay) > 1e-9 * max(self._delay, h):
                raise ValueError(f"delay {self._delay} s is not a positive multiple of the step "
                                 f"{h} s")
            init = [self._y0] * n
        else:
            init = list(self._buf)
        line = DelayLine("line", "u", "y", len(init), init)
        return Description(self.MODEL, h, self.t, ["u"], ["y"], [line], {"y0": "line.init"})

    def outputs(self, u: np.ndarray) -> np.ndarray:
        return np.array([self._buf[0] if self._buf else self._y0])

    def advance(self, t: float, h: float, u: np.ndarray) -> None:
        if self._buf is None:
            n = round(self._delay / h)
            if n < 1 or abs(n * h - self._delay) > 1e-9 * max(self._delay, h):
                raise ValueError(f"delay {self._delay} s is not a positive multiple of the step "
                                 f"{h} s")
            self._buf = deque([self._y0] * n)
            self._h = h
        elif abs(h - self._h) > 1e-9 * self._h:
            raise ValueError(f"the step size changed from {self._h} s to {h} s; a delay needs "
                             "a fixed step")
        self._buf.append(float(u[0]))
        self._buf.popleft()
