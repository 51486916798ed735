"""The co-simulation master: exact connection delays, multi-rate, feedthrough ordering.

Semantics (``docs/master.md``): fixed communication step h; communication points
t_k = start + k h. At each t_k the master

1. gives every delayed connection its source's value at t_k - delay (a ring buffer);
2. evaluates the zero-delay data flow in topological order of variables: outputs that depend
   on no input are read first, then each input is set as soon as its source is known and each
   feedthrough output is read once all inputs it depends on are set (Gauss-Seidel along
   feedthrough chains; components without feedthrough in a loop are effectively Jacobi);
3. records, checks the divergence guard, and pushes the delay buffers;
4. steps every component due at k (k divisible by its step multiple m) from t_k by m h,
   with its inputs held (zero-order hold).

So an input at t_k holds its source's output at t_k - delay exactly; a delay of n h is n
steps, whatever the stepping order.
"""

from __future__ import annotations

import atexit
import ctypes
import hashlib
import re
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from fmpy import extract
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

import controller_fmu  # noqa: F401  (in-process FMUs run the installed cores, see docs)
import structure_fmu  # noqa: F401

from . import scenario as sc
from .errors import MdofError
from .fmu_files import model_description, resolve_fmu, scrub_sys_path
from .results import Result

STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]
_EXTRACTED: dict[str, tuple[str, Any]] = {}  # sha256 -> (unzip dir, model description)
_TMP = tempfile.mkdtemp(prefix="mdof_fmus_")
atexit.register(shutil.rmtree, _TMP, True)


_DIGESTS: dict[tuple, str] = {}  # (path, inode, mtime, size) -> sha256


def file_sha256(path: Path) -> str:
    """sha256 of a file, read again only when the file changed (inode, mtime, size)."""
    st = path.stat()
    key = (str(path), st.st_ino, st.st_mtime_ns, st.st_size)
    if key not in _DIGESTS:
        _DIGESTS[key] = hashlib.sha256(path.read_bytes()).hexdigest()
    return _DIGESTS[key]


def _load(path: Path) -> tuple[str, Any, str]:
    """Extract an FMU once per process (by content hash); returns (dir, md, sha256)."""
    digest = file_sha256(path)
    if digest not in _EXTRACTED:
        data = path.read_bytes()
        digest = hashlib.sha256(data).hexdigest()  # of the bytes extracted, should the file
        # have been replaced meanwhile; they are extracted from a private copy for the same reason
        snap = Path(tempfile.mkdtemp(dir=_TMP)) / path.name
        snap.write_bytes(data)
        try:
            md = model_description(snap)
        except MdofError as exc:
            raise MdofError(str(exc).replace(str(snap), str(path))) from None
        if md.coSimulation is None:
            raise MdofError(f"{path}: not a co-simulation FMU")
        if md.fmiVersion not in ("2.0", "3.0"):
            raise MdofError(f"{path}: FMI {md.fmiVersion} is not supported by this master "
                            "(FMI 2.0 and 3.0 only)")
        d = extract(str(snap), unzipdir=tempfile.mkdtemp(dir=_TMP))
        _EXTRACTED[digest] = (d, md)
    d, md = _EXTRACTED[digest]
    return d, md, digest


@dataclass
class Var:
    """One variable of one instance."""

    comp: str
    name: str
    vr: int
    type: str
    causality: str
    start: Any
    depends: list[str] | None  # inputs an output depends on; None: undeclared (all)


class Instance:
    """One FMU instance, called through fmpy's ctypes function pointers."""

    def __init__(self, comp: sc.Component, path: Path, base: Path | None) -> None:
        self.name = comp.name
        self.path = resolve_fmu(comp.fmu, base) if path is None else path
        self.dir, self.md, self.sha256 = _load(self.path)
        md = self.md
        deps: dict[str, list[str] | None] = {}
        for u in md.outputs:
            deps[u.variable.name] = (None if u.dependencies is None
                                     else [d.name for d in u.dependencies])
        self.vars = {v.name: Var(comp.name, v.name, v.valueReference, v.type, v.causality,
                                 v.start, deps.get(v.name)) for v in md.modelVariables}
        self.messages: list[str] = []
        self.failed = False
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.dir,
                             modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName=comp.name)
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(_calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(_free)
        # No fmpy logger proxy: it keeps one global target, so with several instances the
        # messages of one would reach another's log. pythonfmu passes plain messages.
        self.call("instantiate", lambda: self.fmu.instantiate(callbacks=self._callbacks, loggingOn=True))
        scrub_sys_path()  # pythonfmu prepends the resources folder per instance
        f = self.fmu._functions
        self.c = self.fmu.component
        self.get_real, self.set_real, self.do_step = (
            f["fmi2GetReal"], f["fmi2SetReal"], f["fmi2DoStep"])

    def _log(self, env, instance, status, category, message) -> None:
        text = message.decode(errors="replace") if isinstance(message, bytes) else str(message)
        self.messages.append(f"[{STATUS[status] if 0 <= status < 6 else status}] {text}")

    def call(self, what: str, fn: Callable[[], Any]) -> Any:
        """Run an fmpy call; failures become MdofError naming the component and the FMU log."""
        try:
            return fn()
        except Exception as exc:
            self.failed = True
            raise MdofError(f"{self.name} ({self.path.name}): {what} failed: "
                            f"{self.last_message() or exc}") from None

    def last_message(self) -> str:
        """The FMU's most telling log line: its last error, else its last message."""
        msgs = ([m for m in self.messages if m.startswith("[error]")]
                or [m for m in self.messages if not m.startswith("[ok]")] or self.messages)
        return msgs[-1].replace("\n", " ").strip() if msgs else ""

    def var(self, name: str, where: str) -> Var:
        try:
            return self.vars[name]
        except KeyError:
            raise MdofError(f"{where}: {self.name} ({self.path.name}) has no variable "
                            f"{name!r}") from None

    def set_parameter(self, name: str, value: Any, where: str) -> None:
        v = self.var(name, where)
        if v.causality not in ("parameter", "input"):
            raise MdofError(f"{where}: {self.name}.{name} is a {v.causality}, not a parameter")
        setter = {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger,
                  "Boolean": self.fmu.setBoolean, "String": self.fmu.setString}[v.type]
        try:
            value = _coerce(value, v.type)
        except (TypeError, ValueError):
            raise MdofError(f"{where}: {self.name}.{name} is {v.type}, got {value!r}") from None
        self.call(f"setting {name}", lambda: setter([v.vr], [value]))

    def reset(self) -> None:
        """fmi2Reset: back to the state after fmi2Instantiate (parameters at their starts)."""
        self.messages.clear()
        self.call("reset", self.fmu.reset)
        scrub_sys_path()

    def free(self) -> None:
        if not self.failed:  # after a fatal error pythonfmu's instance is gone: leave it
            try:
                self.fmu.terminate()
            except Exception:
                pass
            try:
                self.fmu.freeInstance()
            except Exception:
                pass


_libc = ctypes.CDLL(None)
_libc.calloc.restype = ctypes.c_void_p
_libc.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
_libc.free.argtypes = [ctypes.c_void_p]


def _calloc(n, size):
    return _libc.calloc(n, size)


def _free(p):
    _libc.free(p)


def _coerce(value: Any, typ: str) -> Any:
    if typ == "Real":
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise TypeError
        return float(value)
    if typ == "Integer":
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise TypeError
        return value
    if typ == "Boolean":
        if not isinstance(value, bool):
            raise TypeError
        return value
    if isinstance(value, Path):
        return str(value)
    if not isinstance(value, str):
        raise TypeError
    return value


@dataclass
class _Action:
    kind: str  # "get" or "set"
    inst: Instance
    multiple: int
    vrs: Any = None
    buf: Any = None
    view: np.ndarray | None = None
    idx: np.ndarray | None = None  # get: slots in the value vector; set: sources
    n: int = 0


@dataclass
class Plan:
    """Everything the stepping loop needs, computed before the run."""

    instances: dict[str, Instance]
    actions: list[_Action]
    out_names: list[str]  # value vector slots, "comp.var"
    n_out: int
    delayed_src: np.ndarray  # value slot of each delayed connection's source
    delayed_n: np.ndarray  # its delay in steps
    delayed_init: np.ndarray  # pre-history (the destination input's start value)
    record_idx: np.ndarray
    record_names: list[str]
    bounds: np.ndarray
    guard_names: list[str] = field(default_factory=list)


def _file_params(value: Any, var: Var, base: Path | None) -> Any:
    """String parameters naming an existing file relative to the scenario become absolute."""
    if var.type == "String" and isinstance(value, str) and base is not None:
        p = Path(value)
        if not p.is_absolute() and (base / p).is_file():
            return str((base / p).resolve())
    return value


def new_instance(comp: sc.Component, base: Path | None) -> Instance:
    """An FMI 2 :class:`Instance`, or an FMI 3 one (``orchestrator.fmi3_instance``)."""
    path = resolve_fmu(comp.fmu, base)
    if _load(path)[1].fmiVersion == "3.0":
        from .fmi3_instance import Instance3

        return Instance3(comp, path, base)
    return Instance(comp, path, base)


def build_plan(s: sc.Scenario) -> Plan:
    """Load and initialize the FMUs and schedule the data flow; errors before the run."""
    insts: dict[str, Instance] = {}
    try:
        for name, comp in s.components.items():
            insts[name] = new_instance(comp, s.base_dir)
        return _plan(s, insts)
    except BaseException:
        for i in insts.values():
            i.free()
        raise


def fmu_set(s: sc.Scenario) -> tuple[tuple[str, str], ...]:
    """(component, FMU sha256) of every component of ``s``, in order: what a plan reuses."""
    return tuple((name, file_sha256(resolve_fmu(c.fmu, s.base_dir)))
                 for name, c in s.components.items())


def reset_plan(s: sc.Scenario, plan: Plan) -> Plan:
    """Reuse the FMU instances of ``plan`` for ``s``: fmi2Reset each, then plan as build_plan.

    ``s`` must name the same components, in the same order, with the same FMU files (by
    content) as the plan was built for (:func:`fmu_set`). Parameters, connections, delays,
    records and the experiment may all differ. On any error the instances are freed.
    """
    insts = plan.instances
    try:
        have = tuple((n, i.sha256) for n, i in insts.items())
        if fmu_set(s) != have:
            raise MdofError(f"{s.name}: cannot reuse the instances of another FMU set "
                            f"({', '.join(f'{n}={h[:8]}' for n, h in have)})")
        for inst in insts.values():
            inst.reset()
        return _plan(s, insts)
    except BaseException:
        for i in insts.values():
            i.free()
        raise


def _plan(s: sc.Scenario, insts: dict[str, Instance]) -> Plan:
    h = s.step
    for name, comp in s.components.items():
        inst = insts[name]
        for pname, value in comp.parameters.items():
            v = inst.var(pname, f"{s.name}: components.{name}.parameters")
            inst.set_parameter(pname, _file_params(value, v, s.base_dir),
                               f"{s.name}: components.{name}.parameters")
    # connections: causality and type checks
    feeds: dict[tuple[str, str], sc.Connection] = {}
    for c in s.connections:
        where = f"{s.name}: connection {c.label}"
        src = insts[c.src].var(c.src_var, where)
        dst = insts[c.dst].var(c.dst_var, where)
        if src.causality != "output":
            raise MdofError(f"{where}: {c.src}.{c.src_var} is a {src.causality}, not an output")
        if dst.causality != "input":
            raise MdofError(f"{where}: {c.dst}.{c.dst_var} is a {dst.causality}, not an input"
                            + (" (an output connected to an output)"
                               if dst.causality == "output" else ""))
        if src.type != dst.type:
            raise MdofError(f"{where}: type mismatch: {src.type} output to {dst.type} input")
        if src.type != "Real":
            raise MdofError(f"{where}: only Real connections are supported, got {src.type}")
        feeds[(c.dst, c.dst_var)] = c

    # value vector: every output we need (all outputs unless a record list narrows it)
    wanted: dict[str, list[str]] = {n: [] for n in insts}
    if s.record is None:
        for n, inst in insts.items():
            wanted[n] = [v.name for v in inst.vars.values() if v.causality == "output"
                         and v.type == "Real"]
    else:
        for r in s.record:
            comp, _, var = r.partition(".")
            if comp not in insts:
                raise MdofError(f"{s.name}: record: unknown component {comp!r} in {r!r}")
            v = insts[comp].var(var, f"{s.name}: record")
            if v.causality == "output":
                wanted[comp].append(var)
            elif (comp, var) not in feeds:
                raise MdofError(f"{s.name}: record: {r} is neither an output nor a connected "
                                "input")
    for c in s.connections:
        if c.src_var not in wanted[c.src]:
            wanted[c.src].append(c.src_var)
    slots: dict[str, int] = {}
    for n in insts:
        for var in wanted[n]:
            slots.setdefault(f"{n}.{var}", len(slots))
    n_out = len(slots)

    # delayed connections get slots after the outputs
    delayed = [c for c in s.connections if c.delay > 0]
    dslot = {(c.dst, c.dst_var): n_out + i for i, c in enumerate(delayed)}
    source_slot = {}
    for c in s.connections:
        key = (c.dst, c.dst_var)
        source_slot[key] = dslot[key] if c.delay > 0 else slots[f"{c.src}.{c.src_var}"]

    # dependency graph on variables: nodes ("out", comp, var) and ("in", comp, var)
    succ: dict[tuple, list[tuple]] = {}
    indeg: dict[tuple, int] = {}

    def node(k):
        succ.setdefault(k, [])
        indeg.setdefault(k, 0)

    def edge(a, b):
        node(a)
        node(b)
        succ[a].append(b)
        indeg[b] += 1

    for n, inst in insts.items():
        inputs = [(n, v) for (cn, v) in feeds if cn == n]
        for var in wanted[n]:
            o = ("out", n, var)
            node(o)
            dep = inst.vars[var].depends
            for (_, iv) in inputs:
                if dep is None or iv in dep:
                    edge(("in", n, iv), o)
        for (_, iv) in inputs:
            node(("in", n, iv))
    for c in s.connections:
        if c.delay == 0:
            edge(("out", c.src, c.src_var), ("in", c.dst, c.dst_var))

    # Kahn's algorithm over (kind, component) groups: a group whose remaining nodes are all
    # ready goes first (one call covers it); otherwise the largest ready part of a group.
    ready = [k for k, d in indeg.items() if d == 0]
    left: dict[tuple[str, str], int] = {}
    for k in indeg:
        left[k[:2]] = left.get(k[:2], 0) + 1
    comp_order = {n: i for i, n in enumerate(insts)}
    order: list[tuple[str, str, list[str]]] = []
    done = 0
    while ready:
        count: dict[tuple[str, str], int] = {}
        for k in ready:
            count[k[:2]] = count.get(k[:2], 0) + 1
        group = min(count, key=lambda g: (count[g] < left[g], -count[g] if count[g] < left[g]
                                          else 0, g[0] != "out", comp_order[g[1]]))
        batch = [k for k in ready if k[:2] == group]
        ready = [k for k in ready if k[:2] != group]
        left[group] -= len(batch)
        order.append((group[0], group[1], [k[2] for k in batch]))
        done += len(batch)
        for k in batch:
            for b in succ[k]:
                indeg[b] -= 1
                if indeg[b] == 0:
                    ready.append(b)
    if done < len(indeg):
        loop = [f"{k[1]}.{k[2]}" for k, d in indeg.items() if d > 0]
        raise MdofError(f"{s.name}: algebraic loop with no delay through direct feedthrough: "
                        f"{', '.join(sorted(loop))}; put a delay on one of its connections")

    actions: list[_Action] = []
    for kind, comp, names in order:
        inst = insts[comp]
        n = len(names)
        vrs = (ctypes.c_uint * n)(*[inst.vars[v].vr for v in names])
        buf = (ctypes.c_double * n)()
        view = np.ctypeslib.as_array(buf)
        if kind == "out":
            idx = np.array([slots[f"{comp}.{v}"] for v in names])
        else:
            idx = np.array([source_slot[(comp, v)] for v in names])
        actions.append(_Action("get" if kind == "out" else "set", inst,
                               s.components[comp].step_multiple, vrs, buf, view, idx, n))

    # records: outputs, or connected inputs (their source value)
    if s.record is None:
        rec_names = list(slots)
    else:
        rec_names = list(s.record)
    rec_idx = []
    for r in rec_names:
        comp, _, var = r.partition(".")
        rec_idx.append(slots[r] if r in slots else source_slot[(comp, var)])
    bounds = np.full(n_out, s.bound)
    for pattern, b in s.bounds.items():
        rx = re.compile(re.escape(pattern).replace(r"\*", ".*").replace(r"\?", ".") + "$")
        hit = [i for name, i in slots.items() if rx.match(name)]
        if not hit:
            raise MdofError(f"{s.name}: guard.bounds: {pattern!r} matches no recorded variable")
        bounds[hit] = b
    d_src = np.array([slots[f"{c.src}.{c.src_var}"] for c in delayed], dtype=int)
    d_n = np.array([sc.multiple_of(c.delay, h) for c in delayed], dtype=int)
    d_init = np.array([float(insts[c.dst].vars[c.dst_var].start or 0.0) for c in delayed])

    for inst in insts.values():
        inst.call("setupExperiment", lambda i=inst: i.fmu.setupExperiment(startTime=s.start))
        inst.call("enterInitializationMode", inst.fmu.enterInitializationMode)
        inst.call("exitInitializationMode", inst.fmu.exitInitializationMode)
    return Plan(insts, actions, list(slots), n_out, d_src, d_n, d_init,
                np.array(rec_idx, dtype=int), rec_names, bounds)


def execute(s: sc.Scenario, plan: Plan, progress: bool | None = None) -> Result:
    """Step the plan from start to stop; a failure or divergence keeps what was computed."""
    h, t0 = s.step, s.start
    n_steps = sc.multiple_of(s.stop - s.start, h) or int(np.ceil((s.stop - s.start) / h))
    rec_every = sc.multiple_of(s.output_interval or h, h)
    n_rec = n_steps // rec_every + 1
    data = np.empty((n_rec, len(plan.record_idx)))
    times = np.empty(n_rec)
    nd = len(plan.delayed_src)
    vals = np.zeros(plan.n_out + nd)
    ring_len = int(plan.delayed_n.max()) + 1 if nd else 1
    ring = np.tile(plan.delayed_init[:, None], (1, ring_len)) if nd else np.zeros((0, 1))
    rows = np.arange(nd)
    bounds = plan.bounds
    rec_idx = plan.record_idx
    n_out = plan.n_out
    rec_all = np.array_equal(rec_idx, np.arange(n_out))  # record = value vector: slice copy
    absbuf = np.empty(n_out)
    min_bound = float(bounds.min()) if n_out else np.inf
    d0 = int(plan.delayed_n[0]) if nd else 0
    s0 = int(plan.delayed_src[0]) if nd else 0
    okbuf = np.empty(n_out, dtype=bool)
    # per action: (is_get, multiple, fmi function, component, vrs, n, buffer, view, slots)
    acts = []
    for a in plan.actions:
        slots = a.idx
        if a.kind == "get" and np.array_equal(slots, np.arange(slots[0], slots[0] + a.n)):
            slots = slice(int(slots[0]), int(slots[0]) + a.n)
        fn = a.inst.get_real if a.kind == "get" else a.inst.set_real
        acts.append((a.kind == "get", a.multiple, fn, a.inst.c, a.vrs, a.n, a.buf, a.view,
                     slots, a.inst))
    steppers = [(inst.do_step, inst.c, s.components[name].step_multiple, inst)
                for name, inst in plan.instances.items()]
    error = None
    diverged = False
    j = 0
    wall0 = time.perf_counter()
    bar = _Progress(n_steps, progress)
    k = 0
    take = vals.take  # the bound method: np.take's Python wrapper costs a microsecond a call
    try:
        for k in range(n_steps + 1):
            if nd == 1:  # the common case: one delayed connection, plain indexing
                vals[n_out] = ring[0, (k - d0) % ring_len]
            elif nd:
                vals[n_out:] = ring[rows, (k - plan.delayed_n) % ring_len]
            for is_get, m, fn, c, vrs, n, buf, view, slots, inst in acts:
                if m != 1 and k % m:
                    continue
                if is_get:
                    st = fn(c, vrs, n, buf)
                    if st > 1:
                        raise _StepError(inst, "fmi2GetReal", st, t0 + k * h)
                    vals[slots] = view
                else:
                    take(slots, out=view)
                    st = fn(c, vrs, n, buf)
                    if st > 1:
                        raise _StepError(inst, "fmi2SetReal", st, t0 + k * h)
            out = vals[:n_out]
            np.abs(out, out=absbuf)
            # fast path: everything within the smallest bound (a NaN fails it too)
            if not absbuf.max() <= min_bound and not np.less_equal(absbuf, bounds,
                                                                   out=okbuf).all():
                bad = int(np.flatnonzero(~okbuf)[0])
                why = ("is not finite" if not np.isfinite(out[bad])
                       else f"exceeds the bound {bounds[bad]:g}")
                error = (f"diverged: {plan.out_names[bad]} = {out[bad]:.6g} {why} "
                         f"at t = {t0 + k * h:.6g} s")
                diverged = True
                times[j] = t0 + k * h
                data[j] = out if rec_all else vals[rec_idx]
                j += 1
                break
            if k % rec_every == 0:
                times[j] = t0 + k * h
                data[j] = out if rec_all else vals[rec_idx]
                j += 1
            if nd == 1:
                ring[0, k % ring_len] = vals[s0]
            elif nd:
                ring[:, k % ring_len] = vals[plan.delayed_src]
            if k == n_steps:
                break
            t = t0 + k * h
            for do_step, c, m, inst in steppers:
                if m == 1 or k % m == 0:
                    st = do_step(c, t, m * h, 1)
                    if st > 1:
                        raise _StepError(inst, "fmi2DoStep", st, t)
            if not k & 255:
                bar.update(k)
    except _StepError as exc:
        error = str(exc)
    finally:
        bar.close()
    wall = time.perf_counter() - wall0
    return Result(s, times[:j], data[:j], plan.record_names, steps=k, wall_time_s=wall,
                  diverged=diverged, error=None if diverged else error,
                  message=error, fmus={n: {"path": str(i.path), "guid": i.md.guid,
                                           "sha256": i.sha256}
                                       for n, i in plan.instances.items()})


class _StepError(Exception):
    def __init__(self, inst: Instance, what: str, status: int, t: float) -> None:
        if status >= 3:
            inst.failed = status == 4
        log = inst.last_message()
        super().__init__(f"{inst.name} ({inst.path.name}): {what} at t = {t:.6g} s returned "
                         f"status {STATUS[status] if status < 6 else status}"
                         + (f": {log}" if log else ""))


class _Progress:
    """A one-line progress bar on a terminal, shown once a run has taken 2 s."""

    def __init__(self, total: int, enabled: bool | None) -> None:
        self.total = max(total, 1)
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self.t0 = time.perf_counter()
        self.last = 0.0
        self.shown = False

    def update(self, k: int) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self.t0 < 2.0 or now - self.last < 0.2:
            return
        self.last, self.shown = now, True
        frac = k / self.total
        eta = (now - self.t0) * (1 - frac) / max(frac, 1e-9)
        bar = "#" * int(30 * frac)
        sys.stderr.write(f"\r[{bar:<30}] {100 * frac:5.1f} %  eta {eta:5.1f} s")
        sys.stderr.flush()

    def close(self) -> None:
        if self.shown:
            sys.stderr.write("\r" + " " * 60 + "\r")
            sys.stderr.flush()


def run(scenario: str | Path | dict | sc.Scenario, overrides: list[str] | None = None,
        progress: bool | None = False) -> Result:
    """Run a scenario; returns a :class:`~orchestrator.results.Result`.

    Parameters
    ----------
    scenario : str, Path, dict or Scenario
        A shipped scenario name, a TOML path, raw scenario data, or a resolved Scenario.
    overrides : list of str
        ``KEY=VALUE`` assignments as for ``mdof run --set`` (docs/scenarios.md).
    progress : bool or None
        Show a progress bar (None: on a terminal).
    """
    s = scenario if isinstance(scenario, sc.Scenario) else sc.load(scenario, overrides)
    plan = build_plan(s)
    try:
        return execute(s, plan, progress)
    finally:
        for inst in plan.instances.values():
            inst.free()
