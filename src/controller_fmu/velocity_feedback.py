"""Direct drift-velocity feedback: the simplest active damper, u = -sum_i g_i d'_i.

Not an algorithm of the report; a reference controller for tests and a baseline for users
(a viscous damper of coefficient c on story 1 is g_1 = c / (4 kc cos alpha) with u the stroke).
"""

from __future__ import annotations

import numpy as np

from fmu_kit.description import Description, Lti
from fmu_kit.ports import Core, Port, vector_from, vector_ports
from structure_fmu.structure import N_FLOORS


class VelocityFeedbackCore(Core):
    """Static feedback of the measured drift velocities to the actuator stroke command."""

    MODEL = "VelocityFeedback"
    DESCRIPTION = "Direct drift-velocity feedback u = -sum g_i drift_velocity_i (stroke command)"

    @classmethod
    def ports(cls) -> list[Port]:
        n = N_FLOORS
        dv = tuple(f"drift_velocity[{i}]" for i in range(1, n + 1))
        return (vector_ports("g", n, "parameter", "s", "Gain on the drift velocity of story {i}",
                             min=-1.0, max=1.0)
                + vector_ports("drift_velocity", n, "input", "m/s",
                               "Measured drift velocity of story {i}")
                + [Port("u", "output", "m", "Actuator stroke command", depends=dv)])

    def setup(self) -> None:
        self.g = vector_from(self.params, "g", N_FLOORS)

    def describe(self, h: float, stop: float | None = None) -> Description:
        """One static gain -g."""
        lti = Lti.gain("gain", self.input_names, self.output_names, -self.g[None, :])
        return Description(self.MODEL, h, self.t, self.input_names, self.output_names, [lti],
                           {"g[i]": "gain.D"})

    def outputs(self, u: np.ndarray) -> np.ndarray:
        return np.array([-self.g @ u])

    def advance(self, t: float, h: float, u: np.ndarray) -> None:
        pass


