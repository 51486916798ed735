"""The servo-hydraulic actuator with control-structure interaction (Dyke, Spencer, Quast and
Sain 1995), linearized, for the active tendons of NCEER-88-0025 (derivation: docs/models.md).

Four tendons of total stiffness k_t = 4 kc along the piston's axis, inclined at alpha, run
from the piston to floor 1; their elongation is e = x_p - cos(alpha) x1. With the servo's
proportional control on the stroke error, a valve flow proportional to the valve command and
a massless piston:

    valve:       q = k_q k_p (cmd - x_p)
    oil column:  (V / 2 beta) dp/dt = q - A x_p' - c_l p
    piston:      A p = k_t e

A = piston area, V = oil volume of each chamber, beta = effective bulk modulus, k_q = flow at
full valve opening, k_p = valve opening per m of stroke error, c_l = leakage. With the state
z = x_p + A p / k_h (the oil volume the valve has delivered, net of leakage, per unit area;
k_h = 2 beta A^2 / V the oil column's stiffness) the floor's velocity drops out and x1 is the
only input from the structure:

    z' = -(w_a + g_l) / (1 + r) z + w_a cmd + cos(alpha) (g_l - r w_a) / (1 + r) x1
    x_p = (z + r cos(alpha) x1) / (1 + r)

with r = k_t / k_h, w_a = k_q k_p / A (the loop gain) and g_l = c_l k_t / A^2 (the leakage
rate). The force on floor 1 that K does not hold is 4 kc cos(alpha) x_p; the tension a load
cell reads is k_t e.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
import scipy.linalg as sla

from fmu_kit.ports import Port
from fmu_kit.units import INCH, LBF

from .structure import ALPHA_SI, KC_SI

#: Placeholders (the report gives no actuator data; docs/models.md says where each comes from)
AREA = 2.0 * INCH ** 2  # m2: 2 in^2, a 6 kip actuator at 3000 psi
VOLUME = 1.0e-4  # m3: each chamber at mid-stroke with its line to the valve (6.1 in^3)
BULK_MODULUS = 100_000 * LBF / INCH ** 2  # Pa: 100 ksi, Merritt's design value
VALVE_GAIN = 10 * 3.785411784e-3 / 60  # m3/s: 10 gpm at full opening
SERVO_GAIN = 200.0  # 1/m: full opening at 5 mm of stroke error (loop gain 97.8 1/s)
LEAKAGE = 5.0e-13  # m3/(s.Pa): the valve's flow-pressure coefficient at null plus the piston's

#: parameter name -> (unit, description, default, Hydraulic field, (min, max)); the ranges:
#: docs/models.md, "Ranges"
PARAMETERS: dict[str, tuple[str, str, float, str, tuple[float, float]]] = {
    "piston_area": ("m2", "Hydraulic actuator: piston area A", AREA, "area", (1e-5, 1.0)),
    "oil_volume": ("m3", "Hydraulic actuator: oil volume V of each chamber at mid-stroke, line "
                   "to the valve included", VOLUME, "volume", (1e-7, 1.0)),
    "bulk_modulus": ("Pa", "Hydraulic actuator: effective bulk modulus beta of the oil",
                     BULK_MODULUS, "bulk_modulus", (1e7, 4e9)),
    "valve_gain": ("m3/s", "Hydraulic actuator: valve flow k_q at full opening (valve command "
                   "1)", VALVE_GAIN, "valve_gain", (1e-6, 0.1)),
    "servo_gain": ("1/m", "Hydraulic actuator: servo gain k_p, valve command per m of stroke "
                   "error", SERVO_GAIN, "servo_gain", (1.0, 1e5)),
    "leakage": ("m3/(s.Pa)", "Hydraulic actuator: leakage coefficient c_l, flow per unit "
                "pressure (the valve's flow-pressure coefficient included)", LEAKAGE, "leakage",
                (0.0, 1e-9)),
}


#: the communication step the outputs are averaged over, by default the shipped scenarios'
OUTPUT_STEP = 1e-3


def hydraulic_ports() -> list[Port]:
    """The hydraulic actuator's parameters (used when ``actuator = "hydraulic"``)."""
    return [Port(name, "parameter", unit, f"{text} (used when actuator = 'hydraulic')", start,
                 min=lo, max=hi)
            for name, (unit, text, start, _, (lo, hi)) in PARAMETERS.items()] + [
        Port("output_step", "parameter", "s", "Hydraulic actuator: the communication step its "
             "outputs are averaged over: stroke, F and tension at t_k are the means of the exact "
             "trajectory over [t_k, t_k + output_step] with the inputs held (0: the "
             "instantaneous values at t_k); a master step other than it is refused",
             OUTPUT_STEP, min=0.0, max=1.0)]


def calculated_ports() -> list[Port]:
    """The lumped quantities the parameters give (docs/models.md)."""
    h = Hydraulic.from_params({})
    return [Port("loop_gain", "calculatedParameter", "1/s", "Hydraulic actuator: loop gain "
                 "k_q k_p / A (the servo's bandwidth with a rigid oil column), rad/s", h.loop_gain),
            Port("oil_stiffness", "calculatedParameter", "N/m", "Hydraulic actuator: stiffness "
                 "2 beta A^2 / V of the oil column", h.oil_stiffness),
            Port("actuator_pole", "calculatedParameter", "1/s", "Hydraulic actuator: rate of its "
                 "real pole with floor 1 held, (loop_gain + leakage rate) / (1 + 4 kc / "
                 "oil_stiffness)", h.pole)]


@dataclass(frozen=True)
class Hydraulic:
    """The linearized actuator (module docstring), SI units."""

    kc: float
    alpha: float
    area: float = AREA
    volume: float = VOLUME
    bulk_modulus: float = BULK_MODULUS
    valve_gain: float = VALVE_GAIN
    servo_gain: float = SERVO_GAIN
    leakage: float = LEAKAGE

    def __post_init__(self) -> None:
        for name, (_, _, _, f, _) in PARAMETERS.items():
            v = getattr(self, f)
            ok = v >= 0 if name == "leakage" else v > 0
            if not (np.isfinite(v) and ok):
                raise ValueError(f"{name} must be {'>= 0' if name == 'leakage' else '> 0'} "
                                 f"and finite, got {v!r}")

    @classmethod
    def from_params(cls, p: dict[str, Any], kc: float | None = None,
                    alpha: float | None = None) -> Hydraulic:
        """From flat FMU parameters (missing ones at their defaults)."""
        kw = {f: float(p.get(name, start)) for name, (_, _, start, f, _) in PARAMETERS.items()}
        return cls(KC_SI if kc is None else kc, ALPHA_SI if alpha is None else alpha, **kw)

    @property
    def tendon_stiffness(self) -> float:
        """k_t = 4 kc: the tendons' stiffness along the piston's axis (N/m)."""
        return 4.0 * self.kc

    @property
    def oil_stiffness(self) -> float:
        """k_h = 2 beta A^2 / V (N/m)."""
        return 2.0 * self.bulk_modulus * self.area ** 2 / self.volume

    @property
    def loop_gain(self) -> float:
        """w_a = k_q k_p / A (1/s)."""
        return self.valve_gain * self.servo_gain / self.area

    @property
    def leakage_rate(self) -> float:
        """g_l = c_l k_t / A^2 (1/s)."""
        return self.leakage * self.tendon_stiffness / self.area ** 2

    @property
    def pole(self) -> float:
        """(w_a + g_l) / (1 + r): the rate of the actuator's pole with x1 held (1/s)."""
        return (self.loop_gain + self.leakage_rate) / (1.0 + self.tendon_stiffness
                                                       / self.oil_stiffness)

    @cached_property
    def continuous(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(a, b, c, d): z' = a z + b [cmd, x1], x_p = c z + d [cmd, x1]."""
        r = self.tendon_stiffness / self.oil_stiffness
        ca = float(np.cos(self.alpha))
        wa, gl = self.loop_gain, self.leakage_rate
        a = np.array([[-(wa + gl) / (1.0 + r)]])
        b = np.array([[wa, ca * (gl - r * wa) / (1.0 + r)]])
        c = np.array([[1.0 / (1.0 + r)]])
        d = np.array([[0.0, r * ca / (1.0 + r)]])
        return a, b, c, d

    def discrete(self, h: float, mean: bool = True
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(ad, bd, cm, dm) over a step h with cmd and x1 held: the exact ZOH
        z_(k+1) = ad z_k + bd u_k, and the piston's mean over the step,
        mean x_p = cm z_k + dm u_k, u = [cmd, x1] (docs/models.md); ``mean`` False: the
        instantaneous x_p = c z_k + d u_k instead.

        The mean is what the frame should hold over the step: its impulse equals that of the
        exact force, so the one-step lag of an instantaneous output disappears in the stiff
        (kinematic) limit. From one matrix exponential of the system augmented with the
        integral w of z: [w, z, u]' = [[0, 1, 0], [0, a, b], [0, 0, 0]] [w, z, u].
        """
        a, b, c, d = self.continuous
        n, m = a.shape[0], b.shape[1]
        aug = np.zeros((2 * n + m, 2 * n + m))
        aug[:n, n:2 * n] = np.eye(n)
        aug[n:2 * n, n:2 * n] = a
        aug[n:2 * n, 2 * n:] = b
        e = sla.expm(aug * h)
        if not mean:
            return e[n:2 * n, n:2 * n], e[n:2 * n, 2 * n:], c, d
        ad, bd = e[n:2 * n, n:2 * n], e[n:2 * n, 2 * n:]
        mz, mu = e[:n, n:2 * n] / h, e[:n, 2 * n:] / h  # mean z = mz z_k + mu u_k
        return ad, bd, c @ mz, c @ mu + d
