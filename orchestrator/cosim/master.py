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
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from orchestrator import environment
from orchestrator.cosim import interrupt
from orchestrator.cosim import scenario as sc
from orchestrator.cosim.engine import (
    R_ABORTED,
    R_CHUNK,
    R_DIVERGED,
    R_DONE,
    R_HOOK,
    R_INTERRUPTED,
    R_STATUS,
    Engine,
    library,
    unsupported,
)
from orchestrator.cosim.realtime import Pacer, check_factor
from orchestrator.cosim.recorder import Columns, MemorySink, Recorder, check_fits
from orchestrator.cosim.resolve import resolve_fmu
from orchestrator.cosim.results import Result
from orchestrator.cosim.schedule import Schedule, Transfer, make_schedule
from orchestrator.errors import Interrupted, MdofError
from orchestrator.host.archive import file_sha256, load
from orchestrator.host.base import DTYPE, STATUS, Instance
from orchestrator.host.fmi2 import Instance2
from orchestrator.host.fmi3 import Instance3

log = logging.getLogger("mdof")

#: the engine a run uses unless told otherwise (``mdof run --engine``, ``execute(engine=)``,
#: else ``$MDOF_ENGINE``: sweeps, studies, calibration and the report)
DEFAULT_ENGINE = "c"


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
    #: the same transfer as plain data for the compiled engine: (kind, names, store,
    #: to_store, the unwrapped call (call, c, vrs, n, buf, view), gain, offset)
    spec: tuple = ()
    what: str = ""  # the FMI function, for messages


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
            raw = (inst.get_real if tr.kind == "get" else inst.set_real, inst.c, vrs, n, buf,
                   view)
        else:
            raw = inst.typed_io(tr.kind, list(tr.names), tr.to_store)
            call, _, vrs, n, buf, view = raw
            a = _Action(tr.kind, inst, tr.multiple, vrs, buf, view, np.array(tr.slots), n,
                        tr.to_store)
            a.call = call
        what = getattr(getattr(a, "call", None), "fmi_name", None) or inst.CALLS[tr.kind]
        if tr.kind == "set" and tr.store != tr.to_store:  # a lossless converting connection
            a = _converting(a, tr.store)
        ab = [(scales or {}).get(f"{tr.comp}.{v}", (1.0, 0.0)) for v in tr.names]
        gain = offset = None
        if tr.kind == "set" and tr.to_store == "float" and any(x != (1.0, 0.0) for x in ab):
            gain, offset = np.array([x[0] for x in ab]), np.array([x[1] for x in ab])
            a = _scaled(a, gain, offset)
        a.spec = (tr.kind, tr.names, tr.store, tr.to_store, raw, gain, offset)
        a.what = what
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
        what = a.what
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
            sink: Any = None, realtime: float | None = None, engine: str | None = None,
            profile: bool = False, priority: bool = False) -> Result:
    """Step the plan from start to stop; a failure, divergence or interrupt keeps what was
    computed. Rows go to ``sink`` (default: in memory; :mod:`orchestrator.cosim.recorder`).

    ``realtime``: pace the loop at that many simulated seconds per wall second
    (:mod:`orchestrator.cosim.realtime`); None: as fast as possible. ``engine``: "c" (the
    compiled engine, :mod:`orchestrator.cosim.engine`; the default) or "python" (this loop,
    the reference); ``profile``: the C engine times its FMU calls (``Result.profile``);
    ``priority``: a paced C run asks for SCHED_FIFO and mlockall (``--realtime-priority``)."""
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
        what = a.what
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
    pacer = Pacer(h, realtime, n_steps + 1, signalled) if realtime is not None else None
    bar = _Progress(n_steps, progress, pacer)
    k = 0
    ci = 0  # rows in the chunk
    vtake = vals.take  # the bound method: np.take's Python wrapper costs a microsecond a call
    ceng = _c_engine(engine, s, plan, stores, ring, rec, t0, h, n_steps, hook_k, pacer, profile,
                     bar.update)
    stopped: dict[Instance, _StepError] = {}  # asked to end the run at the end of a step
    final_k = n_steps  # the last communication point
    try:
        if ceng is not None:  # the compiled engine executes the same plan; then no Python loop
            status, error = _run_c(ceng, rec, bar, sch, okbuf, t0, h, stopped, priority)
        for k in range(n_steps + 1) if ceng is None else ():
            if pacer is not None:
                pacer.wait(k)
            if nd == 1:  # the common case: one delayed connection, plain indexing
                vals[n_out] = ring[0, (k - d0) % ring_len]
            elif nd:
                vals[n_out:] = ring[rows, (k - delayed_n) % ring_len]
            for is_get, m, fn, c, vrs, n, buf, view, slots, inst, what, store, take in acts:
                if m != 1 and k % m or stopped and not is_get and inst in stopped:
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
            if k == final_k:
                break
            if signalled:
                status = "interrupted"
                error = (f"interrupted by {interrupt.signal_name(signalled[0])} at "
                         f"t = {t0 + k * h:.6g} s")
                break
            t = t0 + k * h
            for do_step, c, m, inst in steppers:
                if (m == 1 or k % m == 0) and not (stopped and inst in stopped):
                    st = do_step(c, t, m * h)
                    if st:
                        final_k = _step_status(inst, st, t, k, m, h, stopped, final_k)
            if not k & 255:
                bar.update(k)
                if k >= hook_k >= 0:
                    interrupt.test_hook("step")
                    hook_k = -1
        if stopped:
            terminated = _terminated(min(stopped.values(), key=_StepError.terminated_at))
    except Interrupted as exc:  # a second signal (interrupt.py): stop here, keep what is done
        status = "interrupted"
        error = f"interrupted by {interrupt.signal_name(exc.signum)} at t = {t0 + k * h:.6g} s"
    except _StepError as exc:
        reached = exc.terminated_at()
        if getattr(exc.inst, "divergence", None):  # an ME component's derivative guard
            error = exc.inst.divergence
            status = "diverged"
        elif reached is None:
            error = str(exc)
            status = "error"
        else:
            terminated = _terminated(exc)
    finally:
        interrupt.hold()  # stopped for a signal: further ones cannot cut the results short
        if ceng is not None:
            k, ci = ceng.k, ceng.ci
            ceng.finish(rec)
        elif pacer is not None:  # (C notes the end of the last point's work itself)
            pacer.finish()
        bar.close()
        rec.flush(ci, last=status in ("diverged", "interrupted") or bool(stopped))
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
                  realtime=_realtime_summary(pacer, ceng),
                  engine="c" if ceng is not None else "python",
                  profile=ceng.profile(wall) if ceng is not None and profile else None,
                  model_exchange={n: i.solver_summary() for n, i in plan.instances.items()
                                  if i.INTERFACE == "modelExchange"})


def _realtime_summary(pacer: Pacer | None, eng: Engine | None) -> dict | None:
    """The pacer's statistics; with the C engine also how often it waited for the writer."""
    if pacer is None:
        return None
    rt = pacer.summary()
    if eng is not None:
        rt["writer_waits"] = int(eng.e.writer_waits)
    return rt


def _c_engine(engine: str | None, s: sc.Scenario, plan: Plan, stores: dict[str, np.ndarray],
              ring: np.ndarray, rec: Recorder, t0: float, h: float, n_steps: int, hook_k: int,
              pacer: Pacer | None, profile: bool,
              progress: Callable[[int], None] | None = None) -> Engine | None:
    """The compiled engine for this run, or None for the Python loop: ``engine="python"``, a
    plan the engine cannot run (String, Binary) or no C compiler, each said in one line.
    ``progress(k)``: called by a paced run's writer thread after each chunk it wrote."""
    engine = engine or environment.get("MDOF_ENGINE") or DEFAULT_ENGINE
    if engine not in ("c", "python"):
        raise MdofError(f"engine must be 'c' or 'python' (--engine, MDOF_ENGINE), got "
                        f"{engine!r}")
    if engine == "python":
        return None
    why = unsupported(stores)
    if why is not None:
        log.warning("%s: %s: the master runs its Python loop", s.name, why)
        return None
    lib = library()
    if lib is None:
        return None
    sch = plan.schedule
    steppers = [(plan.instances[name], m) for name, m in sch.steps]
    chunks = [{"float": rec.chunk, **rec.tchunk}]
    if pacer is not None:  # a second buffer: the writer thread writes one, C fills the other
        chunks.append({k: np.zeros_like(v) for k, v in chunks[0].items()})
    eng = Engine(lib, plan.actions, steppers, stores, sch, ring, chunks, t0, h, n_steps,
                 hook_k, pacer, profile)
    if pacer is not None:
        eng.start_writer(rec, progress)
    return eng


@contextmanager
def _priority(eng: Engine, wanted: bool) -> Iterator[None]:
    """``--realtime-priority``: SCHED_FIFO and mlockall for the stepping thread, then back."""
    if wanted:
        eng.prioritize()
    try:
        yield
    finally:
        eng.unprioritize()  # (a no-op unless prioritize was granted something)


def _run_c(eng: Engine, rec: Recorder, bar: _Progress, sch: Schedule, okbuf: np.ndarray,
           t0: float, h: float, stopped: dict[Instance, _StepError],
           priority: bool = False) -> tuple[str, str | None]:
    """Run the compiled engine to the end: flush its full chunks, apply the status rules to the
    calls it returns with (a warning is counted, anything worse raises :class:`_StepError`),
    pause at the test hook. SIGINT and SIGTERM go to a C handler for the run when the master
    is catching them (:func:`orchestrator.cosim.interrupt.catching`). (status, message)."""
    vals = eng.stores_float
    with interrupt.in_c(eng.lib), _priority(eng, priority):
        while True:
            r = eng.run()
            if r == R_CHUNK:
                rec.flush(eng.ci)
                eng.e.ci = 0
                bar.update(eng.k)
            elif r == R_HOOK:
                interrupt.test_hook("step")
            elif r == R_STATUS:
                inst, what, st, t, m = eng.call()
                if not m:
                    _status(inst, what, st, t)
                    continue
                final_k = _step_status(inst, st, t, eng.k, m, h, stopped, int(eng.e.final_k))
                if inst in stopped:
                    eng.stop(inst, final_k)
            elif r == R_DIVERGED:
                return "diverged", _divergence(sch, vals[:sch.n_out], sch.bounds, okbuf,
                                               t0 + eng.k * h)
            elif r == R_INTERRUPTED:
                signum = eng.lib.mdof_signal_received(None)
                return "interrupted", (f"interrupted by {interrupt.signal_name(signum)} at "
                                       f"t = {t0 + eng.k * h:.6g} s")
            elif r == R_DONE:
                return "finished", None
            elif r == R_ABORTED:
                eng.finish(rec)  # raises the writer's error
            else:
                raise MdofError(f"the compiled engine returned {r}")


def _step_status(inst: Instance, status: int, t: float, k: int, m: int, h: float,
                 stopped: dict[Instance, _StepError], final_k: int) -> int:
    """A step from point ``k`` (multiple ``m``) returned ``status`` != ok: as :func:`_status`,
    except that an FMU asking to end the run at the end of its step (it reached t + m h) stops
    there: it is neither set nor stepped any more, the others finish the step, and the run
    records point k + m and ends (docs/master.md, "A requested stop"). Returns the last
    point."""
    try:
        _status(inst, inst.CALLS["step"], status, t)
    except _StepError as exc:
        reached = exc.terminated_at()
        if reached is None or abs(reached - (t + m * h)) > 1e-9 * h:
            raise
        stopped.setdefault(inst, exc)
        return min(final_k, k + m)
    return final_k


def _terminated(exc: _StepError) -> str:
    return f"terminated by {exc.inst.name} at t = {exc.terminated_at():.6g} s" + (
        f": {exc.log}" if exc.log else "")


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
        """A discarded step that was the FMU's request to end the run: the time it reached
        (asked of the FMU once)."""
        if self.status != 2 or self.what != self.inst.CALLS["step"]:
            return None
        if not hasattr(self, "reached"):
            self.reached = self.inst.terminated_at(self.t)
        return self.reached


def _duration(s: float) -> str:
    """Seconds as a short duration: 42.0 s, 12 min, 3.5 h, 40 d."""
    for unit, size in (("d", 86400), ("h", 3600), ("min", 60)):
        if s >= 2 * size:
            return f"{s / size:.3g} {unit}"
    return f"{s:5.1f} s"


class _Progress:
    """A one-line progress bar on a terminal (the steps of the run and the estimated time
    left), shown once a run has taken 0.5 s."""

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
        if now - self.t0 < 0.5 or now - self.last < 0.2:  # C: from the first chunk on
            return
        self.last, self.shown = now, True
        frac = k / self.total
        eta = (now - self.t0) * (1 - frac) / max(frac, 1e-9)
        bar = "#" * int(30 * frac)
        late = (f"  late {1e3 * self.pacer.current():7.3f} ms"
                if self.pacer is not None else "")
        sys.stderr.write(f"\r[{bar:<30}] {100 * frac:5.1f} % of {self.total} steps  "
                         f"eta {_duration(eta)}{late}")
        sys.stderr.flush()

    def close(self) -> None:
        if self.shown:
            sys.stderr.write("\r" + " " * 100 + "\r")
            sys.stderr.flush()


def resolved(scenario: str | Path | dict | sc.Scenario, overrides: list[str] | None = None
             ) -> sc.Scenario:
    """The Scenario to run: ``scenario`` loaded with ``overrides``; a Scenario as it is.

    MdofError for anything else, for ``overrides`` that are not a list of ``KEY=VALUE``
    strings, and for overrides given with a resolved Scenario (its source may no longer say
    what it holds, e.g. after :func:`~orchestrator.cosim.resolve.as_native`): load it with them.
    """
    overrides = sc.check_overrides(overrides)
    if isinstance(scenario, sc.Scenario):
        if overrides:
            raise MdofError(f"{scenario.name}: a resolved Scenario takes no overrides: give the "
                            "scenario's name, path or data with them (orchestrator.cosim."
                            "scenario.load(ref, overrides))")
        return scenario
    return sc.load(scenario, overrides)


def run(scenario: str | Path | dict | sc.Scenario, overrides: list[str] | None = None,
        progress: bool | None = False, sink: Any = None,
        realtime: float | None = None, engine: str | None = None,
        priority: bool = False) -> Result:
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
    engine : {"c", "python"} or None
        The stepping engine (None: :data:`DEFAULT_ENGINE`, the compiled one; docs/master.md).
    priority : bool
        With ``realtime`` and the C engine: ask for SCHED_FIFO and mlockall.
    """
    environment.check()  # the library's start: a bad variable before any FMU is loaded
    s = resolved(scenario, overrides)
    if realtime is not None:
        realtime = check_factor(realtime)
    plan = build_plan(s)
    try:
        return execute(s, plan, progress, sink, realtime, engine, priority=priority)
    finally:
        for inst in plan.instances.values():
            inst.free()
