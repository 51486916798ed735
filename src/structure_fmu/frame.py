"""The 3-story shear frame of NCEER-88-0025 (Table 5-I) and its exact discretization.

Equation of motion (report eq. 2-1, relative coordinates x, ground acceleration ag):

    M x'' + C x' + K x = F - M 1 ag

State z = [x, x']; z' = A z + B F + w ag with A = [[0, I], [-M^-1 K, -M^-1 C]],
B = [0; M^-1], w = [0; -1]. The absolute floor acceleration is x'' + ag = M^-1 (F - C x' - K x).
Story drifts are y = E x with E the first-difference matrix (eq. 2-2).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import scipy.linalg as sla

from .lti import zoh
from .ports import Core, Port, matrix_from, matrix_ports, vector_from, vector_ports
from .units import LB_PER_IN, LB_S2_PER_IN, LB_S_PER_IN

N_FLOORS = 3

# Table 5-I, in the report's units (lb, in, s).
M_REPORT = 5.6 * np.eye(3)  # lb s^2/in
K_REPORT = np.array([[15649.0, -9370.0, 2107.0], [-9370.0, 17250.0, -9274.0],
                     [2107.0, -9274.0, 7612.0]])  # lb/in
C_REPORT = np.array([[2.185, -0.327, 0.352], [-0.327, 2.608, -0.015],
                     [0.352, -0.015, 2.497]])  # lb s/in
KC_REPORT = 2124.0  # lb/in, tendon stiffness
ALPHA_DEG = 36.0  # tendon inclination
WEIGHT_LB = 6250.0  # total weight of the model (Fig. 5-1)

# The same in SI.
M_SI = M_REPORT * LB_S2_PER_IN  # kg
K_SI = K_REPORT * LB_PER_IN  # N/m
C_SI = C_REPORT * LB_S_PER_IN  # N s/m
KC_SI = KC_REPORT * LB_PER_IN  # N/m
ALPHA_SI = float(np.radians(ALPHA_DEG))  # rad


def drift_matrix(n: int = N_FLOORS) -> np.ndarray:
    """E with drift_i = x_i - x_(i-1) (x_0 = 0, the ground)."""
    return np.eye(n) - np.eye(n, k=-1)


@dataclass(frozen=True)
class Modal:
    """Modal properties of the damped frame."""

    frequency_hz: np.ndarray  # natural frequencies |lambda| / 2 pi of the damped system
    damping: np.ndarray  # damping ratios -Re(lambda)/|lambda| (fraction, not %)
    undamped_hz: np.ndarray  # sqrt of the eigenvalues of (K, M), / 2 pi
    shapes: np.ndarray  # mass-normalized undamped mode shapes, columns (Phi^T M Phi = I)


@dataclass(frozen=True, eq=False)
class Structure:
    """Mass, damping and stiffness of the frame plus the tendon geometry, in SI.

    Defaults are Table 5-I converted to SI.
    """

    M: np.ndarray = field(default_factory=lambda: M_SI.copy())
    K: np.ndarray = field(default_factory=lambda: K_SI.copy())
    C: np.ndarray = field(default_factory=lambda: C_SI.copy())
    kc: float = KC_SI
    alpha: float = ALPHA_SI

    @property
    def n(self) -> int:
        return self.M.shape[0]

    @property
    def tendon_gain(self) -> float:
        """Force on floor 1 per unit actuator stroke: 4 kc cos(alpha) (N/m)."""
        return 4.0 * self.kc * np.cos(self.alpha)

    @cached_property
    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, w): z' = A z + B F + w ag (eq. 2-1)."""
        n = self.n
        minv = np.linalg.inv(self.M)
        a = np.block([[np.zeros((n, n)), np.eye(n)], [-minv @ self.K, -minv @ self.C]])
        b = np.vstack([np.zeros((n, n)), minv])
        w = np.concatenate([np.zeros(n), -np.ones(n)])
        return a, b, w

    @cached_property
    def modal(self) -> Modal:
        """Frequencies, damping ratios and mass-normalized mode shapes."""
        a, _, _ = self.state_space
        lam = np.linalg.eigvals(a)
        lam = lam[lam.imag > 0]
        lam = lam[np.argsort(np.abs(lam))]
        w2, phi = sla.eigh(self.K, self.M)
        phi = phi * np.sign(phi[0])  # first-floor component positive
        return Modal(np.abs(lam) / (2 * np.pi), -lam.real / np.abs(lam),
                     np.sqrt(w2) / (2 * np.pi), phi)

    def discrete(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        """(Ad, Bd) for inputs [ag, F_1..F_n] held over a step h; cached per h."""
        cache = self.__dict__.setdefault("_zoh_cache", {})
        if h not in cache:
            a, b, w = self.state_space
            cache[h] = zoh(a, np.column_stack([w, b]), h)
        return cache[h]

    @classmethod
    def from_params(cls, p: dict[str, Any]) -> Structure:
        """Build from flat FMU-style parameters (``M[i,j]``, ``K[i,j]``, ``C[i,j]``, kc, alpha)."""
        kw: dict[str, Any] = {}
        for name in ("M", "K", "C"):
            if f"{name}[1,1]" in p:
                kw[name] = matrix_from(p, name, (N_FLOORS, N_FLOORS))
        for name in ("kc", "alpha"):
            if name in p:
                kw[name] = float(p[name])
        return cls(**kw)


def structure_ports() -> list[Port]:
    """The structure parameter set shared by the Frame and the model-based controllers."""
    return (matrix_ports("M", M_SI, "kg", "Mass matrix")
            + matrix_ports("K", K_SI, "N/m", "Stiffness matrix")
            + matrix_ports("C", C_SI, "N.s/m", "Damping matrix"))


def tendon_ports() -> list[Port]:
    """Tendon stiffness and inclination (Table 5-I), shared by ActiveTendon and controllers."""
    return [Port("kc", "parameter", "N/m", "Tendon stiffness", KC_SI),
            Port("alpha", "parameter", "rad", "Tendon inclination", ALPHA_SI)]


class FrameCore(Core):
    """3-DOF shear frame driven by ground acceleration and floor forces."""

    MODEL = "Frame"
    DESCRIPTION = "3-story shear frame of NCEER-88-0025 (Table 5-I), exact ZOH discretization"
    DEFAULT_EXPERIMENT = (0.0, 10.0, 0.001)

    @classmethod
    def ports(cls) -> list[Port]:
        n = N_FLOORS
        f_in = tuple(f"F[{i}]" for i in range(1, n + 1))
        modal = Structure().modal
        return (
            structure_ports()
            + vector_ports("x0", n, "parameter", "m", "Initial displacement of floor {i}")
            + vector_ports("v0", n, "parameter", "m/s", "Initial velocity of floor {i}")
            + [Port("ag", "input", "m/s2", "Ground acceleration")]
            + vector_ports("F", n, "input", "N", "External (control) force on floor {i}")
            + vector_ports("x", n, "output", "m", "Displacement of floor {i} relative to the ground")
            + vector_ports("v", n, "output", "m/s", "Velocity of floor {i} relative to the ground")
            + vector_ports("a", n, "output", "m/s2", "Absolute acceleration of floor {i}",
                           depends=f_in)
            + vector_ports("drift", n, "output", "m", "Story drift of story {i}: x[i] - x[i-1]")
            + vector_ports("drift_velocity", n, "output", "m/s", "Story drift velocity of story {i}")
            + vector_ports("f", n, "calculatedParameter", "Hz", "Natural frequency of mode {i}",
                           modal.frequency_hz)
            + vector_ports("zeta", n, "calculatedParameter", "1", "Damping ratio of mode {i}",
                           modal.damping)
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

    def calculated(self) -> dict[str, Any]:
        m = self.structure.modal
        out = {f"f[{i + 1}]": float(m.frequency_hz[i]) for i in range(self.structure.n)}
        out.update({f"zeta[{i + 1}]": float(m.damping[i]) for i in range(self.structure.n)})
        return out
