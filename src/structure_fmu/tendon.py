"""Servo-hydraulic actuator and active tendons (report Section 5.1, Table 5-I).

The actuator stroke u pulls four tendons of stiffness kc inclined at alpha; the horizontal
force on floor 1 is 4 kc cos(alpha) u. The servo loop is a first-order lag of bandwidth
``servo_bandwidth`` (ideal, i.e. stroke = command, when 0), discretized exactly:
s_(k+1) = c s_k + (1 - c) cmd_k with c = exp(-2 pi f h).
"""

from __future__ import annotations

import numpy as np

from fmu_kit.description import Clamp, Continuous, Description, Lti, Trip
from fmu_kit.lti import lag_coefficient
from fmu_kit.ports import Core, Port
from fmu_kit.terminate import Terminate

from .structure import tendon_ports


def _clip(v: float, limit: float) -> float:
    """v limited to [-limit, limit] (plain floats: this is on the per-step path)."""
    return -limit if v < -limit else limit if v > limit else v


class ActiveTendonCore(Core):
    """Commanded stroke -> tendon force on floor 1."""

    MODEL = "ActiveTendon"
    DESCRIPTION = "Servo-hydraulic actuator and active tendons: stroke command to floor-1 force"

    @classmethod
    def ports(cls) -> list[Port]:
        return tendon_ports() + [
            Port("servo_bandwidth", "parameter", "Hz",
                 "Servo bandwidth of the first-order lag (0: ideal, stroke = command)", 0.0),
            Port("stroke_limit", "parameter", "m", "Stroke limit |stroke| (0: none)", 0.0),
            Port("force_limit", "parameter", "N", "Force limit |F| (0: none)", 0.0),
            Port("trip_on_limit", "parameter", "",
                 "A command beyond the stroke limit trips the servo interlock: the FMU asks the "
                 "master to end the simulation there, instead of clipping the command", False,
                 type="Boolean"),
            Port("stroke_cmd", "input", "m", "Commanded actuator stroke"),
            Port("F", "output", "N", "Horizontal tendon force on floor 1",
                 depends=("stroke_cmd",)),
            Port("stroke", "output", "m", "Actual actuator stroke", depends=("stroke_cmd",)),
        ]

    def setup(self) -> None:
        p = self.params
        self.gain = 4.0 * float(p["kc"]) * np.cos(float(p["alpha"]))
        self.bandwidth = float(p["servo_bandwidth"])
        if self.bandwidth < 0:
            raise ValueError(f"servo_bandwidth must be >= 0, got {self.bandwidth}")
        self.stroke_limit = float(p["stroke_limit"]) or np.inf
        self.force_limit = float(p["force_limit"]) or np.inf
        self.trip = bool(p["trip_on_limit"])
        self.s = 0.0
        self._h = None

    def describe(self, h: float, stop: float | None = None) -> Description:
        """Clamp the command to the stroke limit, the servo lag (or nothing when ideal), clamp
        the stroke, gain 4 kc cos(alpha), clamp the force; a Trip on the command when
        ``trip_on_limit`` (and a stroke limit is set)."""
        sl, fl = self.stroke_limit, self.force_limit
        blocks: list = [Clamp("cmd_limit", ["stroke_cmd"], ["cmd"], -sl, sl)]
        if self.trip and np.isfinite(sl):
            blocks.append(Trip("interlock", "stroke_cmd", sl, "stroke command beyond the "
                               "stroke limit: interlock tripped"))
        if self.bandwidth == 0:
            blocks.append(Lti.gain("gain", ["cmd"], ["F_raw", "stroke"], [[self.gain], [1.0]]))
        else:
            c = lag_coefficient(self.bandwidth, h)
            blocks += [Lti("servo", ["cmd"], ["s"], [[c]], [[1.0 - c]], [[1.0]], [[0.0]],
                           [self.s]),
                       Clamp("stroke_limit", ["s"], ["stroke"], -sl, sl),
                       Lti.gain("gain", ["stroke"], ["F_raw"], [[self.gain]])]
        blocks.append(Clamp("force_limit", ["F_raw"], ["F"], -fl, fl))
        tunable = {"stroke_limit": "cmd_limit, stroke_limit (lo, hi), interlock.threshold",
                   "force_limit": "force_limit (lo, hi)", "kc": "gain.D", "alpha": "gain.D"}
        return Description(self.MODEL, h, self.t, self.input_names, self.output_names, blocks,
                           tunable)

    def continuous(self) -> Continuous:
        """The servo lag s' = 2 pi f (cmd - s) (no state when ideal) and the gain, before the
        ZOH. A stroke or force limit or the trip is refused: saturations stay in CS."""
        if np.isfinite(self.stroke_limit) or np.isfinite(self.force_limit) or self.trip:
            raise ValueError("a stroke limit, a force limit or trip_on_limit has no Model "
                             "Exchange form: saturations stay in co-simulation")
        g = self.gain
        if self.bandwidth == 0:
            return Continuous(self.MODEL, self.input_names, self.output_names, [],
                              np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((2, 0)),
                              np.array([[g], [1.0]]), np.zeros(0), np.zeros(0))
        w = 2.0 * np.pi * self.bandwidth
        return Continuous(self.MODEL, self.input_names, self.output_names, ["s"],
                          np.array([[-w]]), np.array([[w]]), np.array([[g], [1.0]]),
                          np.zeros((2, 1)), np.array([self.s]), np.array([1e-3]), {"s": "m"})

    def outputs(self, u: np.ndarray) -> np.ndarray:
        s = _clip(float(u[0]) if self.bandwidth == 0 else self.s, self.stroke_limit)
        return np.array([_clip(self.gain * s, self.force_limit), s])

    def advance(self, t: float, h: float, u: np.ndarray) -> None:
        if self.trip and abs(u[0]) > self.stroke_limit:
            raise Terminate(f"stroke command {u[0]:.6g} m exceeds the stroke limit "
                               f"{self.stroke_limit:g} m at t = {t:.6g} s: interlock tripped")
        cmd = _clip(float(u[0]), self.stroke_limit)
        if self.bandwidth == 0:
            self.s = cmd
            return
        if h != self._h:
            self._c, self._h = lag_coefficient(self.bandwidth, h), h
        self.s = self._c * self.s + (1.0 - self._c) * cmd
