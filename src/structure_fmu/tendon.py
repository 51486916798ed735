"""Servo-hydraulic actuator and active tendons (report Section 5.1, Table 5-I).

The actuator stroke x_p pulls four tendons of stiffness kc inclined at alpha; the horizontal
force on floor 1 that the frame's K does not already hold is 4 kc cos(alpha) x_p (K holds the
tendons with the piston held, docs/models.md), and the tension a load cell reads is
4 kc (x_p - cos(alpha) x1).

``actuator = "kinematic"`` (default): the stroke is the command, or follows it through a
first-order lag of bandwidth ``servo_bandwidth``, discretized exactly:
s_(k+1) = c s_k + (1 - c) cmd_k with c = exp(-2 pi f h), whatever the structure does.
``actuator = "hydraulic"``: the servo-hydraulic actuator with control-structure interaction
(:mod:`structure_fmu.hydraulic`): the stroke follows from the valve flow, the oil column and
the tendons, so floor 1's displacement ``x1`` moves the piston; its exact ZOH over each step
holds cmd and x1.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fmu_kit.description import Clamp, Continuous, Description, Lti, Trip
from fmu_kit.lti import lag_coefficient
from fmu_kit.ports import Core, Port
from fmu_kit.terminate import Terminate

from .hydraulic import OUTPUT_STEP, PARAMETERS, Hydraulic, calculated_ports, hydraulic_ports
from .structure import tendon_ports

ACTUATORS = ("kinematic", "hydraulic")


def _clip(v: float, limit: float) -> float:
    """v limited to [-limit, limit] (plain floats: this is on the per-step path)."""
    return -limit if v < -limit else limit if v > limit else v


class ActiveTendonCore(Core):
    """Commanded stroke (and floor 1's displacement) -> tendon force on floor 1."""

    MODEL = "ActiveTendon"
    DESCRIPTION = "Servo-hydraulic actuator and active tendons: stroke command to floor-1 force"

    @classmethod
    def ports(cls) -> list[Port]:
        dep = ("stroke_cmd", "x1")
        return tendon_ports() + [
            Port("servo_bandwidth", "parameter", "Hz",
                 "Servo bandwidth of the first-order lag (0: ideal, stroke = command; "
                 "kinematic actuator only)", 0.0, min=0.0, max=1000.0),
            Port("stroke_limit", "parameter", "m", "Stroke limit |stroke| (0: none)", 0.0,
                 min=0.0, max=1.0),
            Port("force_limit", "parameter", "N", "Force limit |F| (0: none)", 0.0, min=0.0,
                 max=1e8),
            Port("trip_on_limit", "parameter", "",
                 "A command beyond the stroke limit trips the servo interlock: the FMU asks the "
                 "master to end the simulation there, instead of clipping the command", False,
                 type="Boolean"),
            Port("stroke_cmd", "input", "m", "Commanded actuator stroke"),
            Port("F", "output", "N", "Horizontal tendon force on floor 1 beyond the tendons' "
                 "stiffness in K: 4 kc cos(alpha) stroke", depends=dep),
            Port("stroke", "output", "m", "Actual actuator stroke", depends=dep),
            # declared after the variables above, so that their value references stay
            Port("actuator", "parameter", "", "Actuator model: 'kinematic' (the stroke is the "
                 "command, or its servo_bandwidth lag) or 'hydraulic' (servo-valve, oil column "
                 "and tendons with control-structure interaction: connect x1)", "kinematic",
                 type="String"),
            *hydraulic_ports(),
            Port("x1", "input", "m", "Displacement of floor 1 relative to the ground (moves the "
                 "piston of the hydraulic actuator; sets the tension of both)"),
            Port("tension", "output", "N", "Change of the four tendons' tension from the piston "
                 "held at rest: 4 kc (stroke - cos(alpha) x1), what a load cell reads",
                 depends=dep),
            *calculated_ports(),
        ]

    def setup(self) -> None:
        p = self.params
        kc, alpha = float(p["kc"]), float(p["alpha"])
        self.gain = 4.0 * kc * np.cos(alpha)
        self._tension = (4.0 * kc, -4.0 * kc * np.cos(alpha))
        self.actuator = str(p["actuator"])
        if self.actuator not in ACTUATORS:
            raise ValueError(f"actuator = {self.actuator!r}: expected one of "
                             + ", ".join(repr(a) for a in ACTUATORS))
        self.bandwidth = float(p["servo_bandwidth"])
        if self.bandwidth < 0:
            raise ValueError(f"servo_bandwidth must be >= 0, got {self.bandwidth}")
        self.hydraulic = Hydraulic.from_params(p, kc, alpha)
        self._check_model(p)
        self.stroke_limit = float(p["stroke_limit"]) or np.inf
        self.force_limit = float(p["force_limit"]) or np.inf
        self.trip = bool(p["trip_on_limit"])
        self.s = 0.0  # the stroke (kinematic) or the delivered oil volume per area z (hydraulic)
        self._h = None
        self.output_step = float(p["output_step"])
        if not (np.isfinite(self.output_step) and self.output_step >= 0):
            raise ValueError(f"output_step must be >= 0 and finite, got {self.output_step!r}")
        if self.actuator == "hydraulic":
            hs = self.output_step
            ad, bd, c, d = (self.hydraulic.discrete(hs) if hs else
                            (None, None, *self.hydraulic.continuous[2:]))
            self._cd = np.hstack([c, d])[0].tolist()  # x_p = [c d] [z, cmd, x1]
            if hs:
                self._h, self._c = hs, np.hstack([ad, bd])[0].tolist()

    def _check_step(self, h: float) -> None:
        """The outputs are means over output_step: a step of another length is refused."""
        hs = self.output_step
        if self.actuator == "hydraulic" and hs and abs(h - hs) > 1e-9 * hs:
            raise ValueError(f"the hydraulic actuator averages its outputs over output_step = "
                             f"{hs:g} s but is stepped with h = {h:g} s: set tendon.output_step "
                             f"= {h:g} (or 0 for instantaneous outputs)")

    def _check_model(self, p: dict[str, Any]) -> None:
        """No setting is ignored in silence: the hydraulic parameters need the hydraulic
        actuator, the servo lag the kinematic one."""
        if self.actuator == "hydraulic" and self.bandwidth:
            raise ValueError("servo_bandwidth is the kinematic actuator's lag; actuator = "
                             "'hydraulic' takes its dynamics from servo_gain, valve_gain and the "
                             "oil column: leave servo_bandwidth at 0")
        if self.actuator == "kinematic":
            changed = [n for n, (_, _, start, _, _) in PARAMETERS.items()
                       if float(p[n]) != start]
            if float(p["output_step"]) != OUTPUT_STEP:
                changed.append("output_step")
            if changed:
                raise ValueError(f"{', '.join(changed)} differ from their defaults but actuator "
                                 "= 'kinematic' would ignore them: also set actuator = "
                                 "'hydraulic'")

    def describe(self, h: float, stop: float | None = None) -> Description:
        """Clamp the command to the stroke limit, the actuator (none when ideal, the servo
        lag, or the hydraulic actuator's exact ZOH with inputs cmd and x1 and its output the
        piston's mean over the step when ``output_step`` > 0), clamp the stroke,
        gain 4 kc cos(alpha), clamp the force; the tension 4 kc (stroke - cos(alpha) x1); a
        Trip on the command when ``trip_on_limit`` (and a stroke limit is set)."""
        sl, fl = self.stroke_limit, self.force_limit
        blocks: list = [Clamp("cmd_limit", ["stroke_cmd"], ["cmd"], -sl, sl)]
        if self.trip and np.isfinite(sl):
            blocks.append(Trip("interlock", "stroke_cmd", sl, "stroke command beyond the "
                               "stroke limit: interlock tripped"))
        if self.actuator == "hydraulic":
            self._check_step(h)
            ad, bd, c, d = self.hydraulic.discrete(h, mean=bool(self.output_step))
            blocks += [Lti("actuator", ["cmd", "x1"], ["xp"], ad, bd, c, d, [self.s]),
                       Clamp("stroke_limit", ["xp"], ["stroke"], -sl, sl),
                       Lti.gain("gain", ["stroke"], ["F_raw"], [[self.gain]])]
        elif self.bandwidth == 0:
            blocks.append(Lti.gain("gain", ["cmd"], ["F_raw", "stroke"], [[self.gain], [1.0]]))
        else:
            c = lag_coefficient(self.bandwidth, h)
            blocks += [Lti("servo", ["cmd"], ["s"], [[c]], [[1.0 - c]], [[1.0]], [[0.0]],
                           [self.s]),
                       Clamp("stroke_limit", ["s"], ["stroke"], -sl, sl),
                       Lti.gain("gain", ["stroke"], ["F_raw"], [[self.gain]])]
        blocks += [Clamp("force_limit", ["F_raw"], ["F"], -fl, fl),
                   Lti.gain("tension", ["stroke", "x1"], ["tension"], [self._tension])]
        tunable = {"stroke_limit": "cmd_limit, stroke_limit (lo, hi), interlock.threshold",
                   "force_limit": "force_limit (lo, hi)", "kc": "gain.D, tension.D",
                   "alpha": "gain.D, tension.D"}
        if self.actuator == "hydraulic":  # kc and alpha also enter the actuator's matrices
            del tunable["kc"], tunable["alpha"]
        return Description(self.MODEL, h, self.t, self.input_names, self.output_names, blocks,
                           tunable)

    def continuous(self) -> Continuous:
        """The servo lag s' = 2 pi f (cmd - s) (no state when ideal) and the gain, before the
        ZOH. A stroke or force limit or the trip is refused: saturations stay in CS."""
        if np.isfinite(self.stroke_limit) or np.isfinite(self.force_limit) or self.trip:
            raise ValueError("a stroke limit, a force limit or trip_on_limit has no Model "
                             "Exchange form: saturations stay in co-simulation")
        if self.actuator == "hydraulic":
            raise ValueError("the hydraulic actuator has no Model Exchange export (its outputs "
                             "are means over the step, docs/models.md): use actuator = "
                             "\"kinematic\" or co-simulation")
        g, (k, kx) = self.gain, self._tension
        if self.bandwidth == 0:  # stroke = command: F, stroke and tension are feedthrough
            return Continuous(self.MODEL, self.input_names, self.output_names, [],
                              np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((3, 0)),
                              np.array([[g, 0.0], [1.0, 0.0], [k, kx]]), np.zeros(0),
                              np.zeros(0))
        w = 2.0 * np.pi * self.bandwidth
        return Continuous(self.MODEL, self.input_names, self.output_names, ["s"],
                          np.array([[-w]]), np.array([[w, 0.0]]), np.array([[g], [1.0], [k]]),
                          np.array([[0.0, 0.0], [0.0, 0.0], [0.0, kx]]), np.array([self.s]),
                          np.array([1e-3]), {"s": "m"})

    def outputs(self, u: np.ndarray) -> np.ndarray:
        cmd, x1 = _clip(float(u[0]), self.stroke_limit), float(u[1])
        if self.actuator == "hydraulic":
            c0, c1, c2 = self._cd
            s = _clip(c0 * self.s + c1 * cmd + c2 * x1, self.stroke_limit)
        else:
            s = _clip(cmd if self.bandwidth == 0 else self.s, self.stroke_limit)
        k, kx = self._tension
        return np.array([_clip(self.gain * s, self.force_limit), s, k * s + kx * x1])

    def advance(self, t: float, h: float, u: np.ndarray) -> None:
        if self.trip and abs(u[0]) > self.stroke_limit:
            raise Terminate(f"stroke command {u[0]:.6g} m exceeds the stroke limit "
                               f"{self.stroke_limit:g} m at t = {t:.6g} s: interlock tripped")
        cmd = _clip(float(u[0]), self.stroke_limit)
        if self.actuator == "kinematic" and self.bandwidth == 0:
            self.s = cmd
            return
        if h != self._h:
            self._check_step(h)
            self._h = h
            if self.actuator == "hydraulic":
                ad, bd, _, _ = self.hydraulic.discrete(h, mean=False)
                self._c = np.hstack([ad, bd])[0].tolist()  # z+ = [ad bd] [z, cmd, x1]
            else:
                self._c = lag_coefficient(self.bandwidth, h)
        if self.actuator == "hydraulic":
            c0, c1, c2 = self._c
            self.s = c0 * self.s + c1 * cmd + c2 * float(u[1])
        else:
            self.s = self._c * self.s + (1.0 - self._c) * cmd

    def calculated(self) -> dict[str, Any]:
        hy = self.hydraulic
        return {"loop_gain": hy.loop_gain, "oil_stiffness": hy.oil_stiffness,
                "actuator_pole": hy.pole}
