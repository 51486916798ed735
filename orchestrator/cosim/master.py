"""The co-simulation master: loads the FMUs, initializes them and executes a schedule.

How components are coupled (order, delays, step multiples) is decided by
:mod:`orchestrator.cosim.schedule`; here the plan is bound to FMU instances
(:mod:`orchestrator.host`) and stepped from start to stop. Semantics: ``docs/master.md``.
"""

from __future__ import annotations

import ctypes
import logging
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from orchestrator.cosim import interrupt
from orchestrator.cosim import scenario as sc
from orchestrator.cosim.realtime import Pacer
from orchestrator.cosim.recorder import Columns, MemorySink, Recorder, check_fits
from orchestrator.cosim.resolve import resolve_fmu
from orchestrator.cosim.results import Result
from orchestrator.cosim.schedule import Schedule, Transfer, make_schedule
from orchestrator.errors import MdofError
from orchestrator.host.archive import file_sha256, load
from orchestrator.host.base import DTYPE, STATUS, Instance
from orchestrator.host.fmi2 import Instance2
from orchestrator.host.fmi3 import Instance3

log = logging.getLogger("mdof")


@dataclass
class _Action:
    """A schedule transfer bound to an instance: FMI value references and a ctypes buffer."""

    kind: str  # "get" or "set"
    inst: Instance
    multiple: int
    vrs: Any
    buf: Any
    view: np.ndarray
    idx: np.ndarray  # get: slots in the value vector; set: sources
    n: int
    store: str = "float"  # the value store ``idx`` indexes (schedule.Transfer.store)


@dataclass
class Plan:
    """Everything the stepping loop needs, computed before the run."""

    instances: dict[str, Instance]
    schedule: Schedule
    actions: list[_Action]


def new_instance(comp: sc.Component, base: Path | None) -> Instance:
    """An FMI 2 or FMI 3 instance of a scenario component: co-simulation, or model exchange
    integrated by the master (:mod:`orchestrator.host.me`) when the FMU offers only that or
    the component says ``interface = "me"``."""
    archive = load(resolve_fmu(comp.fmu, base))
    md = archive.md
    if comp.interface == "me" or md.coSimulation is None:
        from orchestrator.host import me

        me.interface(md, comp.interface, f"components.{comp.name}")
        inst = me.new_me_instance(comp.name, archive)
        _configure(inst, comp)
        return inst
    if set(comp.solver()) - {"interface"}:
        log.warning("components.%s: rtol, atol and max_step tune a model exchange component; "
                    "%s runs as co-simulation, so they are ignored", comp.name,
                    archive.path.name)
    cls = Instance3 if md.fmiVersion == "3.0" else Instance2
    return cls(comp.name, archive)


def _configure(inst: Instance, comp: sc.Component) -> None:
    """A model exchange instance takes the component's solver settings."""
    if inst.INTERFACE == "modelExchange":
        inst.configure(comp.rtol, comp.atol, comp.max_step)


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
    """Reuse the FMU instances of ``plan`` for ``s``: reset each, then plan as build_plan.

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
        for name, inst in insts.items():
            comp = s.components[name]
            if (inst.INTERFACE == "modelExchange") != (comp.interface == "me" or getattr(
                    inst.md, "coSimulation", None) is None):
                raise MdofError(f"{s.name}: cannot reuse the instance of {name}: its "
                                "interface (co-simulation or model exchange) changed")
            inst.reset()
            _configure(inst, comp)
        return _plan(s, insts)
    except BaseException:
        for i in insts.values():
            i.free()
        raise


def _bind(transfers: tuple[Transfer, ...], insts: dict[str, Instance],
          scales: dict[str, tuple[float, float]] | None = None) -> list[_Action]:
    """The transfers bound to the instances; a set into inputs whose connection converts
    units (``scales``) converts on the way."""
    actions = []
    for tr in transfers:
        inst = insts[tr.comp]
        n = len(tr.names)
        if inst.vars[tr.names[0]].type in ("Real", "Float64"):  # the value vector's type
            vrs = (ctypes.c_uint * n)(*[inst.vars[v].vr for v in tr.names])
            buf = (ctypes.c_double * n)()
            view = np.ctypeslib.as_array(buf)
            a = _Action(tr.kind, inst, tr.multiple, vrs, buf, view, np.array(tr.slots), n)
        else:
            call, _, vrs, n, buf, view = inst.typed_io(tr.kind, list(tr.names), tr.to_store)
            a = _Action(tr.kind, inst, tr.multiple, vrs, buf, view, np.array(tr.slots), n,
                        tr.to_store)
            a.call = call
        if tr.kind == "set" and tr.store != tr.to_store:  # a lossless converting connection
            a = _converting(a, tr.store)
        ab = [(scales or {}).get(f"{tr.comp}.{v}", (1.0, 0.0)) for v in tr.names]
        if tr.kind == "set" and tr.to_store == "float" and any(x != (1.0, 0.0) for x in ab):
            a = _scaled(a, np.array([x[0] for x in ab]), np.array([x[1] for x in ab]))
        actions.append(a)
    return actions


def _scaled(a: _Action, gain: np.ndarray, offset: np.ndarray) -> _Action:
    """A set whose inputs take their sources in another unit: input = gain src + offset."""
    src = np.empty(a.n, dtype=a.view.dtype)
    dst = a.view
    call = getattr(a, "call", None) or a.inst.set_real

    def convert(c, vrs, n, buf):
        np.multiply(src, gain, out=dst)
        np.add(dst, offset, out=dst)
        return call(c, vrs, n, buf)

    convert.fmi_name = getattr(call, "fmi_name", None) or a.inst.CALLS["set"]
    b = _Action(a.kind, a.inst, a.multiple, a.vrs, a.buf, src, a.idx, a.n, a.store)
    b.call = convert
    return b


def _converting(a: _Action, store: str) -> _Action:
    """A set whose sources are in another store: take them there, convert into the buffer."""
    src = np.empty(a.n, dtype=DTYPE[store])
    dst = a.view
    call = getattr(a, "call", None) or a.inst.set_real

    def convert(c, vrs, n, buf):
        dst[:] = src
        return call(c, vrs, n, buf)

    convert.fmi_name = getattr(call, "fmi_name", None) or a.inst.CALLS["set"]

    b = _Action(a.kind, a.inst, a.multiple, a.vrs, a.buf, src, a.idx, a.n, store)
    b.call = convert
    return b


def _plan(s: sc.Scenario, insts: dict[str, Instance]) -> Plan:
    for name, comp in s.components.items():
        inst = insts[name]
        where = f"{s.name}: components.{name}.parameters"
        for pname, value in comp.parameters.items():
            v = inst.var(pname, where)
            if v.type == "String":
                f = sc.file_parameter(value, s.base_dir)
                value = str(f) if f is not None else value
            inst.set_parameter(pname, value, where)
    schedule = make_schedule(s, {n: i.vars for n, i in insts.items()})
    actions = _bind(schedule.transfers, insts, schedule.scales)
    for note in schedule.notes:
        log.warning("%s: %s", s.name, note)
    for inst in insts.values():
        inst.enter_initialization(s.start)
    initialize(schedule, _bind(schedule.init_transfers, insts, schedule.scales))
    for inst in insts.values():
        inst.exit_initialization()
    interrupt.test_hook("init")
    return Plan(insts, schedule, actions)


def _stores(sch: Schedule, vals: np.ndarray) -> dict[str, np.ndarray]:
    """The value stores of one run: ``vals`` for floats, one array per other store type."""
    stores = {"float": vals}
    for st, size in (sch.typed_sizes or {}).items():
        stores[st] = np.zeros(size, dtype=DTYPE[st]) if st != "object" else np.full(size, None)
    return stores


def initialize(sch: Schedule, actions: list[_Action]) -> None:
    """The exchange in initialization mode (:func:`~orchestrator.cosim.schedule.init_order`):
    each action once, on value stores of their own, delayed inputs from their prehistory.
    A call returning discard, error or fatal is an error naming the call."""
    vals = np.zeros(sch.n_out + len(sch.delayed_src))
    vals[sch.n_out:] = sch.delayed_init
    stores = _stores(sch, vals)
    for a in actions:
        fn = getattr(a, "call", None) or (a.inst.get_real if a.kind == "get" else a.inst.set_real)
        what = getattr(fn, "fmi_name", None) or a.inst.CALLS[a.kind]
        store = stores[a.store]
        if a.kind == "set":
            store.take(a.idx, out=a.view)
        st = fn(a.inst.c, a.vrs, a.n, a.buf)
        if st:
            a.inst.note(st, what)
            if st > 1:
                msg = a.inst.last_message()
                raise MdofError(f"{a.inst.name} ({a.inst.path.name}): {what} of "
                                f"{', '.join(_names(a))} in initialization mode returned status "
                                f"{STATUS[st] if st < 6 else st}" + (f": {msg}" if msg else ""))
        if a.kind == "get":
            store[a.idx] = a.view


def _names(a: _Action) -> list[str]:
    by_vr = {v.vr: n for n, v in a.inst.vars.items()}
    vrs = a.vrs if isinstance(a.vrs, list) else list(a.vrs)
    return [by_vr.get(int(vr), str(vr)) for vr in vrs]


def execute(s: sc.Scenario, plan: Plan, progress: bool | None = None,
            sink: Any = None, realtime: float | None = None) -> Result:
    """Step the plan from start to stop; a failure, divergence or interrupt keeps what was
    computed. Rows go to ``sink`` (default: in memory; :mod:`orchestrator.cosim.recorder`).

    ``realtime``: pace the loop at that many simulated seconds per wall second
    (:mod:`orchestrator.cosim.realtime`); None: as fast as possible."""
    h, t0 = s.step, s.start
    n_steps = sc.multiple_of(s.stop - s.start, h) or int(np.ceil((s.stop - s.start) / h))
    rec_every = sc.multiple_of(s.output_interval or h, h)
    sch = plan.schedule
    nd = len(sch.delayed_src)
    ring_len = int(sch.delayed_n.max()) + 1 if nd else 1
    check_fits(8 * nd * ring_len, f"the delay lines ({nd} delayed connections x {ring_len} "
               "steps of the longest delay x 8 bytes)", "shorten the delay or lengthen the step")
    sink = MemorySink() if sink is None else sink
    cols = Columns(list(sch.record_names), [(n, typ, st) for n, typ, st, _ in sch.typed_records],
                   list(sch.columns))
    rec = Recorder(cols, t0, h, rec_every, n_steps // rec_every + 1, sink)
    chunk, n_chunk = rec.chunk, len(rec.chunk)
    vals = np.zeros(sch.n_out + nd)
    ring = np.tile(sch.delayed_init[:, None], (1, ring_len)) if nd else np.zeros((0, 1))
    rows = np.arange(nd)
    delayed_n, delayed_src = sch.delayed_n, sch.delayed_src
    bounds = sch.bounds
    rec_idx = sch.record_idx
    n_out = sch.n_out
    rec_all = np.array_equal(rec_idx, np.arange(n_out))  # record = value vector: slice copy
    absbuf = np.empty(n_out)
    min_bound = float(bounds.min()) if n_out else np.inf
    d0 = int(delayed_n[0]) if nd else 0
    s0 = int(delayed_src[0]) if nd else 0
    okbuf = np.empty(n_out, dtype=bool)
    guard = n_out > 0  # the guard checks floating-point outputs only
    stores = _stores(sch, vals)
    # recorded typed values: per store, its take and the slots, into that store's chunk
    tslots: dict[str, list[int]] = {}
    for _, _, st, slot in sch.typed_records:
        tslots.setdefault(st, []).append(slot)
    trec = [(stores[st].take, np.array(sl), rec.tchunk[st]) for st, sl in tslots.items()]
    # per action: (is_get, multiple, fmi function, component, vrs, n, buffer, view, slots,
    # instance, FMI function name, store, store.take)
    acts = []
    for a in plan.actions:
        slots = a.idx
        if a.kind == "get" and np.array_equal(slots, np.arange(slots[0], slots[0] + a.n)):
            slots = slice(int(slots[0]), int(slots[0]) + a.n)
        fn = getattr(a, "call", None) or (a.inst.get_real if a.kind == "get" else a.inst.set_real)
        what = getattr(fn, "fmi_name", None) or a.inst.CALLS[a.kind]
        store = stores[a.store]
        acts.append((a.kind == "get", a.multiple, fn, a.inst.c, a.vrs, a.n, a.buf, a.view,
                     slots, a.inst, what, store, store.take))
    steppers = [(plan.instances[name].do_step, plan.instances[name].c, m, plan.instances[name])
                for name, m in sch.steps]
    error = terminated = None
    status = "finished"
    signalled = interrupt.flag()  # a list, non-empty once SIGINT/SIGTERM asked us to stop
    hook_k = n_steps // 2 if interrupt.hooked("step") else -1
    wall0 = time.perf_counter()
    pacer = Pacer(h, realtime, n_steps + 1) if realtime is not None else None
    bar = _Progress(n_steps, progress, pacer)
    k = 0
    ci = 0  # rows in the chunk
    vtake = vals.take  # the bound method: np.take's Python wrapper costs a microsecond a call
    try:
        for k in range(n_steps + 1):
            if pacer is not None:
                pacer.wait(k)
            if nd == 1:  # the common case: one delayed connection, plain indexing
                vals[n_out] = ring[0, (k - d0) % ring_len]
            elif nd:
                vals[n_out:] = ring[rows, (k - delayed_n) % ring_len]
            for is_get, m, fn, c, vrs, n, buf, view, slots, inst, what, store, take in acts:
                if m != 1 and k % m:
                    continue
                if is_get:
                    st = fn(c, vrs, n, buf)
                    if st:
                        _status(inst, what, st, t0 + k * h)
                    store[slots] = view
                else:
                    take(slots, out=view)
                    st = fn(c, vrs, n, buf)
                    if st:
                        _status(inst, what, st, t0 + k * h)
            out = vals[:n_out]
            if rec_all:
                chunk[ci] = out
            else:
                vtake(rec_idx, out=chunk[ci])
            for ttake, tidx, tchunk in trec:
                ttake(tidx, out=tchunk[ci])
            ci += 1
            np.abs(out, out=absbuf)
            # fast path: everything within the smallest bound (a NaN fails it too)
            if guard and not absbuf.max() <= min_bound and not np.less_equal(
                    absbuf, bounds, out=okbuf).all():
                error = _divergence(sch, out, bounds, okbuf, t0 + k * h)
                status = "diverged"
                break
            if ci == n_chunk:
                rec.flush(ci)
                ci = 0
            if nd == 1:
                ring[0, k % ring_len] = vals[s0]
            elif nd:
                ring[:, k % ring_len] = vals[delayed_src]
            if k == n_steps:
                break
            if signalled:
                status = "interrupted"
                error = (f"interrupted by {interrupt.signal_name(signalled[0])} at "
                         f"t = {t0 + k * h:.6g} s")
                break
            t = t0 + k * h
            for do_step, c, m, inst in steppers:
                if m == 1 or k % m == 0:
                    st = do_step(c, t, m * h)
                    if st:
                        _status(inst, inst.CALLS["step"], st, t)
            if not k & 255:
                bar.update(k)
                if k >= hook_k >= 0:
                    interrupt.test_hook("step")
                    hook_k = -1
    except _StepError as exc:
        reached = exc.terminated_at()
        if getattr(exc.inst, "divergence", None):  # an ME component's derivative guard
            error = exc.inst.divergence
            status = "diverged"
        elif reached is None:
            error = str(exc)
            status = "error"
        else:
            terminated = (f"terminated by {exc.inst.name} at t = {reached:.6g} s"
                          + (f": {exc.log}" if exc.log else ""))
    finally:
        if pacer is not None:
            pacer.finish()
        bar.close()
        rec.flush(ci, last=status in ("diverged", "interrupted"))
    wall = time.perf_counter() - wall0
    times, data, typed = sink.close()
    return Result(s, times, data, sch.record_names, steps=k, wall_time_s=wall,
                  diverged=status == "diverged", error=error if status == "error" else None,
                  message=error or terminated, terminated=terminated,
                  interrupted=status == "interrupted",
                  warnings={n: {"returned": i.warnings, "logged": i.logged_warnings}
                            for n, i in plan.instances.items()
                            if i.warnings or i.logged_warnings},
                  fmus={n: {"path": str(i.path), "guid": i.md.guid, "sha256": i.sha256}
                        for n, i in plan.instances.items()},
                  typed=typed, types=cols.types, columns=list(cols.order),
                  stats=rec.stats(), rows=rec.rows,
                  t_last=t0 + (rec.k0 - 1) * h if rec.k0 else None,
                  notes=list(sch.notes),
                  realtime=pacer.summary() if pacer is not None else None,
                  model_exchange={n: i.solver_summary() for n, i in plan.instances.items()
                                  if i.INTERFACE == "modelExchange"})


def _status(inst: Instance, what: str, status: int, t: float) -> None:
    """A call at ``t`` returned ``status`` != ok: a warning is counted, anything worse raised."""
    inst.note(status, what)
    if status > 1:
        raise _StepError(inst, what, status, t)


def _divergence(sch: Schedule, out: np.ndarray, bounds: np.ndarray, okbuf: np.ndarray,
                t: float) -> str:
    """The message of the divergence guard: the first output out of bounds."""
    np.less_equal(np.abs(out), bounds, out=okbuf)
    bad = int(np.flatnonzero(~okbuf)[0])
    comp, _, var = sch.out_names[bad].partition(".")
    if not np.isfinite(out[bad]):
        what = "a NaN" if np.isnan(out[bad]) else ("an inf" if out[bad] > 0 else "a -inf")
        return f"{what} from component {comp}'s output {var} at t = {t:.6g} s"
    return (f"{sch.out_names[bad]} = {out[bad]:.6g} exceeds the bound {bounds[bad]:g} "
            f"at t = {t:.6g} s")


class _StepError(Exception):
    """An FMI call of the stepping loop returned discard, error or fatal."""

    def __init__(self, inst: Instance, what: str, status: int, t: float) -> None:
        self.inst, self.what, self.status, self.t = inst, what, status, t
        self.log = inst.last_message()
        super().__init__(f"{inst.name} ({inst.path.name}): {what} at t = {t:.6g} s returned "
                         f"status {STATUS[status] if status < 6 else status}"
                         + (f": {self.log}" if self.log else ""))

    def terminated_at(self) -> float | None:
        """A discarded step that was the FMU's request to end the run: the time it reached."""
        if self.status != 2 or self.what != self.inst.CALLS["step"]:
            return None
        return self.inst.terminated_at(self.t)


class _Progress:
    """A one-line progress bar on a terminal, shown once a run has taken 2 s."""

    def __init__(self, total: int, enabled: bool | None, pacer: Pacer | None = None) -> None:
        self.pacer = pacer  # paced: shows the live lateness too
        self.total = max(total, 1)
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self.t0 = time.perf_counter()
        self.last = 0.0
        self.shown = False

    def update(self, k: int) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self.t0 < (0.5 if self.pacer else 2.0) or now - self.last < 0.2:
            return
        self.last, self.shown = now, True
        frac = k / self.total
        eta = (now - self.t0) * (1 - frac) / max(frac, 1e-9)
        bar = "#" * int(30 * frac)
        late = (f"  late {1e3 * self.pacer.current():7.3f} ms"
                if self.pacer is not None else "")
        sys.stderr.write(f"\r[{bar:<30}] {100 * frac:5.1f} %  eta {eta:5.1f} s{late}")
        sys.stderr.flush()

    def close(self) -> None:
        if self.shown:
            sys.stderr.write("\r" + " " * 80 + "\r")
            sys.stderr.flush()


def run(scenario: str | Path | dict | sc.Scenario, overrides: list[str] | None = None,
        progress: bool | None = False, sink: Any = None,
        realtime: float | None = None) -> Result:
    """Run a scenario; returns a :class:`~orchestrator.cosim.results.Result`.

    Parameters
    ----------
    scenario : str, Path, dict or Scenario
        A shipped scenario name, a TOML path, raw scenario data, or a resolved Scenario.
    overrides : list of str
        ``KEY=VALUE`` assignments as for ``mdof run --set`` (docs/scenarios.md).
    progress : bool or None
        Show a progress bar (None: on a terminal).
    realtime : float or None
        Pace the run at this many simulated seconds per wall second (None: unpaced).
    sink : optional
        Where the rows go (default: in memory); ``mdof run`` streams them to results.csv
        (:class:`orchestrator.cosim.output.CsvSink`).
    """
    s = scenario if isinstance(scenario, sc.Scenario) else sc.load(scenario, overrides)
    plan = build_plan(s)
    try:
        return execute(s, plan, progress, sink, realtime)
    finally:
        for inst in plan.instances.values():
            inst.free()
