"""Strain-gauge drift sensors, the analog differentiator and accelerometers (Section 5.1).

Drift: d = E x (strain-gauge bridges below each slab). Drift velocity: the report passes a
second bridge through an analog differentiator. A differentiator of finite bandwidth f_d is
H(s) = s / (1 + s / w_d); applied to the drift it equals the first-order low-pass
1 / (1 + s / w_d) applied to the true drift velocity E v, which is how it is computed here
(exact ZOH pole exp(-w_d h)); ideal when f_d = 0. Accelerometers give the absolute floor
accelerations. Optional Gaussian noise (one sample per step, held) and a subset of floors:
an unmeasured floor's channels read 0.
"""

from __future__ import annotations

import copy

import numpy as np

from fmu_kit.description import Continuous, Description, Lti, NotDescribable, Sequence
from fmu_kit.lti import lag_coefficient
from fmu_kit.ports import Core, Port, vector_ports

from .structure import N_FLOORS, drift_matrix


class SensorsCore(Core):
    """Floor motions -> measured drifts, drift velocities and absolute accelerations."""

    MODEL = "Sensors"
    DESCRIPTION = "Drift sensors, analog differentiator and accelerometers with optional noise"

    @classmethod
    def ports(cls) -> list[Port]:
        n = N_FLOORS
        idx = range(1, n + 1)
        xs, vs, accs = (tuple(f"{b}[{i}]" for i in idx) for b in ("x", "v", "a"))
        return (
            [Port("differentiator_bandwidth", "parameter", "Hz",
                  "Bandwidth of the analog differentiator (0: ideal)", 0.0, min=0.0,
                  max=1e4),
             Port("noise_drift", "parameter", "m", "Rms noise on each drift channel", 0.0,
                  min=0.0, max=0.1),
             Port("noise_velocity", "parameter", "m/s", "Rms noise on each drift velocity", 0.0,
                  min=0.0, max=10.0),
             Port("noise_acceleration", "parameter", "m/s2", "Rms noise on each accelerometer",
                  0.0, min=0.0, max=100.0),
             Port("seed", "parameter", "", "Noise random seed", 0, type="Integer", min=0,
                  max=2**31 - 1)]
            + vector_ports("measured", n, "parameter", "", "Floor {i} is instrumented", True,
                           type="Boolean")
            + vector_ports("x", n, "input", "m", "Displacement of floor {i}")
            + vector_ports("v", n, "input", "m/s", "Velocity of floor {i}")
            + vector_ports("a", n, "input", "m/s2", "Absolute acceleration of floor {i}")
            + vector_ports("drift", n, "output", "m", "Measured drift of story {i}", depends=xs)
            + vector_ports("drift_velocity", n, "output", "m/s",
                           "Measured drift velocity of story {i}", depends=vs)
            + vector_ports("acceleration", n, "output", "m/s2",
                           "Measured absolute acceleration of floor {i}", depends=accs)
        )

    def setup(self) -> None:
        p = self.params
        n = N_FLOORS
        self.n = n
        self.e = drift_matrix(n)
        self.bandwidth = float(p["differentiator_bandwidth"])
        if self.bandwidth < 0:
            raise ValueError(f"differentiator_bandwidth must be >= 0, got {self.bandwidth}")
        mask = np.array([bool(p[f"measured[{i}]"]) for i in range(1, n + 1)], dtype=float)
        self.mask = np.tile(mask, 3)
        self.sigma = np.repeat([float(p["noise_drift"]), float(p["noise_velocity"]),
                                float(p["noise_acceleration"])], n)
        if (self.sigma < 0).any():
            raise ValueError("noise rms values must be >= 0")
        zero = np.zeros((n, n))
        # ideal measurement y = S u of u = [x, v, a] (drift velocity row replaced when filtered)
        self._s = np.block([[self.e, zero, zero],
                            [zero, self.e if self.bandwidth == 0 else zero, zero],
                            [zero, zero, np.eye(n)]])
        self.rng = np.random.default_rng(int(p["seed"]))
        self.noise = self._draw()
        self.zv = np.zeros(n)  # differentiator state (filtered drift velocity)
        self._h = None

    def describe(self, h: float, stop: float | None = None) -> Description:
        """The differentiator's lag (an Lti on E v, when its bandwidth > 0), the pre-drawn
        noise (a Sequence of unit normals, scaled by the rms values, up to ``stop``) and one
        static gain: y = mask (S [x, v, a] + zv + noise)."""
        n, blocks, extra = self.n, [], []
        e, zero = self.e, np.zeros((self.n, self.n))
        vs = [f"v[{i}]" for i in range(1, n + 1)]
        d_extra = []
        if self.bandwidth > 0:
            c = lag_coefficient(self.bandwidth, h)
            zv = [f"zv[{i}]" for i in range(1, n + 1)]
            blocks.append(Lti("differentiator", vs, zv, c * np.eye(n), (1.0 - c) * e, np.eye(n),
                              zero, self.zv))
            extra += zv
            d_extra.append(np.vstack([zero, np.eye(n), zero]))
        if self.sigma.any():
            if stop is None:
                raise NotDescribable(self.MODEL, "sensor noise without a stop time (a Sequence "
                                     "of pre-drawn samples needs its length: describe(h, stop))")
            steps = max(0, round((float(stop) - self.t) / h))
            rng = copy.deepcopy(self.rng)
            draws = [self._unit]
            draws += [rng.standard_normal(3 * n) for _ in range(steps)]
            noise = [f"noise[{i}]" for i in range(1, 3 * n + 1)]
            blocks.append(Sequence("noise", noise, np.array(draws), self.sigma))
            extra += noise
            d_extra.append(np.eye(3 * n))
        d = np.hstack([self._s, *d_extra]) * self.mask[:, None]
        blocks.append(Lti.gain("measure", self.input_names + extra, self.output_names, d))
        return Description(self.MODEL, h, self.t, self.input_names, self.output_names, blocks,
                           {"noise_drift, noise_velocity, noise_acceleration": "noise.scale",
                            "measured[i]": "measure.D (rows)"})

    def continuous(self) -> Continuous:
        """Without noise: the differentiator's lag zv' = w_d (E v - zv) (no state when ideal)
        and y = mask (S [x, v, a] + zv), before the ZOH. Noise is refused (a sampled
        sequence: it stays in co-simulation)."""
        if self.sigma.any():
            raise ValueError("sensor noise (one sample per step) has no Model Exchange form: "
                             "with noise the sensors stay in co-simulation")
        n, e = self.n, self.e
        d = self._s * self.mask[:, None]
        if self.bandwidth == 0:
            return Continuous(self.MODEL, self.input_names, self.output_names, [],
                              np.zeros((0, 0)), np.zeros((0, 3 * n)), np.zeros((3 * n, 0)), d,
                              np.zeros(0), np.zeros(0))
        w = 2.0 * np.pi * self.bandwidth
        zero = np.zeros((n, n))
        b = np.hstack([zero, w * e, zero])
        c = np.vstack([zero, np.eye(n), zero]) * self.mask[:, None]
        states = [f"zv[{i}]" for i in range(1, n + 1)]
        return Continuous(self.MODEL, self.input_names, self.output_names, states,
                          -w * np.eye(n), b, c, d, self.zv.copy(), np.full(n, 1e-2),
                          dict.fromkeys(states, "m/s"))

    def _draw(self) -> np.ndarray:
        if not self.sigma.any():
            return self.noise if hasattr(self, "noise") else np.zeros(3 * self.n)
        self._unit = self.rng.standard_normal(3 * self.n)  # the Sequence of describe()
        return self.sigma * self._unit

    def outputs(self, u: np.ndarray) -> np.ndarray:
        y = self._s @ u + self.noise
        if self.bandwidth > 0:
            y[self.n:2 * self.n] += self.zv
        return y * self.mask

    def advance(self, t: float, h: float, u: np.ndarray) -> None:
        if self.bandwidth > 0:
            if h != self._h:
                self._c, self._h = lag_coefficient(self.bandwidth, h), h
            self.zv = self._c * self.zv + (1.0 - self._c) * (self.e @ u[self.n:2 * self.n])
        self.noise = self._draw()
