"""The 3-story shear frame of NCEER-88-0025 (Table 5-I) and its exact discretization.

Equation of motion (report eq. 2-1, relative coordinates x, ground acceleration ag):

    M x'' + C x' + K x = F - M 1 ag

State z = [x, x']; z' = A z + B F + w ag with A = [[0, I], [-M^-1 K, -M^-1 C]],
B = [0; M^-1], w = [0; -1]. The absolute floor acceleration is x'' + ag = M^-1 (F - C x' - K x).
Story drifts are y = E x with E the first-difference matrix (eq. 2-2).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fmu_kit.description import Continuous, Description, Lti
from fmu_kit.ports import Core, Port, vector_from, vector_ports

from .structure import N_FLOORS, Structure, damping_ports, drift_matrix, structure_ports


def response_ports(n: int = N_FLOORS) -> list[Port]:
    """The ports every frame model shares (Frame, NonlinearFrame): ``ag`` and ``F[i]`` in;
    ``x``, ``v``, ``a`` (which depends on F), ``drift``, ``drift_velocity`` out, in SI."""
    f_in = tuple(f"F[{i}]" for i in range(1, n + 1))
    return ([Port("ag", "input", "m/s2", "Ground acceleration")]
            + vector_ports("F", n, "input", "N", "External (control) force on floor {i}")
            + vector_ports("x", n, "output", "m", "Displacement of floor {i} relative to the ground")
            + vector_ports("v", n, "output", "m/s", "Velocity of floor {i} relative to the ground")
            + vector_ports("a", n, "output", "m/s2", "Absolute acceleration of floor {i}",
                           depends=f_in)
            + vector_ports("drift", n, "output", "m", "Story drift of story {i}: x[i] - x[i-1]")
            + vector_ports("drift_velocity", n, "output", "m/s",
                           "Story drift velocity of story {i}"))


def initial_state_ports(n: int = N_FLOORS) -> list[Port]:
    """x0[i], v0[i]: a floor displaced by less than a story of a tall building (10 m), moving
    slower than 100 m/s (docs/models.md, "Ranges")."""
    return (vector_ports("x0", n, "parameter", "m", "Initial displacement of floor {i}",
                         min=-10.0, max=10.0)
            + vector_ports("v0", n, "parameter", "m/s", "Initial velocity of floor {i}",
                           min=-100.0, max=100.0))


class FrameCore(Core):
    """3-DOF shear frame driven by ground acceleration and floor forces."""

    MODEL = "Frame"
    DESCRIPTION = "3-story shear frame of NCEER-88-0025 (Table 5-I), exact ZOH discretization"
    DEFAULT_EXPERIMENT = (0.0, 10.0, 0.001)

    @classmethod
    def ports(cls) -> list[Port]:
        n = N_FLOORS
        modal = Structure().modal
        return (
            structure_ports()
            + initial_state_ports(n)
            + response_ports(n)
            + vector_ports("f", n, "calculatedParameter", "Hz", "Natural frequency of mode {i}",
                           modal.frequency_hz)
            + vector_ports("zeta", n, "calculatedParameter", "1", "Damping ratio of mode {i}",
                           modal.damping)
            + damping_ports()
        )

    def setup(self) -> None:
        p = self.params
        s = self.structure = Structure.from_params(p)
        n = s.n
        self.z = np.concatenate([vector_from(p, "x0", n), vector_from(p, "v0", n)])
        minv = np.linalg.inv(s.M)
        e = drift_matrix(n)
        zero = np.zeros((n, n))
        # y = Cy z + Dy u, u = [ag, F], y = [x, v, a, drift, drift_velocity]
        self._cy = np.block([[np.eye(n), zero], [zero, np.eye(n)],
                             [-minv @ s.K, -minv @ s.C], [e, zero], [zero, e]])
        dy = np.zeros((5 * n, 1 + n))
        dy[2 * n:3 * n, 1:] = minv
        self._cd = np.hstack([self._cy, dy])  # y = [Cy Dy] [z; u]: one product per call
        self._h = None

    def outputs(self, u: np.ndarray) -> np.ndarray:
        return self._cd @ np.concatenate((self.z, u))

    def advance(self, t: float, h: float, u: np.ndarray) -> None:
        if h != self._h:
            self._abd = np.hstack(self.structure.discrete(h))  # z+ = [Ad Bd] [z; u]
            self._h = h
        self.z = self._abd @ np.concatenate((self.z, u))

    def describe(self, h: float, stop: float | None = None) -> Description:
        """One Lti: the exact ZOH (Ad, Bd) of the step h, outputs x, v, a, drift,
        drift_velocity (a with feedthrough from ag and F), x0 the current state."""
        ad, bd = self.structure.discrete(h)
        lti = Lti("frame", self.input_names, self.output_names, ad, bd, self._cd[:, :ad.shape[0]],
                  self._cd[:, ad.shape[0]:], self.z)
        return Description(self.MODEL, h, self.t, self.input_names, self.output_names, [lti])

    def continuous(self) -> Continuous:
        """The frame before its ZOH (eq. 2-1): z' = A z + [w B] [ag; F], y as in describe;
        states x[i], v[i] (nominal 1 mm, 10 mm/s: the laboratory's amplitudes)."""
        a, b, w = self.structure.state_space
        n = self.structure.n
        nx = 2 * n
        states = [f"x[{i}]" for i in range(1, n + 1)] + [f"v[{i}]" for i in range(1, n + 1)]
        return Continuous(self.MODEL, self.input_names, self.output_names, states, a,
                          np.column_stack([w, b]), self._cd[:, :nx], self._cd[:, nx:],
                          self.z.copy(), np.array([1e-3] * n + [1e-2] * n),
                          {s: "m" if s.startswith("x") else "m/s" for s in states})

    def calculated(self) -> dict[str, Any]:
        m = self.structure.modal
        out = {f"f[{i + 1}]": float(m.frequency_hz[i]) for i in range(self.structure.n)}
        out.update({f"zeta[{i + 1}]": float(m.damping[i]) for i in range(self.structure.n)})
        return out
