"""The frame beyond yield: Table 5-I with a hysteretic spring per story, run by OpenSees.

Below yield the model is exactly Table 5-I (M, K, C). K is split into a shear building
K_shear(k) (story springs k_i between floors i-1 and i) and a linear coupling D = K - K_shear;
each story spring becomes a hysteretic spring of initial stiffness k_i and yield drift d_y,i,
D and C stay linear (docs/models.md, "NonlinearFrame"). The fit: k maximizes trace K_shear
subject to D being positive semi-definite (:func:`shear_fit`), so that the tangent stiffness
D + K_shear(r k) stays positive definite for every pattern of yielded stories (r_i = b_i when
story i yields, else 1; :func:`tangent_eigenvalues`).

Equation of motion in relative coordinates: M x'' + C x' + R(x, history) = F - M 1 ag with
R = D x + E^T s, s the story spring forces and E the first-difference matrix. OpenSees
integrates it (Newmark average acceleration, ``substeps`` steps per communication step) in a
child process per instance (:mod:`structure_fmu.opensees_child`); the absolute acceleration
is computed here from equilibrium, a = x'' + ag = M^-1 (F - C v - R), consistent with x, v
and R (OpenSees' nodeAccel would lag one load step).
"""

from __future__ import annotations

import importlib.util
import itertools
import json
import os
import signal
import subprocess
import sys
import tempfile
import weakref
from pathlib import Path
from typing import Any

import numpy as np
import scipy.optimize as sopt

from fmu_kit.description import Description, Lti
from fmu_kit.ports import Core, Port, vector_from, vector_ports
from fmu_kit.units import G0

from . import opensees_child as child
from .frame import response_ports
from .structure import N_FLOORS, Structure, damping_ports, drift_matrix, structure_ports

#: default yield drift (m) of every story: above the 25 % El Centro peaks 5.9 / 7.0 / 3.8 mm
#: (the report's run stayed elastic), below the 50 % ones of stories 1 and 2
YIELD_DRIFT = 0.008
#: default post-yield stiffness ratio b (of the story spring's initial stiffness)
POST_YIELD_RATIO = 0.05
#: default substeps per communication step: at 1 ms, histories within 0.1 % of each peak
SUBSTEPS = 10
#: Newton tolerance on the unbalanced force (N)
TOLERANCE = 1e-8
#: what ``mdof analyze`` is told about this core's description
NONLINEAR = "nonlinear: small-signal at the initial stiffness"
#: the child's program, read when this module is imported: a host that extracts FMUs of the same
#: content to several folders reuses the first one's modules, whose folder may be gone since
CHILD_SOURCE = Path(child.__file__).read_text(encoding="utf-8")


def shear_stiffness(k: np.ndarray) -> np.ndarray:
    """K_shear of story springs ``k``: k_i between floors i-1 and i (floor 0: the ground)."""
    e = drift_matrix(len(k))
    return e.T @ np.diag(k) @ e


def shear_fit(K: np.ndarray) -> np.ndarray:
    """Story stiffnesses k maximizing trace K_shear(k) subject to D = K - K_shear(k) >= 0.

    The hysteretic springs take as much of the stiffness as they can while the coupling D
    stays positive semi-definite (trace D, the sum of its eigenvalues, is minimal). Solved
    from a feasible start (k_i = lambda_min(K) / 4: lambda_max(K_shear) <= 4 k_i), then scaled
    back onto the feasible set by bisection (D + (1 - t) K_shear(k) is monotone in t). For
    Table 5-I: 6724.0 / 3980.8 / 6264.5 lb/in.
    """
    K = 0.5 * (K + K.T)
    n = K.shape[0]
    lam = float(np.linalg.eigvalsh(K).min())
    scale = float(np.abs(K).max())
    x0 = np.full(n, lam / 4.0) / scale

    def low(x: np.ndarray) -> float:
        return float(np.linalg.eigvalsh(K / scale - shear_stiffness(x)).min())

    r = sopt.minimize(lambda x: -np.trace(shear_stiffness(x)), x0, method="SLSQP",
                      constraints=[{"type": "ineq", "fun": low}],
                      bounds=[(0.0, None)] * n, options={"maxiter": 500, "ftol": 1e-14})
    k = r.x if r.success and np.all(r.x > 0) else x0
    # the optimizer's stopping point depends on the BLAS threads (a Dask worker has one; ~1e-8
    # relative for Table 5-I, the optimum is flat): backed off by 1e-5 and rounded down to
    # 1e-5 of max |K|, so that the fit is the same bits in every process. Lowering any k_i
    # adds K_shear(dk) >= 0 to D, so D stays PSD with a smallest eigenvalue ~1e-5 k > 0
    # rather than round-off
    k = np.floor(k * (1.0 - 1e-5) * 1e5) / 1e5
    if low(k) < 0:
        lo, hi = 0.0, 1.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if low(mid * k) >= 0 else (lo, mid)
        k = lo * k
    return k * scale


def tangent_eigenvalues(k: np.ndarray, d: np.ndarray, ratio: np.ndarray
                        ) -> dict[tuple[int, ...], float]:
    """Smallest eigenvalue of the tangent stiffness D + K_shear(r k) for every pattern of
    yielded stories (a tuple of 0/1 per story, at least one 1; r_i = ``ratio[i]`` if yielded)."""
    out = {}
    for pattern in itertools.product((0, 1), repeat=len(k)):
        if any(pattern):
            r = np.where(np.array(pattern) == 1, ratio, 1.0)
            out[pattern] = float(np.linalg.eigvalsh(d + shear_stiffness(r * k)).min())
    return out


def p_delta_stiffness(m: np.ndarray, heights: np.ndarray) -> np.ndarray:
    """Geometric stiffness of the floor weights: story i carries P_i = g sum_(j>=i) m_j over
    its height h_i, -P_i / h_i on its drift (linear, small rotations)."""
    w = G0 * np.cumsum(np.diag(m)[::-1])[::-1]
    e = drift_matrix(len(w))
    return e.T @ np.diag(-w / heights) @ e


def python_executable() -> str:
    """The Python that runs the child: this process's, or its environment's ``bin/python``
    when this process is not a Python (a C host that embeds libpython)."""
    exe = sys.executable or ""
    if os.path.basename(exe).startswith("python") and os.path.isfile(exe):
        return exe
    v = sys.version_info
    for name in (f"python{v.major}.{v.minor}", "python3"):
        cand = Path(sys.prefix) / "bin" / name
        if cand.is_file():
            return str(cand)
    return exe or "python3"


def openseespy_installed() -> bool:
    """True if this Python can import openseespy (checked without loading OpenSees)."""
    try:
        return importlib.util.find_spec("openseespy") is not None
    except (ImportError, ValueError):
        return False


#: the child's OpenMP / BLAS threads: one, whatever the host's environment says (Dask workers
#: set 1, a shell usually nothing), so that a run gives the same bits in every process; for a
#: 3-DOF model more threads are only overhead
ONE_THREAD = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


class OpenSeesProcess:
    """One child Python running :mod:`structure_fmu.opensees_child` over two pipes.

    The child ends with this object (:meth:`close`, or when it is garbage-collected), and by
    end of file on its stdin whenever this process ends, however it ends.
    """

    def __init__(self, cfg: dict[str, Any]) -> None:
        self.log = tempfile.TemporaryFile()
        self._read = 0
        self.proc = subprocess.Popen(
            [python_executable(), "-u", "-c", CHILD_SOURCE], stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, stderr=self.log, close_fds=True, start_new_session=True,
            env={**os.environ, **ONE_THREAD})
        self._finalizer = weakref.finalize(self, _stop, self.proc, self.log)
        self.request(b"I" + json.dumps(cfg).encode())

    def request(self, payload: bytes) -> bytes:
        """Send one request; the reply's payload, or RuntimeError with the child's message."""
        try:
            child.send(self.proc.stdin, payload)
            reply = child.receive(self.proc.stdout)
        except (BrokenPipeError, OSError):
            reply = None
        if reply is None:
            tail = " ".join(self.lines()[-3:])
            raise RuntimeError(f"the OpenSees child process (pid {self.proc.pid}) "
                               f"{_ended(self.proc)}" + (f"; its last output: {tail}" if tail
                                                          else ""))
        if reply[:1] == b"E":
            raise RuntimeError(reply[1:].decode(errors="replace"))
        return reply[1:]

    def lines(self) -> list[str]:
        """What the child wrote since the last call, as lines."""
        self.log.seek(self._read)
        text = self.log.read()
        self._read += len(text)
        return [s for s in text.decode(errors="replace").splitlines() if s.strip()]

    def close(self) -> None:
        self._finalizer()


def _ended(proc: subprocess.Popen) -> str:
    """How the child ended, from its exit status ("was killed by signal SIGKILL", "exited
    with code 3"), waited for briefly: its pipe closes just before it is reaped."""
    try:
        code = proc.wait(timeout=2)
    except subprocess.TimeoutExpired:
        return "closed its pipe and is still running"
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = str(-code)
        return f"was killed by signal {name}"
    return f"exited with code {code} before it answered"


def _stop(proc: subprocess.Popen, log: Any) -> None:
    try:
        child.send(proc.stdin, b"Q")
        proc.stdin.close()
        proc.wait(timeout=5)
    except (OSError, ValueError, subprocess.TimeoutExpired):
        proc.kill()
        proc.wait()
    for f in (proc.stdout, log):
        f.close()


class NonlinearFrameCore(Core):
    """3-DOF frame of Table 5-I with hysteretic stories, integrated by OpenSees."""

    MODEL = "NonlinearFrame"
    DESCRIPTION = ("3-story frame of NCEER-88-0025 (Table 5-I) with a hysteretic spring per "
                   "story, run by OpenSees (openseespy) in a child process")
    DEFAULT_EXPERIMENT = (0.0, 10.0, 0.001)
    FMU_STATE = False
    REQUIRES = ("openseespy",)
    NOT_NATIVE = ("a nonlinear OpenSees model: its description is the small-signal "
                  "linearization at the initial stiffness, not the model")

    @classmethod
    def ports(cls) -> list[Port]:
        n = N_FLOORS
        modal = Structure().modal
        return (
            structure_ports()
            + vector_ports("yield_drift", n, "parameter", "m",
                           "Yield drift of story {i}'s hysteretic spring", YIELD_DRIFT,
                           min=1e-4, max=1.0)
            + vector_ports("post_yield_ratio", n, "parameter", "1", "Post-yield stiffness of "
                           "story {i}'s spring over its initial stiffness, 0 < b < 1",
                           POST_YIELD_RATIO, min=1e-3, max=0.99)
            + [Port("hysteresis", "parameter", "", "Story springs: 'bilinear' (sharp yield, "
                    "kinematic hardening, OpenSees Steel01), 'steel02' (Menegotto-Pinto) or "
                    "'boucwen'", "bilinear", type="String"),
               # the materials' admissible shapes: docs/nonlinear.md, "Ranges"
               Port("steel02_R0", "parameter", "1", "Steel02: transition shape R0", 18.0,
                    min=1.0, max=30.0),
               Port("steel02_cR1", "parameter", "1", "Steel02: transition shape cR1", 0.925,
                    min=0.0, max=0.95),
               Port("steel02_cR2", "parameter", "1", "Steel02: transition shape cR2", 0.15,
                    min=0.01, max=1.0),
               Port("boucwen_n", "parameter", "1", "Bouc-Wen: sharpness n", 2.0, min=1.0,
                    max=20.0),
               Port("boucwen_gamma", "parameter", "1", "Bouc-Wen: gamma / (beta + gamma)", 0.5,
                    min=-1.0, max=0.5),
               Port("substeps", "parameter", "", "OpenSees (Newmark) steps per communication "
                    "step", SUBSTEPS, type="Integer", min=1, max=1000),
               Port("p_delta", "parameter", "", "P-Delta from the floor weights and the story "
                    "heights", False, type="Boolean")]
            + vector_ports("story_height", n, "parameter", "m",
                           "Height of story {i} (used with p_delta)", 0.0, min=0.0, max=100.0)
            + response_ports(n)
            + vector_ports("R", n, "output", "N", "Restoring force on floor {i} (stiffness, "
                           "hysteresis, P-Delta; not damping)")
            + vector_ports("shear", n, "output", "N", "Story shear of story {i}: the restoring "
                           "forces of floors i and above")
            + vector_ports("spring_force", n, "output", "N",
                           "Force in story {i}'s hysteretic spring")
            + [Port("hysteretic_energy", "output", "J", "Energy dissipated by the story "
                    "springs: their work less their recoverable elastic energy")]
            + vector_ports("k_story", n, "calculatedParameter", "N/m",
                           "Initial stiffness of story {i}'s spring (the shear fit)", 0.0)
            + vector_ports("f", n, "calculatedParameter", "Hz", "Natural frequency of mode {i} "
                           "(initial stiffness)", modal.frequency_hz)
            + vector_ports("zeta", n, "calculatedParameter", "1", "Damping ratio of mode {i} "
                           "(initial stiffness)", modal.damping)
            + damping_ports()
        )

    def setup(self) -> None:
        if not openseespy_installed():
            raise ValueError("NonlinearFrame needs openseespy in the host's Python "
                             f"({python_executable()}): pip install 'mdof-active-control[opensees]'")
        p = self.params
        s = self.structure = Structure.from_params(p)
        n = s.n
        if not np.array_equal(s.M, np.diag(np.diag(s.M))):
            raise ValueError("M must be diagonal (OpenSees lumps a mass at each floor)")
        dy, b = vector_from(p, "yield_drift", n), vector_from(p, "post_yield_ratio", n)
        if not (np.isfinite(dy).all() and (dy > 0).all()):
            raise ValueError(f"yield_drift[i] must be > 0 (m), got {dy.tolist()}")
        if not (np.isfinite(b).all() and (b > 0).all() and (b < 1).all()):
            raise ValueError(f"post_yield_ratio[i] must satisfy 0 < b < 1, got {b.tolist()}")
        model = str(p["hysteresis"])
        if model not in child.HYSTERESIS:
            raise ValueError(f"hysteresis = {model!r}: expected one of "
                             + ", ".join(repr(h) for h in child.HYSTERESIS))
        substeps = p["substeps"]
        if isinstance(substeps, bool) or int(substeps) != substeps or int(substeps) < 1:
            raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
        self.k = shear_fit(s.K)
        self.d = s.K - shear_stiffness(self.k)
        if bool(p["p_delta"]):
            heights = vector_from(p, "story_height", n)
            if not (np.isfinite(heights).all() and (heights > 0).all()):
                raise ValueError("p_delta needs every story_height[i] > 0 (m): the report "
                                 "gives no story heights")
            self.d = self.d + p_delta_stiffness(s.M, heights)
        low = min(tangent_eigenvalues(self.k, self.d, b).values())
        if low <= 0:
            raise ValueError(f"the tangent stiffness after yield is not positive definite "
                             f"(smallest eigenvalue {low:.6g} N/m): the run would diverge")
        self._e = drift_matrix(n)
        self._minv = np.linalg.inv(s.M)
        self._mass = np.diag(s.M).copy()
        cfg = {"mass": self._mass.tolist(), "k_story": self.k.tolist(),
               "coupling": self.d.tolist(), "damping": s.C.tolist(),
               "yield_drift": dy.tolist(), "ratio": b.tolist(), "hysteresis": model,
               "steel02": [float(p[f"steel02_{k}"]) for k in ("R0", "cR1", "cR2")],
               "boucwen": [float(p["boucwen_n"]), float(p["boucwen_gamma"])],
               "substeps": int(substeps), "tolerance": TOLERANCE}
        self.x, self.v, self.s = np.zeros(n), np.zeros(n), np.zeros(n)
        self.energy = 0.0
        self.opensees = OpenSeesProcess(cfg)

    def restoring(self) -> np.ndarray:
        """R = D x + E^T s: the floors' restoring forces (no damping)."""
        return self.d @ self.x + self._e.T @ self.s

    def outputs(self, u: np.ndarray) -> np.ndarray:
        r = self.restoring()
        a = self._minv @ (u[1:] - self.structure.C @ self.v - r)
        shear = np.cumsum(r[::-1])[::-1]
        return np.concatenate((self.x, self.v, a, self._e @ self.x, self._e @ self.v, r, shear,
                               self.s, [self.energy]))

    def advance(self, t: float, h: float, u: np.ndarray) -> None:
        loads = u[1:] - self._mass * u[0]  # F - M 1 ag (M diagonal)
        acc = self._minv @ (loads - self.structure.C @ self.v - self.restoring())  # relative
        try:
            y = child.unpack(self.opensees.request(
                b"S" + child.pack([h, *loads.tolist(), *acc.tolist()])))
        finally:
            self._lines = self.opensees.lines()
        n = self.structure.n
        self.x, self.v, self.s = (np.array(y[i * n:(i + 1) * n]) for i in range(3))
        self.energy = y[3 * n]

    def log_lines(self) -> list[str]:
        """OpenSees' output since the last call (the adapter logs it)."""
        out, self._lines = getattr(self, "_lines", []), []
        return out

    def close(self) -> None:
        """End the OpenSees child process."""
        self.opensees.close()

    def __deepcopy__(self, memo: dict) -> NonlinearFrameCore:
        raise TypeError(f"{self.MODEL}: the state lives in an OpenSees process and cannot be "
                        "copied (canGetAndSetFMUstate is false)")

    def describe(self, h: float, stop: float | None = None) -> Description:
        """The small-signal linearization at the initial stiffness (Table 5-I): the Frame's
        exact ZOH with R = K x, shear, spring forces k_i drift_i and zero hysteretic energy as
        further outputs; marked :data:`NONLINEAR`."""
        s, n, e = self.structure, self.structure.n, self._e
        ad, bd = s.discrete(h)
        zero = np.zeros((n, n))
        minv = self._minv
        cy = np.block([[np.eye(n), zero], [zero, np.eye(n)], [-minv @ s.K, -minv @ s.C],
                       [e, zero], [zero, e], [s.K, zero], [np.triu(np.ones((n, n))) @ s.K, zero],
                       [np.diag(self.k) @ e, zero], [np.zeros((1, 2 * n))]])
        dy = np.zeros((cy.shape[0], 1 + n))
        dy[2 * n:3 * n, 1:] = minv
        z = np.concatenate([self.x, self.v])
        lti = Lti("frame", self.input_names, self.output_names, ad, bd, cy, dy, z)
        return Description(self.MODEL, h, self.t, self.input_names, self.output_names, [lti],
                           nonlinear=NONLINEAR)

    def calculated(self) -> dict[str, Any]:
        m = self.structure.modal
        out = {f"k_story[{i + 1}]": float(self.k[i]) for i in range(self.structure.n)}
        out.update({f"f[{i + 1}]": float(m.frequency_hz[i]) for i in range(self.structure.n)})
        out.update({f"zeta[{i + 1}]": float(m.damping[i]) for i in range(self.structure.n)})
        return out
