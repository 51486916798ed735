"""Modal control helpers shared by the controllers (report Sections 3 and 4).

Pure numpy/scipy, no FMI. Conventions:

* physical state z = [x, v]: floor displacements and velocities relative to the ground
  (eq. 2-1); measured drift state y = [d, d'] = [E x, E v] (eq. 2-2, E the first-difference
  matrix);
* a scalar command c (the actuator stroke for the tendon, u in the report) puts the force
  ``b c`` on the floors, b = [4 kc cos(alpha), 0, 0] (:func:`input_vector`);
* a feedback law is a 1 x 2n row G with c = -G z (:func:`drift_gain_to_state` turns a gain on
  the drifts into one on z); the closed-loop evaluations take such a G.

Modal coordinates use the undamped, mass-normalized mode shapes Phi of (K, M)
(``Structure.modal.shapes``): x = Phi eta (eq. 3-2). In drift coordinates the shapes are
Psi = E Phi, so d = Psi eta; reconstruction from drifts is eq. 3-6 / 3-9 with Psi in place of
Phi (identical to the floor form when every story is measured, and for story 1 alone, since
d_1 = x_1). See docs/lqr.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from fmu_kit.lti import zoh
from structure_fmu.structure import Structure, drift_matrix

from .phase_shift import compensate

__all__ = [
    "ModalModel", "LoopModes", "modal_model", "input_vector", "reconstruction_matrix",
    "modal_law", "compensate_modes", "drift_gain_to_state", "continuous_modes",
    "discrete_loop", "discrete_modes", "mode_properties",
]


@dataclass(frozen=True)
class ModalModel:
    """The frame in modal coordinates (eq. 3-1), mass-normalized: M_bar = I.

    Attributes
    ----------
    phi : (n, n) array
        Mode shapes, columns, Phi^T M Phi = I, first-floor component positive.
    psi : (n, n) array
        Drift mode shapes E Phi (d = Psi eta).
    omega : (n,) array
        Undamped circular frequencies (rad/s); K_bar = diag(omega^2).
    k_bar, c_bar : (n, n) arrays
        Phi^T K Phi and Phi^T C Phi (C is not proportional: c_bar is not diagonal).
    b_bar : (n,) array
        Phi^T b: modal force per unit command.
    """

    phi: np.ndarray
    psi: np.ndarray
    omega: np.ndarray
    k_bar: np.ndarray
    c_bar: np.ndarray
    b_bar: np.ndarray


def input_vector(s: Structure) -> np.ndarray:
    """Floor forces per unit actuator stroke: [4 kc cos(alpha), 0, ..., 0] (N/m)."""
    b = np.zeros(s.n)
    b[0] = s.tendon_gain
    return b


def modal_model(s: Structure, b: np.ndarray | None = None) -> ModalModel:
    """Modal matrices of the frame (eq. 3-1) for the command input ``b`` (default: tendon)."""
    phi = s.modal.shapes
    b = input_vector(s) if b is None else np.asarray(b, dtype=float)
    k_bar = phi.T @ s.K @ phi
    return ModalModel(phi, drift_matrix(s.n) @ phi, np.sqrt(np.diag(k_bar)), k_bar,
                      phi.T @ s.C @ phi, phi.T @ b)


def reconstruction_matrix(shapes: np.ndarray, modes: np.ndarray | list[int],
                          measured: np.ndarray | list[bool]) -> np.ndarray:
    """R (nc x n) with eta_c = R y: the controlled modal coordinates from the measurements.

    Parameters
    ----------
    shapes : (n, n) array
        Mode shapes of the measured quantity (Phi for floor displacements, Psi = E Phi for
        story drifts); column j is mode j.
    modes : sequence of int
        Controlled modes, 0-based.
    measured : sequence of bool
        Which of the n channels are measured; unmeasured columns of R are 0.

    Returns
    -------
    (nc, n) array
        All channels measured: eq. 3-6, eta_c = (P_cc - P_cr P_rr^-1 P_rc)^-1
        (y_c - P_cr P_rr^-1 y_r), the rows ``modes`` of P^-1 (exact: no observation
        spillover). Fewer channels (m of them, m >= nc): eq. 3-9, the channels are assumed
        to be made of the controlled modes only, eta_c = P_sc^+ y_s (the inverse P_cc^-1
        when m = nc, least squares when m > nc).
    """
    p = np.asarray(shapes, dtype=float)
    n = p.shape[0]
    c = np.asarray(modes, dtype=int)
    r_modes = np.setdiff1d(np.arange(n), c)
    meas = np.flatnonzero(np.asarray(measured, dtype=bool))
    nc = len(c)
    if nc == 0:
        raise ValueError("no controlled mode")
    if len(meas) < nc:
        raise ValueError(f"{len(meas)} measured channel(s) cannot reconstruct {nc} modes")
    out = np.zeros((nc, n))
    if len(meas) == n:
        if len(r_modes) == 0:
            out[:, :] = np.linalg.inv(p)[c]
            return out
        # eq. 3-6, rows: the nc channels that make P_rr best conditioned
        rows_c, rows_r = _partition(p, c, r_modes)
        p_cc, p_cr = p[np.ix_(rows_c, c)], p[np.ix_(rows_c, r_modes)]
        p_rc, p_rr = p[np.ix_(rows_r, c)], p[np.ix_(rows_r, r_modes)]
        x = p_cr @ np.linalg.inv(p_rr)
        s_inv = np.linalg.inv(p_cc - x @ p_rc)
        out[:, rows_c] = s_inv
        out[:, rows_r] = -s_inv @ x
        return out
    out[:, meas] = np.linalg.pinv(p[np.ix_(meas, c)])  # eq. 3-9
    return out


def _partition(p: np.ndarray, c: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Channel rows (c, r) of eq. 3-6 with the best-conditioned residual block P_rr."""
    from itertools import combinations

    n = p.shape[0]
    best = None
    for rows_r in combinations(range(n), len(r)):
        cond = np.linalg.cond(p[np.ix_(rows_r, r)])
        if best is None or cond < best[0]:
            best = (cond, np.array(rows_r))
    rows_r = best[1]
    return np.setdiff1d(np.arange(n), rows_r), rows_r


def modal_law(g1: np.ndarray, g2: np.ndarray, recon: np.ndarray,
              to_measured: np.ndarray) -> np.ndarray:
    """The physical-state gain G (1 x 2n) of c = -(g1 . eta_c + g2 . eta_c').

    Parameters
    ----------
    g1, g2 : (nc,) arrays
        Modal displacement and velocity gains (eq. 3-5 / 4-1).
    recon : (nc, n) array
        Reconstruction eta_c = recon y (:func:`reconstruction_matrix`).
    to_measured : (n, n) array
        y = to_measured x (the drift matrix E for drift sensors, I for floor sensors).
    """
    row = recon @ to_measured
    return np.concatenate([np.asarray(g1) @ row, np.asarray(g2) @ row])[None, :]


def compensate_modes(g1: np.ndarray, g2: np.ndarray, omega: np.ndarray,
                     tau: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """Phase-shift compensation per mode (eq. 4-2); ``tau`` one delay or one per mode."""
    tau = np.broadcast_to(np.asarray(tau, dtype=float), np.shape(g1))
    return compensate(np.asarray(g1, float), np.asarray(g2, float), np.asarray(omega), tau)


def drift_gain_to_state(g_drift: np.ndarray, n: int = 3) -> np.ndarray:
    """A gain on y = [d, d'] as a gain on z = [x, v]: G_z = G_y blockdiag(E, E)."""
    e = drift_matrix(n)
    g = np.atleast_2d(np.asarray(g_drift, dtype=float))
    return np.hstack([g[:, :n] @ e, g[:, n:] @ e])


@dataclass(frozen=True)
class LoopModes:
    """Structural modes of a closed loop, as continuous-time equivalents."""

    frequency_hz: np.ndarray  # |s| / 2 pi, as the Frame's and Table 5-II's frequencies
    damping: np.ndarray  # -Re(s) / |s| (fraction)
    poles: np.ndarray  # s of each mode (Im > 0)
    stable: bool  # every eigenvalue of the loop, including delay/filter states, is stable
    spectral_radius: float  # max |mu| (discrete) or max Re(s) (continuous)


def mode_properties(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(frequency Hz, damping ratio) of continuous poles s."""
    s = np.asarray(s)
    return np.abs(s) / (2 * np.pi), -s.real / np.abs(s)


def _assign(candidates: np.ndarray, refs: np.ndarray) -> np.ndarray:
    """The candidate pole nearest (relative distance) to each reference pole, one each."""
    cost = np.abs(candidates[None, :] - refs[:, None]) / np.abs(refs)[:, None]
    rows, cols = linear_sum_assignment(cost)
    out = np.full(len(refs), np.nan, dtype=complex)  # a mode left without a pole (overdamped)
    out[rows] = candidates[cols]
    return out


def _open_loop_poles(s: Structure) -> np.ndarray:
    a, _, _ = s.state_space
    lam = np.linalg.eigvals(a)
    lam = lam[lam.imag > 0]
    return lam[np.argsort(np.abs(lam))]


def continuous_modes(s: Structure, gain: np.ndarray, b: np.ndarray | None = None) -> LoopModes:
    """Modes of z' = (A - B b G) z: the undelayed continuous closed loop (eq. 2-7)."""
    a, bf, _ = s.state_space
    b = input_vector(s) if b is None else b
    lam = np.linalg.eigvals(a - (bf @ b)[:, None] @ np.atleast_2d(gain))
    cand = lam[lam.imag > 0]
    poles = _assign(cand, _open_loop_poles(s))
    f, z = mode_properties(poles)
    return LoopModes(f, z, poles, bool(lam.real.max() < 0), float(lam.real.max()))


def discrete_loop(s: Structure, gain: np.ndarray, h: float, delay_steps: int = 0,
                  hold: int = 1, filter_ss: tuple[np.ndarray, ...] | None = None,
                  b: np.ndarray | None = None) -> np.ndarray:
    """Map over one controller period of the sampled loop with a pure delay and a filter.

    The exact discrete model of the co-simulation (docs/lqr.md): the plant is discretized by
    zero-order hold at the step h; at steps k = 0 (mod ``hold``) the controller samples
    c_k = -G z_k, otherwise it holds c_k = c_(k-1); the command reaches the actuator
    ``delay_steps`` steps later, through the analog filter (A_f, B_f, C_f, D_f = 0,
    discretized by ZOH at h) if given; the floor force is b times that signal.

    Returns
    -------
    (N, N) array
        The monodromy matrix: augmented state after ``hold`` steps from a sample instant.
        State: [z (2n), filter states, held command, delay line c_(k-1) .. c_(k-d)].
    """
    a, bf, _ = s.state_space
    b = input_vector(s) if b is None else np.asarray(b, dtype=float)
    ad, bd = zoh(a, (bf @ b)[:, None], h)
    nz = ad.shape[0]
    g = np.atleast_2d(gain).astype(float)
    if filter_ss is not None:
        fa, fb, fc, _ = (np.atleast_2d(m) for m in filter_ss)
        fad, fbd = zoh(fa, fb, h)
    else:
        fad, fbd, fc = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0))
    nf, d = fad.shape[0], int(delay_steps)
    iz, i_f, ih, il = 0, nz, nz + nf, nz + nf + 1
    size = il + d

    def step(sample: bool) -> np.ndarray:
        # c_k as a row over the augmented state
        c_row = np.zeros(size)
        if sample:
            c_row[iz:iz + nz] = -g[0]
        else:
            c_row[ih] = 1.0
        late = c_row if d == 0 else np.eye(size)[il + d - 1]  # c_(k-d)
        m = np.zeros((size, size))
        if nf:
            m[iz:iz + nz, iz:iz + nz] = ad
            m[iz:iz + nz, i_f:i_f + nf] = bd @ fc
            m[i_f:i_f + nf, i_f:i_f + nf] = fad
            m[i_f:i_f + nf, :] += fbd @ late[None, :]
        else:
            m[iz:iz + nz, :] = bd @ late[None, :]
            m[iz:iz + nz, iz:iz + nz] += ad
        m[ih] = c_row
        if d:
            m[il] = c_row
            for j in range(1, d):
                m[il + j, il + j - 1] = 1.0
        return m

    mono = step(True)
    if hold > 1:
        m_hold = step(False)
        mono = np.linalg.matrix_power(m_hold, hold - 1) @ mono
    return mono


def discrete_modes(s: Structure, gain: np.ndarray, h: float, delay_steps: int = 0,
                   hold: int = 1, filter_ss: tuple[np.ndarray, ...] | None = None,
                   b: np.ndarray | None = None) -> LoopModes:
    """Structural modes of :func:`discrete_loop` as continuous equivalents s = ln(mu) / T.

    T = hold h is the controller period. Each structural mode is the eigenvalue nearest to
    its open-loop pole (one-to-one assignment; the filter's poles compete as references so
    that they are not taken for a mode). ``stable`` covers every eigenvalue.
    """
    mono = discrete_loop(s, gain, h, delay_steps, hold, filter_ss, b)
    mu = np.linalg.eigvals(mono)
    period = hold * h
    with np.errstate(divide="ignore", invalid="ignore"):
        sc = np.log(mu.astype(complex)) / period
    cand = sc[(sc.imag > 0) & np.isfinite(sc)]
    refs = _open_loop_poles(s)
    n = len(refs)
    if filter_ss is not None:
        fp = np.linalg.eigvals(np.atleast_2d(filter_ss[0]))
        refs = np.concatenate([refs, fp[fp.imag > 0]])
    poles = _assign(cand, refs)[:n]
    f, z = mode_properties(poles)
    rho = float(np.abs(mu).max())
    return LoopModes(f, z, poles, bool(rho < 1.0), rho)
