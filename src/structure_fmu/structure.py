"""The frame's structural data (Table 5-I) and the :class:`Structure` the plant and the
model-based controllers share.

Equation of motion (report eq. 2-1, relative coordinates x, ground acceleration ag):

    M x'' + C x' + K x = F - M 1 ag

State z = [x, x']; z' = A z + B F + w ag with A = [[0, I], [-M^-1 K, -M^-1 C]],
B = [0; M^-1], w = [0; -1]. Story drifts are y = E x with E the first-difference matrix
(eq. 2-2).

Damping is either the matrix C (``damping = "matrix"``, Table 5-I) or classical modal damping
(``damping = "modal"``): C = M Phi diag(2 zeta_i omega_i) Phi^T M with Phi the mass-normalized
undamped modes (Phi^T M Phi = I), omega_i the undamped circular frequencies and zeta_i the
parameters ``modal_damping[i]``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import scipy.linalg as sla

from fmu_kit.lti import zoh
from fmu_kit.ports import Port, matrix_from, matrix_ports, vector_from, vector_ports
from fmu_kit.units import LB_PER_IN, LB_S2_PER_IN, LB_S_PER_IN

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


DAMPING_MODELS = ("matrix", "modal")

#: Physical ranges (docs/models.md, "Ranges"): (diagonal, other entries) of M (kg), K (N/m) and
#: C (N s/m): a floor of 1 kg (a bench model) to 10^4 t (beyond a building's floor), story
#: stiffnesses of 100 N/m to 1e11 N/m, dashpots up to 1e10 N s/m (critical damping of the
#: heaviest, stiffest floor is 2e9); the entries' signs beyond the diagonal's are the
#: definiteness checks' (Structure)
RANGES = {"M": ((1.0, 1e7), (-1e7, 1e7)), "K": ((1e2, 1e11), (-1e11, 1e11)),
          "C": ((0.0, 1e10), (-1e10, 1e10))}
#: a modal damping ratio is a fraction of critical: 0 <= zeta <= 0.99 (>= 1: not a mode)
ZETA_MAX = 0.99
#: tendon stiffness (N/m): 1 N/m (a string) to 1e10 (a steel bar of 10 cm2 over 2 cm); > 0,
#: as the controllers divide by it
KC_MIN, KC_MAX = 1.0, 1e10
#: tendon inclination (rad): horizontal to 80 degrees (cos 0.17; at 90 it carries no force
#: horizontally, and the controllers divide by cos(alpha))
ALPHA_MAX = math.radians(80.0)
#: the largest entry of the state matrix (M^-1 K, M^-1 C) the frame takes: Table 5-I's is 6e3;
#: past 1e100 eigenvalues and matrix exponentials overflow or lose every digit
A_MAX = 1e100


def modal_damping_matrix(m: np.ndarray, k: np.ndarray, zeta: np.ndarray) -> np.ndarray:
    """C = M Phi diag(2 zeta_i omega_i) Phi^T M: classical damping, mode i damped at zeta_i.

    Phi are the mass-normalized undamped modes (Phi^T M Phi = I, so Phi^T C Phi =
    diag(2 zeta_i omega_i)) and omega_i the undamped circular frequencies, in ascending order.
    """
    zeta = np.asarray(zeta, dtype=float)
    check_modal_damping(zeta)
    w2, phi = sla.eigh(k, m)
    if np.any(w2 <= 0):
        raise ValueError("modal damping needs a positive definite K: an undamped mode has "
                         f"omega^2 = {w2.min():.6g} <= 0")
    mp = m @ phi
    c = mp @ np.diag(2.0 * zeta * np.sqrt(w2)) @ mp.T
    return 0.5 * (c + c.T)


def check_modal_damping(zeta: np.ndarray) -> None:
    """Each modal damping fraction must satisfy 0 <= zeta_i < 1 (fraction of critical)."""
    for i, z in enumerate(np.asarray(zeta, dtype=float).tolist(), start=1):
        if not (math.isfinite(z) and 0.0 <= z < 1.0):
            raise ValueError(f"modal_damping[{i}] = {z!r}: a modal damping ratio must satisfy "
                             "0 <= modal_damping[i] < 1 (fraction of critical, not %)")


def damping_conflict(params: dict[str, Any]) -> str | None:
    """Why the explicitly set structure parameters ``params`` mix the two damping models.

    ``damping = "modal"`` builds C from ``modal_damping[i]``, so a ``C[i,j]`` set beside it
    would be ignored; ``modal_damping[i]`` set under ``damping = "matrix"`` likewise. Returns
    None when there is no conflict (``params`` holds only what a user set, not defaults).
    """
    damping = params.get("damping", "matrix")
    if isinstance(damping, str) and damping not in DAMPING_MODELS:
        return (f"damping = {damping!r}: expected one of "
                + ", ".join(repr(d) for d in DAMPING_MODELS))
    c_set = sorted(k for k in params if re.fullmatch(r"C\[\d+,\d+\]", k))
    z_set = sorted(k for k in params if re.fullmatch(r"modal_damping\[\d+\]", k))
    if damping == "modal" and c_set:
        return (f"damping = 'modal' computes C from modal_damping[i], so {', '.join(c_set)} "
                "would be ignored: remove it or select damping = 'matrix'")
    if damping == "matrix" and z_set:
        return (f"damping = 'matrix' uses C[i,j], so {', '.join(z_set)} would be ignored: "
                "also set damping = 'modal' (or remove it)")
    return None


def drift_matrix(n: int = N_FLOORS) -> np.ndarray:
    """E with drift_i = x_i - x_(i-1) (x_0 = 0, the ground)."""
    return np.eye(n) - np.eye(n, k=-1)


@dataclass(frozen=True)
class Modal:
    """Modal properties of the damped frame, mode i by its undamped mode shape i.

    A mode's two poles are a conjugate pair when it oscillates (zeta < 1) and two real poles
    when it is overdamped (zeta > 1, e.g. a large C[1,1]); either way its natural frequency
    is sqrt(lambda_a lambda_b) / 2 pi and its damping ratio -(lambda_a + lambda_b) / (2 omega)
    (for a pair: |lambda| / 2 pi and -Re(lambda) / |lambda|).
    """

    frequency_hz: np.ndarray  # natural frequencies of the damped modes (see above)
    damping: np.ndarray  # damping ratios (fraction of critical, not %; > 1: overdamped)
    undamped_hz: np.ndarray  # sqrt of the eigenvalues of (K, M), / 2 pi
    shapes: np.ndarray  # mass-normalized undamped mode shapes, columns (Phi^T M Phi = I)
    poles: np.ndarray  # (n, 2) each mode's two poles (1/s): a conjugate pair, or two reals

    @property
    def overdamped(self) -> np.ndarray:
        """Whether mode i has two real poles (it does not oscillate)."""
        return self.damping >= 1.0


def mode_poles(a: np.ndarray, shapes: np.ndarray) -> np.ndarray:
    """The 2n poles of the state matrix ``a`` (z = [x, x']) as n pairs, pair i the mode whose
    displacement is mostly along undamped shape i (columns of ``shapes``).

    Each eigenvector's displacement part is expressed in the undamped modal coordinates
    (q = shapes^-1 x); the eigenvalues are given two to each mode, one to one, by their share
    of |q_i| (linear sum assignment), so a conjugate pair stays together and an overdamped
    mode's two real poles make its pair. Pair i is ordered (Im > 0 first, else the slower
    real pole first).
    """
    from scipy.optimize import linear_sum_assignment

    n = shapes.shape[0]
    lam, vec = np.linalg.eig(a)
    q = np.abs(np.linalg.solve(shapes, vec[:n]))
    share = q / q.sum(axis=0, keepdims=True)
    rows, cols = linear_sum_assignment(-np.repeat(share, 2, axis=0))  # row 2i, 2i+1: mode i
    pairs = np.zeros((n, 2), dtype=complex)
    fill = [0] * n
    for r, c in zip(rows, cols, strict=True):
        i = r // 2
        pairs[i, fill[i]] = lam[c]
        fill[i] += 1
    for i in range(n):
        a0, b0 = pairs[i]
        if (b0.imag > a0.imag) or (a0.imag == b0.imag == 0 and b0.real > a0.real):
            pairs[i] = b0, a0
    return pairs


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

    def __post_init__(self) -> None:
        """Refuse a non-physical structure, with the rule (not a failure deep in the solver)."""
        for name, rule, strict in (("M", "mass", True), ("K", "stiffness", True),
                                   ("C", "damping", False)):
            a = np.asarray(getattr(self, name), dtype=float)
            if not np.isfinite(a).all():
                raise ValueError(f"{name} ({rule}) must be finite")
            if not np.allclose(a, a.T, rtol=1e-9, atol=0.0):
                raise ValueError(f"{name} ({rule}) must be symmetric")
            low = float(np.linalg.eigvalsh(a).min())
            if low <= 0 if strict else low < -1e-9 * float(np.abs(a).max() or 1.0):
                raise ValueError(f"{name} ({rule}) must be positive "
                                 f"{'definite' if strict else 'semi-definite'}: its smallest "
                                 f"eigenvalue is {low:.6g} (check the signs of {name}[i,j])")
        if not np.isfinite(self.kc) or self.kc < 0:
            raise ValueError(f"kc (tendon stiffness) must be >= 0, got {self.kc}")
        with np.errstate(all="ignore"):
            big = float(np.abs(self.state_space[0]).max())
        if not big <= A_MAX:
            raise ValueError(f"M^-1 K and M^-1 C reach {big:.3g} (1/s2, 1/s): beyond {A_MAX:g} "
                             "the modes and the exact discretization are not computable in "
                             "double precision; check M[i,j], C[i,j] and K[i,j]")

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
        w2, phi = sla.eigh(self.K, self.M)
        phi = phi * np.sign(phi[0])  # first-floor component positive
        poles = mode_poles(a, phi)
        omega = np.sqrt(np.abs(poles[:, 0] * poles[:, 1]))
        zeta = -(poles[:, 0] + poles[:, 1]).real / (2 * omega)
        return Modal(omega / (2 * np.pi), zeta, np.sqrt(w2) / (2 * np.pi), phi, poles)

    def discrete(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        """(Ad, Bd) for inputs [ag, F_1..F_n] held over a step h; cached per h."""
        cache = self.__dict__.setdefault("_zoh_cache", {})
        if h not in cache:
            a, b, w = self.state_space
            with np.errstate(all="ignore"):
                ad, bd = zoh(a, np.column_stack([w, b]), h)
            if not (np.isfinite(ad).all() and np.isfinite(bd).all()):
                raise ValueError(f"M, C and K give a state matrix of norm {np.abs(a).max():.3g} "
                                 f"1/s: its exact discretization over h = {h:g} s overflows "
                                 "(a time constant far below any step); check C[i,j] and "
                                 "K[i,j] for a value too large")
            cache[h] = ad, bd
        return cache[h]

    @classmethod
    def from_params(cls, p: dict[str, Any]) -> Structure:
        """Build from flat FMU-style parameters (``M[i,j]``, ``K[i,j]``, ``C[i,j]``, kc, alpha,
        ``damping``, ``modal_damping[i]``).

        With ``damping = "modal"`` C is :func:`modal_damping_matrix` of M, K and the
        ``modal_damping[i]``; a C that differs from Table 5-I beside it is refused, as are
        ``modal_damping[i]`` that differ from their defaults under ``damping = "matrix"``
        (either would be ignored in silence).
        """
        kw: dict[str, Any] = {}
        for name in ("M", "K", "C"):
            if f"{name}[1,1]" in p:
                kw[name] = matrix_from(p, name, (N_FLOORS, N_FLOORS))
        for name in ("kc", "alpha"):
            if name in p:
                kw[name] = float(p[name])
        damping = str(p.get("damping", "matrix"))
        if damping not in DAMPING_MODELS:
            raise ValueError(f"damping = {damping!r}: expected one of "
                             + ", ".join(repr(d) for d in DAMPING_MODELS))
        zeta = (vector_from(p, "modal_damping", N_FLOORS) if "modal_damping[1]" in p
                else None)
        if damping == "modal":
            if "C" in kw and not np.array_equal(kw["C"], C_SI):
                raise ValueError("damping = 'modal' computes C from modal_damping[i] and cannot "
                                 "be combined with a C[i,j] that differs from Table 5-I: leave C "
                                 "at its default or select damping = 'matrix'")
            kw["C"] = modal_damping_matrix(kw.get("M", M_SI), kw.get("K", K_SI),
                                           ZETA_TABLE_5_I if zeta is None else zeta)
        elif zeta is not None:
            check_modal_damping(zeta)
            if not np.array_equal(zeta, ZETA_TABLE_5_I):
                raise ValueError("modal_damping[i] differ from their defaults but damping = "
                                 "'matrix' (the C[i,j] matrix) would ignore them: also set "
                                 "damping = 'modal'")
        return cls(**kw)


#: Damping ratios of the damped modes of Table 5-I (1.61 / 0.39 / 0.36 %): the defaults of
#: ``modal_damping[i]``.
ZETA_TABLE_5_I = Structure().modal.damping.copy()


def structure_ports() -> list[Port]:
    """The structure parameter set shared by the Frame and the model-based controllers.

    With :func:`damping_ports`, which the components declare after their other variables (so
    that the value references of the variables declared before them did not move).
    """
    return (matrix_ports("M", M_SI, "kg", "Mass matrix", *RANGES["M"])
            + matrix_ports("K", K_SI, "N/m", "Stiffness matrix", *RANGES["K"])
            + matrix_ports("C", C_SI, "N.s/m", "Damping matrix (used when damping = 'matrix')",
                           *RANGES["C"]))


def damping_ports() -> list[Port]:
    """The damping model of the structure set: the matrix C, or modal damping ratios."""
    return ([Port("damping", "parameter", "", "Damping model: 'matrix' (C[i,j]) or 'modal' "
                  "(C = M Phi diag(2 modal_damping[i] omega_i) Phi^T M)", "matrix",
                  type="String")]
            + vector_ports("modal_damping", N_FLOORS, "parameter", "1",
                           "Damping ratio of undamped mode {i}, fraction of critical, 0 <= "
                           "value < 1 (used when damping = 'modal')", ZETA_TABLE_5_I,
                           min=0.0, max=ZETA_MAX))


def tendon_ports() -> list[Port]:
    """Tendon stiffness and inclination (Table 5-I), shared by ActiveTendon and controllers."""
    return [Port("kc", "parameter", "N/m", "Tendon stiffness", KC_SI, min=KC_MIN, max=KC_MAX),
            Port("alpha", "parameter", "rad", "Tendon inclination", ALPHA_SI, min=0.0,
                 max=ALPHA_MAX)]
