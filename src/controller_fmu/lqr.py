"""Classical linear optimal (Riccati) control in modal coordinates (report Sections 2.1, 3, 4).

Design (done inside the FMU at initialization, from the structure's parameter set):

* plant: the frame in modal coordinates (eq. 3-1, mass-normalized undamped shapes Phi),
  restricted to the controlled modes c (eq. 3-3): eta_c'' + C_cc eta_c' + K_cc eta_c =
  Phi_c^T b u, with u the actuator stroke and b = [4 kc cos(alpha), 0, 0] the floor force per
  unit stroke (Table 5-II); the coupling of the controlled to the residual modes through the
  non-proportional damping is dropped (the reduced-order model of Section 3; with all three
  modes nothing is dropped and the design equals the full-state one);
* weights: Q on the physical state z = [x, v] (floor displacements and velocities relative to
  the ground, eq. 2-1), default Q = [[K, 0], [0, 0]] (Table 5-II), restricted to the modes as
  T_c^T Q T_c with z = blockdiag(Phi_c, Phi_c) [eta_c, eta_c']; R = 20 kc (Table 5-II);
* gains: u = -g1 . eta_c - g2 . eta_c' (eq. 3-5) from the steady-state Riccati equation
  (eq. 2-5, scipy.linalg.solve_continuous_are), G = R^-1 B^T P (eq. 2-4);
* reconstruction of eta_c from the measured story drifts (eq. 3-6 from all stories, eq. 3-9
  from fewer), :func:`controller_fmu.modal.reconstruction_matrix`;
* time-delay compensation by phase shift per controlled mode (eq. 4-2) at the designed
  closed-loop modal frequency, for one delay, one delay per mode, or a pure delay plus the
  phase delay of an analog Butterworth filter at each mode's frequency.

The six numbers of Table 5-II multiply z = [x1, x2, x3, v1, v2, v3] (u in inches, x in inches,
v in in/s): u = -G z. In SI the numbers are the same (m/m and m s/m): the report's units
cancel. docs/lqr.md has the derivation and the comparison with Table 5-II.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
import scipy.linalg as sla

from fmu_kit.description import Description, Lti, Sampled
from fmu_kit.ports import Core, Port, vector_ports
from fmu_kit.sampling import SampleClock
from structure_fmu.structure import (
    N_FLOORS,
    Structure,
    damping_ports,
    drift_matrix,
    structure_ports,
    tendon_ports,
)

from . import modal
from .phase_shift import compensation_delays, compensation_from, compensation_ports


@dataclass(frozen=True)
class LqrDesign:
    """A modal LQR design and the law it implements.

    Attributes
    ----------
    modes : (nc,) int array
        Controlled modes, 0-based.
    g1, g2 : (nc,) arrays
        Designed modal displacement and velocity gains (eq. 3-5), u in m per modal unit.
    omega : (nc,) array
        Designed closed-loop frequencies |s| of the controlled modes (reduced model), rad/s:
        the frequencies at which the phase shift is computed.
    zeta : (nc,) array
        Designed damping ratios of the controlled modes (reduced model).
    tau : (nc,) array
        Compensation delay per controlled mode (s).
    g1c, g2c : (nc,) arrays
        Compensated modal gains (eq. 4-2); equal to g1, g2 when tau = 0.
    recon : (nc, n) array
        eta_c = recon d: reconstruction from the story drifts (eq. 3-6 / 3-9).
    gain, gain_comp : (1, 2n) arrays
        Designed and compensated laws on z = [x, v] (u = -G z), as in Table 5-II.
    gain_drift, gain_comp_drift : (1, 2n) arrays
        The same laws on the measured y = [d, d'] (what the controller computes).
    closed_loop : modal.LoopModes
        The full frame under the designed law, undelayed and continuous (eq. 2-7).
    """

    modes: np.ndarray
    g1: np.ndarray
    g2: np.ndarray
    omega: np.ndarray
    zeta: np.ndarray
    tau: np.ndarray
    g1c: np.ndarray
    g2c: np.ndarray
    recon: np.ndarray
    gain: np.ndarray
    gain_comp: np.ndarray
    gain_drift: np.ndarray
    gain_comp_drift: np.ndarray
    closed_loop: modal.LoopModes


def default_q(s: Structure, q_stiffness: float = 1.0, q_mass: float = 0.0) -> np.ndarray:
    """Q = q_stiffness [[K, 0], [0, 0]] + q_mass [[0, 0], [0, M]] on z = [x, v] (Table 5-II)."""
    n = s.n
    q = np.zeros((2 * n, 2 * n))
    q[:n, :n] = q_stiffness * s.K
    q[n:, n:] = q_mass * s.M
    return q


def riccati_modal(mm: modal.ModalModel, modes: np.ndarray, q: np.ndarray,
                  r: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Modal LQR of the controlled modes: (g1, g2, closed-loop poles of the reduced model).

    Parameters
    ----------
    mm : ModalModel
        From :func:`controller_fmu.modal.modal_model`.
    modes : (nc,) int array
        Controlled modes, 0-based.
    q : (2n, 2n) array
        Weight on the physical state z = [x, v]; restricted to the modes (docs/lqr.md).
    r : float
        Weight on the stroke (N/m).
    """
    c = np.asarray(modes, dtype=int)
    nc = len(c)
    phi_c = mm.phi[:, c]
    a = np.block([[np.zeros((nc, nc)), np.eye(nc)],
                  [-mm.k_bar[np.ix_(c, c)], -mm.c_bar[np.ix_(c, c)]]])
    b = np.concatenate([np.zeros(nc), mm.b_bar[c]])[:, None]
    t = sla.block_diag(phi_c, phi_c)
    qm = t.T @ q @ t
    p = sla.solve_continuous_are(a, b, 0.5 * (qm + qm.T), np.array([[r]]))
    g = (b.T @ p / r)[0]
    lam = np.linalg.eigvals(a - b @ g[None, :])
    lam = lam[lam.imag > 0]
    if len(lam) != nc:  # was: a numpy broadcasting error in the compensation
        raise ValueError(f"the weights make {nc - len(lam)} of the {nc} controlled modes "
                         "overdamped (a real closed-loop pole pair): the modal law and its phase "
                         "shift need oscillatory modes; lower q_mass or q_stiffness, or raise "
                         "r_over_kc")
    return g[:nc], g[nc:], lam[np.argsort(np.abs(lam))]


def design_lqr(s: Structure, modes: list[int] | np.ndarray = (0, 1, 2),
               measured: list[bool] | np.ndarray = (True, True, True),
               q: np.ndarray | None = None, r: float | None = None,
               tau: float | np.ndarray = 0.0, filter_order: int = 0,
               filter_cutoff: float = 5.0) -> LqrDesign:
    """Design the modal LQR of the report for ``s`` and assemble the implemented law.

    Parameters
    ----------
    s : Structure
        M, K, C, kc, alpha (SI).
    modes : sequence of int
        Controlled modes, 0-based (e.g. ``[0]`` or ``[0, 1, 2]``).
    measured : sequence of bool
        Story drifts (and drift velocities) used for the reconstruction.
    q, r : optional
        Weights; default Q = [[K, 0], [0, 0]], R = 20 kc (Table 5-II).
    tau : float or (nc,) array
        Delay(s) compensated per controlled mode (eq. 4-2); 0: no compensation.
    filter_order, filter_cutoff : int, float
        Also compensate the phase delay of this Butterworth filter at each mode's designed
        frequency (0: no filter).
    """
    modes = np.sort(np.asarray(modes, dtype=int))  # the poles come sorted by frequency
    if modes.size == 0:
        raise ValueError("no controlled mode: set at least one controlled[i] true")
    if modes.min() < 0 or modes.max() >= s.n or len(set(modes.tolist())) != modes.size:
        raise ValueError(f"controlled modes must be distinct and in 1..{s.n}, got {modes + 1}")
    mm = modal.modal_model(s)
    q = default_q(s) if q is None else np.asarray(q, dtype=float)
    r = 20.0 * s.kc if r is None else float(r)
    if r <= 0:
        raise ValueError(f"the control weight R must be > 0, got {r}")
    g1, g2, poles = riccati_modal(mm, modes, q, r)
    f_hz, zeta = modal.mode_properties(poles)
    delays = compensation_delays(tau, f_hz, filter_order, filter_cutoff)
    if (delays < 0).any():
        raise ValueError(f"compensation delays must be >= 0, got {delays}")
    g1c, g2c = modal.compensate_modes(g1, g2, np.abs(poles), delays)
    recon = modal.reconstruction_matrix(mm.psi, modes, measured)
    e = drift_matrix(s.n)
    eye = np.eye(s.n)
    gain = modal.modal_law(g1, g2, recon, e)
    gain_comp = modal.modal_law(g1c, g2c, recon, e)
    return LqrDesign(modes, g1, g2, np.abs(poles), zeta, delays, g1c, g2c, recon, gain,
                     gain_comp, modal.modal_law(g1, g2, recon, eye),
                     modal.modal_law(g1c, g2c, recon, eye), modal.continuous_modes(s, gain))


@lru_cache(maxsize=1)
def _reference_design() -> LqrDesign:
    """Table 5-I, three modes: the start values of the calculated parameters."""
    return design_lqr(Structure())


class LqrControllerCore(Core):
    """Modal Riccati feedback of the measured story drifts to the actuator stroke command."""

    MODEL = "LqrController"
    DESCRIPTION = ("Classical linear optimal control (NCEER-88-0025 Sec. 2.1, 3, 4): modal Riccati "
                   "design at initialization, eq. 3-6/3-9 reconstruction, phase-shift compensation")

    @classmethod
    def ports(cls) -> list[Port]:
        n = N_FLOORS
        d_in = tuple(f"drift[{i}]" for i in range(1, n + 1))
        v_in = tuple(f"drift_velocity[{i}]" for i in range(1, n + 1))
        design = _reference_design()
        z_unit = ["1"] * n + ["s"] * n
        return (
            structure_ports() + tendon_ports()
            + vector_ports("controlled", n, "parameter", "", "Mode {i} is controlled", True,
                           type="Boolean")
            + vector_ports("measured", n, "parameter", "",
                           "Story {i} drift and drift velocity are used to reconstruct the modes "
                           "(all: eq. 3-6; fewer: eq. 3-9)", True, type="Boolean")
            + [Port("q_stiffness", "parameter", "1", "Q = q_stiffness [[K,0],[0,0]] + "
                    "q_mass [[0,0],[0,M]] on [x, v] (Table 5-II: 1)", 1.0, min=0.0, max=1e6),
               Port("q_mass", "parameter", "1", "Weight of the kinetic-energy term of Q "
                    "(Table 5-II: 0)", 0.0, min=0.0, max=1e6),
               Port("r_over_kc", "parameter", "1", "R = r_over_kc * kc (Table 5-II: 20)", 20.0,
                    min=1e-6, max=1e6)]
            + compensation_ports(n, "every controlled mode")
            + [Port("sample_period", "parameter", "s", "The controller samples its inputs every "
                    "sample_period and holds u in between (0: at every communication point)", 0.0,
                    min=0.0, max=1.0)]
            + vector_ports("drift", n, "input", "m", "Measured drift of story {i}")
            + vector_ports("drift_velocity", n, "input", "m/s",
                           "Measured drift velocity of story {i}")
            + [Port("u", "output", "m", "Actuator stroke command", depends=d_in + v_in)]
            + [Port(f"G[{i + 1}]", "calculatedParameter", z_unit[i],
                    f"Designed gain on {'xv'[i // n]}{i % n + 1} (floor displacement/velocity "
                    "relative to the ground), u = -G z; the same number in in/in, in.s/in "
                    "(Table 5-II)", float(design.gain[0, i])) for i in range(2 * n)]
            + [Port(f"Gc[{i + 1}]", "calculatedParameter", z_unit[i],
                    f"Implemented (compensated) gain on {'xv'[i // n]}{i % n + 1}",
                    float(design.gain_comp[0, i])) for i in range(2 * n)]
            + vector_ports("f", n, "calculatedParameter", "Hz",
                           "Closed-loop frequency of mode {i}, designed law, no delay",
                           design.closed_loop.frequency_hz)
            + vector_ports("zeta", n, "calculatedParameter", "1",
                           "Closed-loop damping ratio of mode {i}, designed law, no delay",
                           design.closed_loop.damping)
            + vector_ports("tau", n, "calculatedParameter", "s",
                           "Delay compensated in mode {i} (0 for an uncontrolled mode)",
                           0.0)
            + damping_ports()  # the structure set's damping model, declared last
        )

    def setup(self) -> None:
        p = self.params
        n = N_FLOORS
        s = Structure.from_params(p)
        modes = [i for i in range(n) if p[f"controlled[{i + 1}]"]]
        measured = [bool(p[f"measured[{i + 1}]"]) for i in range(n)]
        tau, order, cutoff = compensation_from(p, n)
        if np.ndim(tau):
            tau = tau[modes]  # per controlled mode
        self.design = design_lqr(
            s, modes, measured, default_q(s, float(p["q_stiffness"]), float(p["q_mass"])),
            float(p["r_over_kc"]) * s.kc, tau, order, cutoff)
        self._k = -self.design.gain_comp_drift[0]
        self.period = float(p["sample_period"])
        if self.period < 0:
            raise ValueError(f"sample_period must be >= 0, got {self.period}")
        self.clock = SampleClock(self.t, self.period)  # fmu_kit.sampling: the one rule
        self.held = 0.0

    def describe(self, h: float, stop: float | None = None) -> Description:
        """A Sampled block (period ``sample_period``, 0: every point) around the static gain
        -Gc on [drift, drift_velocity] (the compensated Riccati law, baked)."""
        law = Lti.gain("law", self.input_names, self.output_names, self._k[None, :])
        hold = Sampled("sampler", self.input_names, self.output_names, [law], self.period,
                       self.clock.start, [self.held])
        return Description(self.MODEL, h, self.t, self.input_names, self.output_names, [hold])

    def outputs(self, u: np.ndarray) -> np.ndarray:
        return np.array([self._k @ u if self.clock.due(self.t) else self.held])

    def advance(self, t: float, h: float, u: np.ndarray) -> None:
        if self.period and self.clock.take(t, h):
            self.held = float(self._k @ u)  # every instant of the step sees the same held u

    def calculated(self) -> dict[str, Any]:
        d = self.design
        out: dict[str, Any] = {}
        for i in range(2 * N_FLOORS):
            out[f"G[{i + 1}]"] = float(d.gain[0, i])
            out[f"Gc[{i + 1}]"] = float(d.gain_comp[0, i])
        tau = np.zeros(N_FLOORS)
        tau[d.modes] = d.tau
        for i in range(N_FLOORS):
            out[f"f[{i + 1}]"] = float(d.closed_loop.frequency_hz[i])
            out[f"zeta[{i + 1}]"] = float(d.closed_loop.damping[i])
            out[f"tau[{i + 1}]"] = float(tau[i])
        return out


