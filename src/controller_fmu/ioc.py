"""Instantaneous optimal control (Yang et al. 1987; report Section 2.2, eqs. 2-9 to 2-15, 5-1).

Derivation: ``docs/instantaneous.md`` (the report's OCR garbled eqs. 2-10 to 2-15). In short,
with z = [x, x'] the floor state, y = E z the drift state (eq. 2-2), c the actuator stroke
(tendon force = 4 kc cos(alpha) c) and B_c = B b the state input of one unit of stroke, the
performance index J(t) = y'Qy + F'RF (eq. 2-9, F the tendon force) is minimized at each
instant subject to Yang's trapezoidal recursion over the sample period h:

    z(t) = p(t - h) + (h/2) (B_c c(t) + w ag(t)),          p = T d (the report's d, eq. 2-11)
    p(t) = e^{A h} (p(t - h) + h (B_c c(t) + w ag(t)))                           (2-11a)
    p(t) = e^{A h} (z_measured(t) + (h/2) (B_c c(t) + w ag(t)))                  (2-11b)

which gives the closed-loop law c = -G z, G = (dt/2) (Q/R) (E B_F)' Q_hat E / g_t, with B_F the
state input of one newton on floor 1, Q_hat = diag(1, beta, beta, 1, beta, beta) (eq. 5-1) and
g_t = 4 kc cos(alpha). The three algorithms are the same law applied to three estimates z_hat
of the current state, each affine in the command:

* closed loop (eq. 2-12):      z_hat = z_measured
* open loop (eq. 2-10):        z_hat = p(t-h) + (h/2)(w ag + B_c c)
* open-closed loop (2-13/14):  z_hat = (z_measured + p(t-h) + (h/2)(w ag + B_c c)) / 2

and c = -G z_hat solved for c. On a plant that is itself the trapezoidal recursion the three
estimates coincide, so the three algorithms give the same command (eq. 2-15). ``dt`` (the Δt
of the gain) is a design parameter; the recursion runs at the sample period h. With dt = h
the formulas are Yang's exactly.

Delay compensation (Section 4, eq. 4-2): the command sent is c_out = -G' z_hat, with G' the
gain G phase-shifted per mode (modal reconstruction from all floors); the recursion is driven
by the ideal command -G z_hat, the force the compensated, delayed loop is designed to apply.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any, ClassVar

import numpy as np

from fmu_kit.description import Description, Lti, Sampled
from fmu_kit.ports import Core, Port, vector_ports
from fmu_kit.sampling import SampleClock
from fmu_kit.units import LB2_S2_PER_IN2
from structure_fmu.structure import (
    N_FLOORS,
    Structure,
    damping_ports,
    drift_matrix,
    structure_ports,
    tendon_ports,
)

from .modal import (
    LoopModes,
    compensate_modes,
    continuous_modes,
    drift_gain_to_state,
    input_vector,
    modal_law,
    modal_model,
    reconstruction_matrix,
)
from .phase_shift import compensation_delays, compensation_from, compensation_ports

#: The report's experimental weight ratio, Q/R = 5e4 lb^2 s^2/in^2 (Section 5.3), in SI.
Q_OVER_R_REPORT = 5e4
Q_OVER_R_SI = Q_OVER_R_REPORT * LB2_S2_PER_IN2
#: The Δt of the gain that reproduces Table 5-III (docs/instantaneous.md, README).
DT_GAIN = 0.02

def weight_matrix(beta: float, n: int = N_FLOORS) -> np.ndarray:
    """Q / Q_1 of eq. 5-1: diag(1, beta, .., beta) on the drifts and again on their velocities."""
    q = np.full(n, float(beta))
    q[0] = 1.0
    return np.diag(np.concatenate([q, q]))


def ioc_gain(s: Structure, q_over_r: float, beta: float, dt: float) -> np.ndarray:
    """Closed-loop gain G (1 x 2n) of eq. 2-12 on z = [x, v], command = actuator stroke.

    F = -(dt/2) R^-1 (E B_F)' Q E z with B_F = [0; M^-1 e_1] the state input of the tendon force
    (eq. 2-12 with y = E z) and Q = Q_1 diag(1, beta, beta, 1, beta, beta) (eq. 5-1); the stroke
    is F / (4 kc cos alpha).

    Parameters
    ----------
    s : Structure
        The controller's model of the frame.
    q_over_r : float
        Q_1 / R in N^2 s^2/m^2 (lb^2 s^2/in^2 in the report's units, see the docs).
    beta : float
        Weight of stories 2..n relative to story 1 (eq. 5-1).
    dt : float
        The Δt of the gain (s).
    """
    n = s.n
    _, b_floor, _ = s.state_space
    e2 = np.kron(np.eye(2), drift_matrix(n))
    b_y = e2 @ b_floor[:, 0]  # drift-state input of 1 N on floor 1
    g_y = 0.5 * dt * q_over_r * (b_y @ weight_matrix(beta, n))  # force per unit of y
    return drift_gain_to_state(g_y / s.tendon_gain, n)


@dataclass(frozen=True)
class IocDesign:
    """The law an instantaneous optimal controller implements.

    Attributes
    ----------
    gain, gain_comp : (1, 2n) arrays
        Designed (eq. 2-12) and phase-shift compensated (eq. 4-2) gains on z = [x, v],
        stroke = -G z.
    closed_loop : modal.LoopModes
        The frame under the designed law, continuous and undelayed (eq. 2-7).
    tau : (n,) array
        Delay compensated in each mode (s).
    """

    gain: np.ndarray
    gain_comp: np.ndarray
    closed_loop: LoopModes
    tau: np.ndarray


def design_ioc(s: Structure, q_over_r: float = Q_OVER_R_SI, beta: float = 0.0,
               dt: float = DT_GAIN, tau: float | np.ndarray = 0.0, filter_order: int = 0,
               filter_cutoff: float = 5.0) -> IocDesign:
    """Gain of eq. 2-12 and its per-mode phase-shift compensation (eq. 4-2).

    Every mode is reconstructed from all stories (eq. 3-6, exact), its gains g1 = G_x Phi,
    g2 = G_v Phi are shifted for the delay ``tau`` (plus the phase delay of a Butterworth
    filter of ``filter_order``, as :func:`controller_fmu.phase_shift.compensation_delays`) at the
    mode's designed closed-loop frequency (its undamped one if the law overdamps it), and
    mapped back to z, as the LQR controller does.

    Parameters
    ----------
    s : Structure
        The controller's model of the frame.
    q_over_r, beta, dt : float
        As :func:`ioc_gain`.
    tau : float or (n,) array
        Delay(s) compensated (s), one for all modes or one per mode; 0: none.
    filter_order, filter_cutoff : int, float
        Also compensate that filter's phase delay per mode (0: no filter).
    """
    n = s.n
    gain = ioc_gain(s, q_over_r, beta, dt)
    loop = continuous_modes(s, gain)
    mm = modal_model(s)
    # a mode the law overdamps has no closed-loop frequency: shift it at its undamped one
    f_hz = np.where(np.isfinite(loop.frequency_hz), loop.frequency_hz, mm.omega / (2 * np.pi))
    omega = 2 * np.pi * f_hz
    delays = compensation_delays(tau, f_hz, filter_order, filter_cutoff)
    if (delays < 0).any():
        raise ValueError(f"compensation delays must be >= 0, got {delays}")
    g1, g2 = gain[0, :n] @ mm.phi, gain[0, n:] @ mm.phi
    g1c, g2c = compensate_modes(g1, g2, omega, delays)
    recon = reconstruction_matrix(mm.phi, np.arange(n), np.ones(n, dtype=bool))
    return IocDesign(gain, modal_law(g1c, g2c, recon, np.eye(n)), loop, delays)


@lru_cache(maxsize=1)
def _reference_design() -> IocDesign:
    """The defaults (Table 5-I, Q/R = 5e4 lb^2 s^2/in^2, beta = 0, dt = 0.02 s, no delay)."""
    return design_ioc(Structure())


class IocCore(Core):
    """Shared core of the three instantaneous optimal algorithms (not an FMU itself).

    Subclasses choose the state estimate: :attr:`W_MEASURED` and :attr:`W_PREDICTED` are the
    weights of the measured state and of the trapezoidal prediction in z_hat (they sum to 1).
    """

    W_MEASURED: ClassVar[float] = 1.0
    W_PREDICTED: ClassVar[float] = 0.0
    #: expose ``measured_update`` (eq. 2-11b) with the uncorrected eq. 2-11a as the option
    RECURSION_OPTION: ClassVar[bool] = False

    @classmethod
    def ports(cls) -> list[Port]:
        n = N_FLOORS
        d_in = tuple(f"drift[{i}]" for i in range(1, n + 1))
        v_in = tuple(f"drift_velocity[{i}]" for i in range(1, n + 1))
        depends = ((d_in + v_in) if cls.W_MEASURED else ()) + (("ag",) if cls.W_PREDICTED else ())
        ref = _reference_design()
        z_unit = ["1"] * n + ["s"] * n
        option = ([Port("measured_update", "parameter", "",
                        "d(t) from the measured state, eq. 2-11b (false: uncorrected eq. 2-11a)",
                        True, type="Boolean"),
                   Port("recursion_sent_command", "parameter", "",
                        "Drive the d(t) recursion with the compensated command sent instead of "
                        "the designed one (with 2-11a and a phase shift: an unstable recursion)",
                        False, type="Boolean")] if cls.RECURSION_OPTION else [])
        return (
            structure_ports() + tendon_ports()
            + [Port("Q_over_R", "parameter", "N2.s2/m2",
                    "Weight ratio Q/R of story 1 (5e4 lb^2 s^2/in^2 = 1.53e9 N^2 s^2/m^2)",
                    Q_OVER_R_SI, min=0.0, max=1e15),
               Port("beta", "parameter", "1", "Weight of stories 2 and 3 relative to story 1 "
                    "(eq. 5-1)", 0.0, min=0.0, max=100.0),
               Port("dt", "parameter", "s", "The time step Δt in the gain (dt/2) R^-1 B'E'QE",
                    DT_GAIN, min=1e-5, max=1.0),
               Port("sample_period", "parameter", "s",
                    "Controller sample period h, the step of the recursion (> 0; samples at "
                    "start + j h whatever the communication step)", 0.001, min=1e-5, max=1.0)]
            + option
            + compensation_ports(n)
            + vector_ports("drift", n, "input", "m", "Measured drift of story {i}")
            + vector_ports("drift_velocity", n, "input", "m/s",
                           "Measured drift velocity of story {i}")
            + [Port("ag", "input", "m/s2", "Ground acceleration"
                    + ("" if cls.W_PREDICTED else " (not used by the closed-loop law)")),
               Port("u", "output", "m", "Actuator stroke command (tendon force / (4 kc cos "
                    "alpha))", depends=depends)]
            + [Port(f"G[{i + 1}]", "calculatedParameter", z_unit[i],
                    f"Designed gain on {'xv'[i // n]}{i % n + 1} (floor displacement/velocity "
                    "relative to the ground), u = -G z (eq. 2-12)", float(ref.gain[0, i]))
               for i in range(2 * n)]
            + [Port(f"Gc[{i + 1}]", "calculatedParameter", z_unit[i],
                    f"Compensated gain on {'xv'[i // n]}{i % n + 1} (eq. 4-2)",
                    float(ref.gain_comp[0, i])) for i in range(2 * n)]
            + vector_ports("f", n, "calculatedParameter", "Hz",
                           "Closed-loop frequency of mode {i}, designed law, no delay",
                           ref.closed_loop.frequency_hz)
            + vector_ports("zeta", n, "calculatedParameter", "1",
                           "Closed-loop damping ratio of mode {i}, designed law, no delay",
                           ref.closed_loop.damping)
            + vector_ports("tau", n, "calculatedParameter", "s", "Delay compensated in mode {i}",
                           0.0)
            + damping_ports()  # the structure set's damping model, declared last
        )

    def setup(self) -> None:
        p = self.params
        n = N_FLOORS
        s = self.structure = Structure.from_params(p)
        self.q_over_r, self.beta, self.dt = (float(p["Q_over_R"]), float(p["beta"]),
                                             float(p["dt"]))
        self.period = float(p["sample_period"])
        if self.q_over_r < 0 or self.beta < 0:
            raise ValueError("Q_over_R and beta must be >= 0")
        if self.dt <= 0 or self.period <= 0:
            raise ValueError("dt and sample_period must be > 0")
        self.design = design_ioc(s, self.q_over_r, self.beta, self.dt,
                                 *compensation_from(p, n))
        self.measured_update = bool(p.get("measured_update", True))
        self.sent_in_recursion = bool(p.get("recursion_sent_command", False))
        self.gain = self.design.gain[0]
        self.gain_out = self.design.gain_comp[0]
        _, b_floor, w = s.state_space
        h = self.period
        self.b_c = b_floor @ input_vector(s)  # state input of one unit of stroke
        self.phi_h = s.discrete(h)[0]  # e^{A h} = T exp(theta h) T^-1
        self.w = w
        self.e_inv = np.linalg.inv(drift_matrix(n))
        # z_hat = a + k c, with k fixed: k = W_PREDICTED (h/2) B_c
        self.k = self.W_PREDICTED * 0.5 * h * self.b_c
        self.gk = float(self.gain @ self.k)
        self.p = np.zeros(2 * n)  # T d(t - h), eq. 2-11
        self.held = 0.0
        self.clock = SampleClock(self.t, self.period)  # instants t0 + j h (fmu_kit.sampling)

    # -- the law --------------------------------------------------------------------------
    def state(self, inp: np.ndarray) -> np.ndarray:
        """Measured floor state z = E^-1 y from the inputs (drifts, drift velocities, ag)."""
        n = N_FLOORS
        return np.concatenate([self.e_inv @ inp[:n], self.e_inv @ inp[n:2 * n]])

    def law(self, inp: np.ndarray) -> tuple[float, float, np.ndarray]:
        """(ideal command, command sent, z_hat) at a sample instant."""
        ag = inp[-1]
        a = self.W_PREDICTED * (self.p + 0.5 * self.period * self.w * ag)
        if self.W_MEASURED:
            a = a + self.W_MEASURED * self.state(inp)
        c = -float(self.gain @ a) / (1.0 + self.gk)
        z_hat = a + self.k * c
        return c, -float(self.gain_out @ z_hat), z_hat

    def recursion(self, inp: np.ndarray, c: float) -> np.ndarray:
        """p(t) = T d(t): eq. 2-11b from the measured state, or 2-11a from the model's own."""
        h, ag = self.period, inp[-1]
        forcing = self.b_c * c + self.w * ag
        if self.measured_update:
            return self.phi_h @ (self.state(inp) + 0.5 * h * forcing)
        return self.phi_h @ (self.p + h * forcing)

    def describe(self, h: float, stop: float | None = None) -> Description:
        """A Sampled block (period ``sample_period``) around one Lti per sample: state p (the
        recursion d, eq. 2-11a/b, driven by the designed or the sent command), output the
        command sent; the closed loop has no state. The law is affine in (p, inputs), so the
        solve for c is exact in matrix form."""
        n = N_FLOORS
        T = self.period
        wm, wp = self.W_MEASURED, self.W_PREDICTED
        s_in = np.zeros((2 * n, 2 * n + 1))  # z_measured = S inp, inp = [d, d', ag]
        s_in[:n, :n] = self.e_inv
        s_in[n:2 * n, n:2 * n] = self.e_inv
        e_ag = np.zeros(2 * n + 1)
        e_ag[-1] = 1.0
        a_p = wp * np.eye(2 * n)  # a = a_p p + a_i inp
        a_i = wm * s_in + wp * 0.5 * T * np.outer(self.w, e_ag)
        l_p = -(self.gain @ a_p) / (1.0 + self.gk)  # c = l_p p + l_i inp
        l_i = -(self.gain @ a_i) / (1.0 + self.gk)
        zh_p, zh_i = a_p + np.outer(self.k, l_p), a_i + np.outer(self.k, l_i)  # z_hat
        sent_p, sent_i = -self.gain_out @ zh_p, -self.gain_out @ zh_i
        if wp:
            r_p, r_i = (sent_p, sent_i) if self.sent_in_recursion else (l_p, l_i)
            if self.measured_update:  # p+ = phi (S inp + T/2 (b_c c + w ag))
                a = self.phi_h @ (0.5 * T * np.outer(self.b_c, r_p))
                b = self.phi_h @ (s_in + 0.5 * T * (np.outer(self.b_c, r_i)
                                                   + np.outer(self.w, e_ag)))
            else:  # p+ = phi (p + T (b_c c + w ag))
                a = self.phi_h @ (np.eye(2 * n) + T * np.outer(self.b_c, r_p))
                b = self.phi_h @ (T * (np.outer(self.b_c, r_i) + np.outer(self.w, e_ag)))
            law = Lti("law", self.input_names, self.output_names, a, b, sent_p[None, :],
                      sent_i[None, :], self.p)
        else:
            law = Lti.gain("law", self.input_names, self.output_names, sent_i[None, :])
        hold = Sampled("sampler", self.input_names, self.output_names, [law], T,
                       self.clock.start, [self.held])
        return Description(self.MODEL, h, self.t, self.input_names, self.output_names, [hold])

    # -- co-simulation ----------------------------------------------------------------------
    def _law_at(self, t: float, u: np.ndarray) -> tuple[float, float, np.ndarray]:
        """:meth:`law`, computed once per sample instant and input (outputs, then advance)."""
        key = (t, u.tobytes())
        if getattr(self, "_law_key", None) != key:
            self._law_key, self._law_val = key, self.law(u)
        return self._law_val

    def outputs(self, u: np.ndarray) -> np.ndarray:
        if self.clock.due(self.t):
            return np.array([self._law_at(self.t, u)[1]])
        return np.array([self.held])

    def advance(self, t: float, h: float, u: np.ndarray) -> None:
        # fmu_kit.sampling: each instant in [t, t + h) is processed with the inputs held at t
        for i in range(self.clock.take(t, h)):
            c, self.held, _ = self._law_at(t, u) if i == 0 else self.law(u)
            if self.W_PREDICTED:
                self.p = self.recursion(u, self.held if self.sent_in_recursion else c)
            self._law_key = None  # the state moved on: the cached law is stale

    def calculated(self) -> dict[str, Any]:
        d = self.design
        out: dict[str, Any] = {}
        for i in range(2 * N_FLOORS):
            out[f"G[{i + 1}]"] = float(d.gain[0, i])
            out[f"Gc[{i + 1}]"] = float(d.gain_comp[0, i])
        for i in range(N_FLOORS):
            out[f"f[{i + 1}]"] = float(d.closed_loop.frequency_hz[i])
            out[f"zeta[{i + 1}]"] = float(d.closed_loop.damping[i])
            out[f"tau[{i + 1}]"] = float(d.tau[i])
        return out


class IocOpenLoopCore(IocCore):
    """Eq. 2-10: the command from the ground acceleration and the recursion d(t - h)."""

    MODEL = "IocOpenLoop"
    DESCRIPTION = ("Instantaneous optimal open-loop control (Yang), d(t) corrected with the "
                   "measured state (eq. 2-11b) or not (2-11a), phase-shift delay compensation")
    W_MEASURED, W_PREDICTED = 0.0, 1.0
    RECURSION_OPTION = True


class IocClosedLoopCore(IocCore):
    """Eq. 2-12: the command from the measured drift state."""

    MODEL = "IocClosedLoop"
    DESCRIPTION = ("Instantaneous optimal closed-loop control (Yang): drift-state feedback, "
                   "phase-shift delay compensation")
    W_MEASURED, W_PREDICTED = 1.0, 0.0


class IocOpenClosedLoopCore(IocCore):
    """Eqs. 2-13/2-14: the command from the measured state and the recursion together."""

    MODEL = "IocOpenClosedLoop"
    DESCRIPTION = ("Instantaneous optimal open-closed-loop control (Yang): measured state and "
                   "ground acceleration, phase-shift delay compensation")
    W_MEASURED, W_PREDICTED = 0.5, 0.5


