"""The OpenSees side of :mod:`structure_fmu.nonlinear_frame`: one child process per instance.

openseespy holds one model per process and writes to file descriptors 1 and 2 (at interpreter
exit: "Process 0 Terminating"), where no FMU logger can catch it. So each NonlinearFrame
instance runs this file as a script in a child Python (``python opensees_child.py``) and talks
to it over its stdin/stdout pipes; the child moves its own fds 1 and 2 to the log file the
parent gave it as stderr, which the parent forwards to the FMU logger line by line.

Protocol (both directions): a message is a 4-byte little-endian length and a payload. The
parent sends ``b"I" + JSON`` (build the model, :class:`Model`), ``b"S" + float64 [h, P, a]``
(one communication step of ``h`` with the nodal loads ``P`` held, in ``substeps`` Newmark
steps, from the relative floor accelerations ``a`` in equilibrium with ``P``) or ``b"Q"``
(quit). The child answers ``b"O" + float64 [x, v, s, e]`` (floor displacements and
velocities, story spring forces, hysteretic energy) or ``b"E" + message``.
End of file on its stdin (the parent died, however) ends the child.

This module imports nothing but the standard library at import time, so the parent imports it
for the protocol without loading OpenSees.
"""

from __future__ import annotations

import ctypes
import importlib.util
import json
import os
import signal
import struct
import sys
from typing import Any, BinaryIO

#: supported hysteresis models (the story springs' uniaxial materials)
HYSTERESIS = ("bilinear", "steel02", "boucwen")
#: plastic deformation increments below this fraction of the yield drift are round-off
PLASTIC_ROUNDOFF = 1e-9


def send(out: BinaryIO, payload: bytes) -> None:
    """Write one message."""
    out.write(struct.pack("<I", len(payload)) + payload)
    out.flush()


def receive(inp: BinaryIO) -> bytes | None:
    """Read one message; None at end of file."""
    head = inp.read(4)
    if len(head) < 4:
        return None
    n = struct.unpack("<I", head)[0]
    data = inp.read(n)
    if len(data) < n:
        return None
    return data


def pack(values: list[float] | tuple[float, ...]) -> bytes:
    return struct.pack(f"<{len(values)}d", *values)


def unpack(data: bytes) -> tuple[float, ...]:
    return struct.unpack(f"<{len(data) // 8}d", data)


def load_openseespy() -> Any:
    """``openseespy.opensees``. Its bundled liblapack needs the bundled libblas, which the
    dynamic loader does not find by itself (no RUNPATH): those libraries are loaded first."""
    spec = importlib.util.find_spec("openseespylinux")
    if spec is not None and spec.origin:
        lib = os.path.join(os.path.dirname(spec.origin), "lib")
        for name in ("libquadmath.so.0", "libgfortran.so.4", "libblas.so.3"):
            if os.path.isfile(os.path.join(lib, name)):
                ctypes.CDLL(os.path.join(lib, name), mode=ctypes.RTLD_GLOBAL)
    import openseespy.opensees as ops

    return ops


class Model:
    """The OpenSees model of one instance (docs/models.md, "NonlinearFrame").

    Nodes 1..n (the floors, one DOF each) and the fixed ground node 0. Story i: a zeroLength
    spring between nodes i-1 and i with the hysteretic material of initial stiffness k_i and
    yield drift d_y,i. The linear rest: six zeroLength Elastic springs (node pairs and node to
    ground) carrying the coupling stiffness D (plus the P-Delta geometric stiffness) and the
    viscous matrix C, which every symmetric n x n matrix can be split into. Newmark average
    acceleration, Newton iterations.
    """

    def __init__(self, ops: Any, cfg: dict[str, Any]) -> None:
        self.ops = ops
        n = self.n = len(cfg["mass"])
        self.substeps = int(cfg["substeps"])
        self.k0 = [float(k) for k in cfg["k_story"]]
        ops.wipe()
        ops.model("basic", "-ndm", 1, "-ndf", 1)
        for i in range(n + 1):
            ops.node(i, 0.0)
        ops.fix(0, 1)
        for i in range(1, n + 1):
            ops.mass(i, float(cfg["mass"][i - 1]))
        self.story = []
        for i in range(1, n + 1):
            self._story_material(i, cfg, i - 1)
            ops.element("zeroLength", i, i - 1, i, "-mat", i, "-dir", 1)
            self.story.append(i)
        # linear springs and dashpots: D and C as node-to-node and node-to-ground elements
        tag = 100
        d, c = cfg["coupling"], cfg["damping"]
        for i in range(n):
            for j in range(i, n):
                if i == j:  # to the ground: the row sums
                    k = sum(d[i][m] for m in range(n))
                    eta = sum(c[i][m] for m in range(n))
                    a, b = 0, i + 1
                else:
                    k, eta, a, b = -d[i][j], -c[i][j], i + 1, j + 1
                if k == 0.0 and eta == 0.0:
                    continue
                ops.uniaxialMaterial("Elastic", tag, float(k), float(eta))
                ops.element("zeroLength", tag, a, b, "-mat", tag, "-dir", 1)
                tag += 1
        ops.timeSeries("Constant", 1)
        self.loaded = False
        ops.constraints("Plain")
        ops.numberer("Plain")
        ops.system("FullGeneral")
        ops.test("NormUnbalance", float(cfg["tolerance"]), 50)
        ops.algorithm("Newton")
        ops.integrator("Newmark", 0.5, 0.25)
        ops.analysis("Transient")
        self.energy = 0.0  # dissipated by the story springs (J)
        self.dy = [float(v) for v in cfg["yield_drift"]]
        self.drift = [0.0] * n
        self.force = [0.0] * n

    def _story_material(self, tag: int, cfg: dict[str, Any], i: int) -> None:
        ops, k, dy, b = self.ops, self.k0[i], float(cfg["yield_drift"][i]), float(cfg["ratio"][i])
        model = cfg["hysteresis"]
        if model == "bilinear":
            ops.uniaxialMaterial("Steel01", tag, k * dy, k, b)
        elif model == "steel02":
            ops.uniaxialMaterial("Steel02", tag, k * dy, k, b, *map(float, cfg["steel02"]))
        else:  # Bouc-Wen: z saturates at (A / (beta + gamma))^(1/n) = d_y with A = 1
            nw, g = (float(v) for v in cfg["boucwen"])
            s = dy ** -nw
            ops.uniaxialMaterial("BoucWen", tag, b, k, nw, g * s, (1.0 - g) * s, 1.0, 0.0, 0.0,
                                 0.0)

    def step(self, h: float, loads: tuple[float, ...], accel: tuple[float, ...]) -> list[float]:
        """One communication step with the nodal loads held; the state after it. ``accel``: the
        floors' relative accelerations at the start, in equilibrium with the new loads (so
        that Newmark holds the load over the step instead of ramping it over a substep)."""
        ops, n = self.ops, self.n
        for i in range(n):
            ops.setNodeAccel(i + 1, 1, float(accel[i]), "-commit")
        ops.domainChange()  # the integrator takes the committed accelerations
        if self.loaded:
            ops.remove("loadPattern", 1)
        ops.pattern("Plain", 1, 1)
        for i in range(n):
            ops.load(i + 1, float(loads[i]))
        self.loaded = True
        dt = h / self.substeps
        if ops.analyze(self.substeps, dt) != 0:
            raise RuntimeError(f"OpenSees: the Newton iterations did not converge by t = "
                               f"{ops.getTime():.6g} s (steps of {dt:.3g} s)")
        for i, e in enumerate(self.story):
            d = ops.eleResponse(e, "deformation")[0]
            f = ops.eleResponse(e, "force")[1]
            # dissipated work over the step, trapezoidal: the mean force times the plastic
            # deformation increment (the drift increment less its elastic part); increments
            # below 1e-9 of the yield drift are round-off (an elastic step dissipates nothing)
            plastic = (d - self.drift[i]) - (f - self.force[i]) / self.k0[i]
            if abs(plastic) > PLASTIC_ROUNDOFF * self.dy[i]:
                self.energy += 0.5 * (f + self.force[i]) * plastic
            self.drift[i], self.force[i] = d, f
        x = [ops.nodeDisp(i + 1, 1) for i in range(n)]
        v = [ops.nodeVel(i + 1, 1) for i in range(n)]
        e = self.energy
        return x + v + list(self.force) + [e]


def main() -> int:
    """Serve one instance: build on ``I``, step on ``S``, until ``Q`` or end of file."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C
    inp = os.fdopen(os.dup(0), "rb")
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # OpenSees' prints go to the log file the parent reads
    devnull = os.open(os.devnull, os.O_RDONLY)
    os.dup2(devnull, 0)
    model: Model | None = None
    ops = None
    while True:
        msg = receive(inp)
        if msg is None or msg[:1] == b"Q":
            return 0
        try:
            if msg[:1] == b"I":
                ops = ops or load_openseespy()
                model = Model(ops, json.loads(msg[1:].decode()))
                send(out, b"O")
            elif msg[:1] == b"S" and model is not None:
                vals = unpack(msg[1:])
                n = model.n
                send(out, b"O" + pack(model.step(vals[0], vals[1:n + 1], vals[n + 1:])))
            else:
                send(out, b"E" + f"unexpected request {msg[:1]!r}".encode())
        except Exception as exc:  # the parent raises it as the step's error
            send(out, b"E" + f"{type(exc).__name__}: {exc}".encode())
        sys.stderr.flush()


if __name__ == "__main__":
    sys.exit(main())
