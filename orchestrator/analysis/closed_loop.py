"""A scenario's components composed into one discrete closed-loop system, before it runs.

Every component built from this project's cores describes itself (``core.describe(m h)``,
:mod:`fmu_kit.description`); :func:`fmu_kit.description.linearize_periodic` turns each
description into one discrete LTI piece per step of its own period. :func:`compose` wires the
pieces exactly as the master executes the schedule (``docs/master.md``, ``docs/analysis.md``):

* at base step k every component due at k (k divisible by its step multiple m) gives its
  outputs from its state and its inputs at t_k; a component not due holds the outputs read at
  its last step (the held outputs are states of the composed system when m > 1);
* a zero-delay connection gives its destination the source's value at the same t_k: the
  Gauss-Seidel sweep along feedthrough chains is the exact solution of the linear equations
  y = C x + D u, u = (sources at t_k), which :func:`compose` solves directly (a cycle through
  feedthrough is the algebraic loop the master refuses);
* a connection delayed by n steps is a shift register of n cells holding the source's values
  at t_(k-1) .. t_(k-n) (before the start: the destination's start value, a constant, zero in
  deviation form);
* every component due at k steps over m h with its inputs held: its piece's x+ = A x + B u.

The composed system is periodic with period P = lcm(m_c p_c) base steps (p_c: the pieces of a
component whose sample period is several of its steps); its map over one period is the
monodromy matrix whose eigenvalues decide stability. Table and Sequence outputs (ground motion,
sensor noise) are the exogenous inputs. Clamps are taken as inactive and trips ignored: a loop
with finite limits is analysed "small-signal".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from fmu_kit.description import (
    Description,
    NotDescribable,
    StateSpace,
    lift,
    linearize_periodic,
)
from orchestrator.cosim import scenario as sc
from orchestrator.cosim.resolve import FILE_PARAMETER, Origin, check_parameter_names, core_of, origin_of
from orchestrator.errors import MdofError

#: stable means a spectral radius below this
STABLE_RHO = 1.0 - 1e-9
#: the delays searched for margins (s)
SEARCH_RANGE = (0.0, 0.15)
#: models whose outputs are "the controller's output" (classical margins break there)
CONTROLLERS = ("LqrController", "IocOpenLoop", "IocClosedLoop", "IocOpenClosedLoop",
               "VelocityFeedback")


@dataclass(eq=False)
class Part:
    """One component's linearization at its own step m h.

    Attributes
    ----------
    name, model : str
        Scenario component name and core model.
    multiple : int
        Step multiple m (steps every m base steps).
    pieces : list of StateSpace
        One per own step of its period (:func:`fmu_kit.description.linearize_periodic`).
    params : dict
        The parameters it was made with.
    """

    name: str
    model: str
    multiple: int
    pieces: list[StateSpace]
    params: dict[str, Any] = field(default_factory=dict)
    desc: Description | None = None

    @property
    def inputs(self) -> list[str]:
        p = self.pieces[0]
        return p.inputs[:len(p.inputs) - len(p.exogenous)]

    @property
    def outputs(self) -> list[str]:
        return self.pieces[0].outputs

    @property
    def exogenous(self) -> list[str]:
        return self.pieces[0].exogenous

    @property
    def states(self) -> list[str]:
        return self.pieces[0].states

    @property
    def period_base_steps(self) -> int:
        return self.multiple * len(self.pieces)

    @property
    def small_signal(self) -> bool:
        return self.pieces[0].small_signal

    def open_loop_poles(self) -> np.ndarray:
        """Continuous-equivalent poles s of the component alone (its own states; -inf for a
        pole at z = 0)."""
        z = self.open_loop_z()
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.log(z) / (self.pieces[0].h * len(self.pieces))
        return np.where(z == 0, -np.inf, s)

    def open_loop_z(self, steps: int | None = None) -> np.ndarray:
        """Eigenvalues of the component's map over ``steps`` base steps (default: its period;
        a multiple of it)."""
        z = self._own_z
        return z.copy() if steps is None else z ** (steps // self.period_base_steps)

    @cached_property
    def _own_z(self) -> np.ndarray:
        """Eigenvalues of the map over its period (a Part is never changed once made)."""
        a = lift(self.pieces)[0]
        return np.linalg.eigvals(a).astype(complex) if a.size else np.zeros(0, dtype=complex)


def _typed(port_type: str, value: Any, base: Path | None) -> Any:
    if port_type == "Real" and isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    if port_type == "String":
        f = sc.file_parameter(value, base)
        return str(f) if f is not None else value
    return value


def missing_requirements(s: sc.Scenario) -> list[str]:
    """The Python packages the cores of ``s`` need (their ``REQUIRES``) that this Python
    cannot import, e.g. openseespy for a NonlinearFrame."""
    need = []
    for comp in s.components.values():
        cls = core_of(comp.fmu, s.base_dir)
        need += cls.missing_requirements() if cls is not None else []
    return list(dict.fromkeys(need))


def _check_fixed(where: str, origin: Origin, given: dict[str, Any]) -> None:
    """MdofError for a parameter the scenario sets to another value than the one a native
    FMU's description fixes (the FMU refuses it at run time: there is no such loop)."""
    for k in sorted(origin.fixed & set(given)):
        v, want = given[k], origin.values[k]
        same = (Path(str(v)).name == str(want)) if isinstance(want, str) else (
            not isinstance(v, str) and float(v) == float(want))
        if not same:
            raise MdofError(f"{where}: {k} = {v!r}, but its native description fixes {k} at "
                            f"{want!r}; re-export it at that value: {origin.reexport}")


def make_parts(s: sc.Scenario) -> dict[str, Part]:
    """Every component of ``s`` linearized at its step (scenario order).

    Raises
    ------
    MdofError
        A component not built from this project's cores (a foreign FMU: no description), a
        parameter its core refuses, or an element its description cannot express.
    """
    check_parameter_names(s)
    parts: dict[str, Part] = {}
    for name, comp in s.components.items():
        where = f"{s.name}: component {name} ({comp.fmu})"
        try:
            origin = origin_of(comp.fmu, s.base_dir, comp.parameters)
        except MdofError as exc:
            raise type(exc)(f"{where} has no description: {exc}; mdof analyze composes "
                            "described components only") from None
        cls = origin.core
        types = {p.name: p.type for p in cls.ports()}
        given = {k: v for k, v in comp.parameters.items() if k != FILE_PARAMETER}
        _check_fixed(where, origin, given)
        params = {k: _typed(types.get(k, "Real"), v, s.base_dir)
                  for k, v in {**origin.values, **given}.items()}
        hc = comp.step_multiple * s.step
        if origin.native and not math.isclose(origin.h, hc, rel_tol=1e-12):
            raise MdofError(f"{where}: its native description is discretized for h = "
                            f"{origin.h:g} s, the component steps every {hc:g} s; mdof "
                            f"analyze composes a native FMU at its own step (re-export: "
                            f"{origin.reexport})")
        try:
            core = cls(params, start_time=s.start)
            desc = core.describe(hc, s.stop)
            pieces = linearize_periodic(desc)
        except NotDescribable as exc:
            raise MdofError(f"{s.name}: component {name}: {exc}") from None
        except (KeyError, ValueError) as exc:
            raise MdofError(f"{s.name}: components.{name}: {exc}") from None
        parts[name] = Part(name, cls.MODEL, comp.step_multiple, pieces, params, desc)
    return parts


@dataclass(eq=False)
class Composed:
    """The closed loop as a P-periodic discrete system at the base step h.

    Attributes
    ----------
    phases : list of (A, B, C, D)
        Phase i maps (z_k, w_k) to (z_(k+1), y_k) at base steps k = i mod P.
    states, inputs, outputs : list of str
        ``inputs``: the exogenous signals ("comp.signal") then, for a broken loop, the
        injected signal at the break ("break:<connection>").
    h : float
        Base step.
    small_signal : list of str
        Components with finite clamps or trips (taken as inactive) or nonlinear ones.
    nonlinear : dict
        Component -> what its description stands for (a nonlinear core's linearization).
    delays : dict
        Connection label -> delay in base steps, as composed.
    """

    phases: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]
    states: list[str]
    inputs: list[str]
    outputs: list[str]
    h: float
    small_signal: list[str]
    delays: dict[str, int]
    origin: list[str]  # the component (or delay line) each state belongs to
    nonlinear: dict[str, str] = field(default_factory=dict)

    @property
    def period(self) -> int:
        """P, the period in base steps."""
        return len(self.phases)

    @property
    def dt(self) -> float:
        """The period P h in seconds."""
        return self.period * self.h

    def lifted(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, C, D) of the map over one period (:func:`fmu_kit.description.lift`)."""
        if self.period == 1:
            return self.phases[0]
        return lift([_ss(p, self.h) for p in self.phases])

    def monodromy(self) -> np.ndarray:
        """The state map over one period: A_(P-1) ... A_0."""
        a = np.eye(len(self.states))
        for p in self.phases:
            a = p[0] @ a
        return a

    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of the monodromy matrix."""
        m = self.monodromy()
        return np.linalg.eigvals(m).astype(complex) if m.size else np.zeros(0, dtype=complex)

    def spectral_radius(self) -> float:
        mu = self.eigenvalues()
        return float(np.abs(mu).max()) if mu.size else 0.0


def _ss(p: tuple, h: float) -> StateSpace:
    a, b, c, d = p
    return StateSpace(a, b, c, d, h, [], [], [], [], False)


def _delay_steps(s: sc.Scenario) -> dict[str, int]:
    return {c.label: sc.multiple_of(c.delay, s.step) for c in s.connections}


def compose(s: sc.Scenario, parts: dict[str, Part], delays: dict[str, int] | None = None,
            gains: dict[str, float] | None = None, cut: str | None = None) -> Composed:
    """The closed loop of scenario ``s`` from its components' linearizations.

    Parameters
    ----------
    s : Scenario
    parts : dict
        :func:`make_parts` of ``s``.
    delays : dict, optional
        Connection label -> delay in base steps, replacing the scenario's (the others kept).
    gains : dict, optional
        Connection label -> a gain the connection multiplies its value by (default 1).
    cut : str, optional
        A connection label: the loop is broken there; its destination side (delay included)
        takes a new input ``break:<label>`` instead of the source's value.

    Returns
    -------
    Composed

    Raises
    ------
    MdofError
        An algebraic loop (a cycle of zero-delay connections through feedthrough).
    """
    h = s.step
    n_delay = _delay_steps(s)
    n_delay.update(delays or {})
    gains = gains or {}
    period = math.lcm(*(p.period_base_steps for p in parts.values()))
    names = list(parts)
    # state layout: component states, held outputs (m > 1), delay cells
    xo, ho, states, origin = {}, {}, [], []
    for n in names:
        xo[n] = len(states)
        states += [f"{n}.{x}" for x in parts[n].states]
        origin += [n] * len(parts[n].states)
    for n in names:
        if parts[n].multiple > 1:
            ho[n] = len(states)
            states += [f"{n}.held[{y}]" for y in parts[n].outputs]
            origin += [f"hold {n}"] * len(parts[n].outputs)
    feeds = {(c.dst, c.dst_var): c for c in s.connections}
    ro = {}
    for c in s.connections:
        k = n_delay[c.label]
        if k > 0:
            ro[c.label] = len(states)
            states += [f"delay[{c.label}][k-{j}]" for j in range(1, k + 1)]
            origin += [f"delay {c.label}"] * k
    # exogenous inputs, the break input
    eo, inputs = {}, []
    for n in names:
        eo[n] = len(inputs)
        inputs += [f"{n}.{e}" for e in parts[n].exogenous]
    if cut is not None:
        if cut not in n_delay:
            raise MdofError(f"{s.name}: no connection {cut!r} to break the loop at")
        i_cut = len(inputs)
        inputs.append(f"break:{cut}")
    yo, outputs = {}, []
    for n in names:
        yo[n] = len(outputs)
        outputs += [f"{n}.{y}" for y in parts[n].outputs]
    nz, nw, ny = len(states), len(inputs), len(outputs)
    src_row = {c.label: yo[c.src] + parts[c.src].outputs.index(c.src_var) for c in s.connections}
    for c in s.connections:
        if c.dst_var not in parts[c.dst].inputs:
            raise MdofError(f"{s.name}: connection {c.label}: {c.dst} has no input {c.dst_var!r}")

    # input rows of every component: u = Uy Y + Uz z + Uw w
    umaps = {}
    for n in names:
        nu = len(parts[n].inputs)
        uy, uz, uw = np.zeros((nu, ny)), np.zeros((nu, nz)), np.zeros((nu, nw))
        for i, var in enumerate(parts[n].inputs):
            c = feeds.get((n, var))
            if c is None:
                continue  # unconnected: its start value, a constant (zero in deviation form)
            g = float(gains.get(c.label, 1.0))
            k = n_delay[c.label]
            if k > 0:
                uz[i, ro[c.label] + k - 1] = g
            elif c.label == cut:
                uw[i, i_cut] = g
            else:
                uy[i, src_row[c.label]] = g
        umaps[n] = (uy, uz, uw)

    phases = []
    for phi in range(period):
        cz, dw, mm = np.zeros((ny, nz)), np.zeros((ny, nw)), np.zeros((ny, ny))
        due = {n: phi % parts[n].multiple == 0 for n in names}
        for n in names:
            p = parts[n]
            rows = slice(yo[n], yo[n] + len(p.outputs))
            if not due[n]:
                cz[rows, ho[n]:ho[n] + len(p.outputs)] = np.eye(len(p.outputs))
                continue
            pc = p.pieces[(phi // p.multiple) % len(p.pieces)]
            nu, nx = len(p.inputs), len(p.states)
            uy, uz, uw = umaps[n]
            du, de = pc.D[:, :nu], pc.D[:, nu:]
            cz[rows, xo[n]:xo[n] + nx] += pc.C
            mm[rows] += du @ uy
            cz[rows] += du @ uz
            dw[rows] += du @ uw
            dw[rows, eo[n]:eo[n] + len(p.exogenous)] += de
        power = mm.copy()
        for _ in range(ny + 1):
            if not power.any():
                break
            power = power @ mm
        else:
            raise MdofError(f"{s.name}: algebraic loop with no delay through direct "
                            "feedthrough; put a delay on one of its connections")
        solve = np.linalg.inv(np.eye(ny) - mm)
        yz, yw = solve @ cz, solve @ dw
        a, b = np.zeros((nz, nz)), np.zeros((nz, nw))
        for n in names:
            p = parts[n]
            nx, nu = len(p.states), len(p.inputs)
            xs = slice(xo[n], xo[n] + nx)
            if not due[n]:
                a[xs, xs] = np.eye(nx)
                if n in ho:
                    hs = slice(ho[n], ho[n] + len(p.outputs))
                    a[hs, hs] = np.eye(len(p.outputs))
                continue
            pc = p.pieces[(phi // p.multiple) % len(p.pieces)]
            uy, uz, uw = umaps[n]
            bu, be = pc.B[:, :nu], pc.B[:, nu:]
            a[xs, xs] += pc.A
            a[xs] += bu @ (uy @ yz + uz)
            b[xs] += bu @ (uy @ yw + uw)
            b[xs, eo[n]:eo[n] + len(p.exogenous)] += be
            if n in ho:
                hs = slice(ho[n], ho[n] + len(p.outputs))
                a[hs] = yz[yo[n]:yo[n] + len(p.outputs)]
                b[hs] = yw[yo[n]:yo[n] + len(p.outputs)]
        for c in s.connections:
            k = n_delay[c.label]
            if k == 0:
                continue
            r0 = ro[c.label]
            if c.label == cut:
                b[r0, i_cut] = 1.0
            else:
                a[r0] = yz[src_row[c.label]]
                b[r0] = yw[src_row[c.label]]
            for j in range(1, k):
                a[r0 + j, r0 + j - 1] = 1.0
        phases.append((a, b, yz, yw))
    small = [n for n, p in parts.items() if p.small_signal]
    nonlinear = {n: p.desc.nonlinear for n, p in parts.items() if p.desc.nonlinear}
    return Composed(phases, states, inputs, outputs, h, small,
                    {c.label: n_delay[c.label] for c in s.connections}, origin, nonlinear)
