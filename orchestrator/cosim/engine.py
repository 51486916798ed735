"""The compiled stepping engine: the master's plan as plain data, executed by ``engine.c``.

:func:`library` compiles ``engine.c`` at first use with the system C compiler
(:func:`orchestrator.ccompile.shared_library`, cached by source hash, ``-ffp-contract=off``);
without a compiler it returns None and the master keeps its Python loop, saying so in one
log line. :class:`Engine` turns a bound plan into C structs: per transfer the FMI function
pointer, instance, value references, slots, value type, element maps of FMI 3 arrays and unit
gains (:meth:`orchestrator.host.base.Instance.c_io`); per component its doStep
(:meth:`~orchestrator.host.base.Instance.c_step`); the delay ring, step multiples, bounds and
record indices. The master (:func:`orchestrator.cosim.master.execute`) calls :meth:`Engine.run`
and acts on why it returned (a full chunk, a status, divergence, a signal, the test hook);
status rules stay in Python. ``docs/master.md``, "The compiled engine".
"""

from __future__ import annotations

import ctypes
import logging
import os
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from orchestrator import environment
from orchestrator.ccompile import c_compiler, shared_library
from orchestrator.cosim.realtime import SPIN
from orchestrator.errors import MdofError
from orchestrator.host.base import VTYPES, CCall, CStep, Instance

log = logging.getLogger("mdof")

SOURCE = Path(__file__).with_name("engine.c")
FLAGS = ("-O2", "-std=c99", "-fPIC", "-shared", "-ffp-contract=off", "-Wall", "-Wextra",
         "-pthread")
#: the value stores C knows (a String or Binary plan keeps the Python loop)
STORES = ("float", "int", "uint", "bool")
#: why mdof_run returned
R_DONE, R_STATUS, R_DIVERGED, R_INTERRUPTED, R_HOOK, R_CHUNK, R_ABORTED = range(7)
#: the SCHED_FIFO priority of a paced run with --realtime-priority
PRIORITY = 80

_P = ctypes.c_void_p
_I32, _I64, _D = ctypes.c_int32, ctypes.c_int64, ctypes.c_double


class Op(ctypes.Structure):
    _fields_ = [("get", _I32), ("api", _I32), ("inst", _I32), ("multiple", _I32),
                ("n", _I32), ("nvr", _I32), ("store", _I32), ("to_store", _I32),
                ("vtype", _I32), ("pad", _I32), ("nvalues", _I64),
                ("fn", _P), ("c", _P), ("vrs", _P), ("values", _P), ("slots", _P),
                ("pick", _P), ("shadow", _P), ("whole", _P), ("gain", _P), ("offset", _P)]


class Stepper(ctypes.Structure):
    _fields_ = [("api", _I32), ("inst", _I32), ("multiple", _I32), ("pad", _I32),
                ("fn", _P), ("c", _P), ("flags", _P * 3), ("last", _P)]


class EngineData(ctypes.Structure):
    _fields_ = [("ops", _P), ("steppers", _P), ("n_ops", _I32), ("n_steppers", _I32),
                ("n_out", _I32), ("nd", _I32), ("stores", _P * 4), ("delayed_src", _P),
                ("delayed_n", _P), ("ring", _P), ("ring_len", _I64), ("bounds", _P),
                ("guard", _I32), ("n_rec", _I32), ("rec_idx", _P), ("n_trec", _I32 * 4),
                ("trec_idx", _P * 4), ("chunk", (_P * 4) * 2), ("chunk_rows", _I64),
                ("t0", _D), ("h", _D), ("final_k", _I64), ("hook_k", _I64), ("stopped", _P),
                ("paced", _I32), ("profile", _I32), ("period", _D), ("spin", _D), ("w0", _D),
                ("late", _P), ("ends", _P), ("points", _I64), ("writer_waits", _I64),
                ("call_s", _D), ("run_s", _D), ("k", _I64), ("ci", _I64), ("phase", _I32),
                ("pos", _I32), ("buf", _I32), ("pad0", _I32), ("where", _I32),
                ("status", _I32), ("flagged", _I32), ("pad1", _I32), ("t_call", _D),
                ("sync", _P)]


_LIB: list[Any] = []  # [library or None], once per process


def library() -> ctypes.CDLL | None:
    """The compiled engine (compiled at first use, cached); None without a C compiler (or
    with ``MDOF_ENGINE_CC=none``) or when compiling fails, with one log line saying the
    Python loop runs."""
    if _LIB:
        return _LIB[0]
    cc = None if environment.get("MDOF_ENGINE_CC") == "none" else c_compiler()
    if cc is None:
        log.warning("mdof: no C compiler found (set CC or install gcc): the master runs its "
                    "Python loop (--engine python), about 10x slower with native FMUs")
        _LIB.append(None)
        return None
    try:
        path = shared_library({"engine.c": SOURCE.read_bytes()}, "engine.c", cc, FLAGS,
                              "engine", libs=["-lm"])
        lib = ctypes.CDLL(str(path))
    except (MdofError, OSError) as exc:
        log.warning("mdof: the compiled engine is not available (%s): the master runs its "
                    "Python loop (--engine python)", str(exc).splitlines()[0][:300])
        _LIB.append(None)
        return None
    for name, size in (("mdof_engine_size", EngineData), ("mdof_op_size", Op),
                       ("mdof_stepper_size", Stepper)):
        getattr(lib, name).restype = ctypes.c_size_t
        if getattr(lib, name)() != ctypes.sizeof(size):
            raise MdofError(f"{SOURCE.name}: {name} = {getattr(lib, name)()} does not match "
                            f"engine.py's {ctypes.sizeof(size)} (edit both together)")
    lib.mdof_run.argtypes = [ctypes.POINTER(EngineData)]
    lib.mdof_signal_received.argtypes = [ctypes.POINTER(ctypes.c_int)]
    lib.mdof_sync_new.restype = ctypes.c_void_p
    for f in ("mdof_sync_free", "mdof_chunk_release", "mdof_chunk_close", "mdof_chunk_abort"):
        getattr(lib, f).argtypes = [ctypes.c_void_p] + ([ctypes.c_int]
                                                        if f == "mdof_chunk_release" else [])
    lib.mdof_fifo.argtypes = [ctypes.c_int]
    lib.mdof_chunk_wait.argtypes = [ctypes.c_void_p, ctypes.c_int]
    lib.mdof_chunk_wait.restype = ctypes.c_int64
    _LIB.append(lib)
    return lib


def unsupported(stores: dict[str, np.ndarray]) -> str | None:
    """Why the engine cannot run a plan with these value stores (None: it can)."""
    if "object" in stores:
        return "String or Binary values are exchanged or recorded"
    return None


def ptr(x: Any) -> int | None:
    """The address of a buffer or handle: a numpy array, a ctypes object, an int or None."""
    if x is None:
        return None
    if isinstance(x, int):
        return x
    if isinstance(x, np.ndarray):
        return x.ctypes.data
    if isinstance(x, ctypes.c_void_p):
        return x.value
    if isinstance(x, ctypes._Pointer):
        return ctypes.cast(x, ctypes.c_void_p).value
    return ctypes.addressof(x)


def _i64(a: Any) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(a, dtype=np.int64))


class Engine:
    """One run's plan as C data (see the module docstring).

    Parameters
    ----------
    lib : ctypes.CDLL
        :func:`library`.
    actions : list
        The master's bound transfers, each with ``spec`` = (kind, names, store, to_store,
        raw call, gain, offset).
    steppers : list of (Instance, multiple)
        Components in stepping order.
    stores : dict
        The value stores (``float``: the value vector).
    sch :
        The schedule (delays, bounds, records).
    ring : numpy.ndarray
        The delay ring (delayed connections x ring length).
    chunks : list of dict
        Per chunk buffer (one, or two for a writer thread): store -> the recorder's chunk.
    """

    def __init__(self, lib: ctypes.CDLL, actions: list[Any], steppers: list[tuple[Instance, int]],
                 stores: dict[str, np.ndarray], sch: Any, ring: np.ndarray,
                 chunks: list[dict[str, np.ndarray]], t0: float, h: float, final_k: int,
                 hook_k: int, pacer: Any = None, profile: bool = False) -> None:
        self.lib = lib
        self.keep: list[Any] = []
        insts: list[Instance] = []
        shared: dict[int, dict] = {}

        def index(inst: Instance) -> int:
            if inst not in insts:
                insts.append(inst)
                shared[id(inst)] = {"failures": []}
            return insts.index(inst)

        self.ops = (Op * max(len(actions), 1))()
        self.op_of: list[tuple[Instance, str]] = []
        for j, a in enumerate(actions):
            kind, names, store, to_store, raw, gain, offset = a.spec
            i = index(a.inst)
            cc: CCall | None = a.inst.c_io(kind, list(names), to_store if kind == "set"
                                           else store, raw, shared[id(a.inst)])
            if cc is None:
                raise MdofError(f"{a.inst.name}: the engine cannot call {names[0]}")
            op = self.ops[j]
            op.get, op.api, op.inst, op.multiple = kind == "get", cc.api, i, a.multiple
            op.n, op.nvr, op.nvalues = len(names), cc.nvr, cc.nvalues
            op.store, op.to_store = STORES.index(store), STORES.index(to_store)
            op.vtype = VTYPES.index(cc.vtype)
            slots = _i64(a.idx)
            arrays = [slots]
            op.fn, op.c, op.vrs, op.values = cc.fn, ptr(cc.c), ptr(cc.vrs), ptr(cc.values)
            op.slots = ptr(slots)
            for field in ("pick", "whole"):
                v = getattr(cc, field)
                if v is not None:
                    v = _i64(v)
                    arrays.append(v)
                    setattr(op, field, ptr(v))
            op.shadow = ptr(cc.shadow)
            if gain is not None:
                g, o = np.ascontiguousarray(gain, float), np.ascontiguousarray(offset, float)
                arrays += [g, o]
                op.gain, op.offset = ptr(g), ptr(o)
            self.keep += [cc, arrays]
            self.op_of.append((a.inst, a.what))
        self.steppers = (Stepper * max(len(steppers), 1))()
        self.step_of: list[Instance] = []
        for j, (inst, m) in enumerate(steppers):
            i = index(inst)
            cs: CStep = inst.c_step(shared[id(inst)])
            st = self.steppers[j]
            st.api, st.inst, st.multiple = cs.api, i, m
            st.fn, st.c = cs.fn, ptr(cs.c)
            for q, f in enumerate(cs.flags or ()):
                st.flags[q] = ptr(f)
            st.last = ptr(cs.last)
            self.keep.append(cs)
            self.step_of.append(inst)
        self.insts, self.shared = insts, shared
        self.stopped = np.zeros(max(len(insts), 1), dtype=np.uint8)
        e = self.e = EngineData()
        e.ops, e.steppers = ctypes.addressof(self.ops), ctypes.addressof(self.steppers)
        e.n_ops, e.n_steppers = len(actions), len(steppers)
        e.n_out, e.nd = sch.n_out, len(sch.delayed_src)
        self.stores_float = stores["float"]
        for q, name in enumerate(STORES):
            if name in stores:
                e.stores[q] = ptr(stores[name])
        self.delayed_src, self.delayed_n = _i64(sch.delayed_src), _i64(sch.delayed_n)
        e.delayed_src, e.delayed_n = ptr(self.delayed_src), ptr(self.delayed_n)
        self.ring = ring
        e.ring, e.ring_len = ptr(ring), ring.shape[1]
        self.bounds = np.ascontiguousarray(sch.bounds, float)
        e.bounds, e.guard = ptr(self.bounds), int(sch.n_out > 0)
        self.rec_idx = _i64(sch.record_idx)
        e.rec_idx, e.n_rec = ptr(self.rec_idx), len(self.rec_idx)
        tslots: dict[str, list[int]] = {}
        for _, _, st_, slot in sch.typed_records:
            tslots.setdefault(st_, []).append(slot)
        self.trec = {st_: _i64(v) for st_, v in tslots.items()}
        for st_, v in self.trec.items():
            q = STORES.index(st_)
            e.n_trec[q], e.trec_idx[q] = len(v), ptr(v)
        self.chunks = chunks
        #: each buffer's typed columns (all but "float"), handed to the recorder with it
        self.tchunks = [{k: v for k, v in ch.items() if k != "float"} for ch in chunks]
        for b, ch in enumerate(chunks):
            for name, arr in ch.items():
                assert arr.flags.c_contiguous
                e.chunk[b][STORES.index(name)] = ptr(arr)
        e.chunk_rows = len(chunks[0]["float"])
        e.t0, e.h, e.final_k, e.hook_k = t0, h, final_k, hook_k
        e.stopped = ptr(self.stopped)
        e.profile = int(profile)
        self.pacer = pacer
        if pacer is not None:
            e.paced, e.period, e.spin = 1, pacer.period, SPIN
            e.late, e.ends = ptr(pacer.late), ptr(pacer.ends)

    # -- running -------------------------------------------------------------------------
    def run(self) -> int:
        """Step until C returns (the reasons R_*); an exception raised inside a Python thunk
        is re-raised here."""
        r = self.lib.mdof_run(ctypes.byref(self.e))
        for sh in self.shared.values():
            if sh["failures"]:
                raise sh["failures"].pop(0)
        if self.pacer is not None:
            self.pacer.n, self.pacer.w0 = int(self.e.points), float(self.e.w0)
        return r

    @property
    def k(self) -> int:
        return int(self.e.k)

    @property
    def ci(self) -> int:
        return int(self.e.ci)

    def call(self) -> tuple[Instance, str, int, float, int]:
        """The call that returned a status: (instance, FMI function, status, t, the step
        multiple of a doStep, 0 for a get or set); an FMI 3 step's flags are remapped as the
        instance's Python doStep does."""
        e = self.e
        if e.where >= 0:
            inst, what = self.op_of[e.where]
            return inst, what, int(e.status), float(e.t_call), 0
        j = -1 - e.where
        inst = self.step_of[j]
        st = inst.step_outcome(int(e.status), bool(e.flagged))
        return inst, inst.CALLS["step"], st, float(e.t_call), int(self.steppers[j].multiple)

    def stop(self, inst: Instance, final_k: int) -> None:
        """``inst`` asked to end the run at the end of its step: no more sets into it nor steps
        of it; the run ends at point ``final_k``."""
        self.stopped[self.insts.index(inst)] = 1
        self.e.final_k = final_k

    def profile(self, wall: float) -> dict[str, float]:
        """Where the time went (s): the whole run, inside the engine, inside the FMU calls
        (timed by the engine), and the master's own share (wall minus the FMU calls)."""
        calls = float(self.e.call_s)
        return {"wall_s": wall, "engine_s": float(self.e.run_s), "fmu_calls_s": calls,
                "master_s": wall - calls, "writer_waits": int(self.e.writer_waits)}

    # -- the writer thread of a paced run ------------------------------------------------
    def start_writer(self, rec: Any, progress: Callable[[int], None] | None = None) -> None:
        """Write full chunks off the stepping thread: C hands a full buffer over and steps on
        in the other one; this thread flushes it through ``rec`` (holding the GIL, which the
        stepping thread does not need with native FMUs) and gives it back, then reports the
        steps written so far to ``progress`` (the stepping thread never returns per chunk
        in a paced run, so the progress bar is drawn from here)."""
        lib = self.lib
        sync = self.sync = lib.mdof_sync_new()
        if not sync:
            raise MemoryError("mdof_sync_new")
        self.e.sync = sync
        self.writer_error: BaseException | None = None
        bufs = self.chunks

        def loop() -> None:
            b = done = 0
            try:
                while True:
                    n = lib.mdof_chunk_wait(sync, b)
                    if n == 0:
                        return
                    rec.chunk, rec.tchunk = bufs[b]["float"], self.tchunks[b]
                    rec.flush(n)
                    lib.mdof_chunk_release(sync, b)
                    b ^= 1
                    done += n
                    if progress is not None:
                        progress(done)
            except BaseException as exc:  # noqa: B036 (raised in the stepping thread)
                self.writer_error = exc
                lib.mdof_chunk_abort(sync)

        self.writer = threading.Thread(target=loop, name="mdof-writer", daemon=True)
        self.writer.start()

    def finish(self, rec: Any) -> None:
        """After the run: the writer writes what is full and stops; ``rec`` is left on the
        buffer the engine was filling (the master flushes its rows). A writer's failure is
        raised here."""
        if getattr(self, "sync", None) is None:
            return
        self.lib.mdof_chunk_close(self.sync)
        self.writer.join()
        self.lib.mdof_sync_free(self.sync)
        self.sync = self.e.sync = None
        b = int(self.e.buf)
        rec.chunk, rec.tchunk = self.chunks[b]["float"], self.tchunks[b]
        if self.writer_error is not None:
            raise self.writer_error

    def prioritize(self) -> None:
        """SCHED_FIFO and mlockall for the stepping thread where permitted; one log line when
        refused."""
        fifo, lock = self.lib.mdof_fifo(PRIORITY), self.lib.mdof_mlockall()
        refused = [f"{what} ({os.strerror(err)})" for what, err in
                   ((f"SCHED_FIFO {PRIORITY}", fifo), ("mlockall", lock)) if err]
        if refused:
            log.warning("mdof: --realtime-priority: %s refused; needs CAP_SYS_NICE or an "
                        "RLIMIT_RTPRIO / RLIMIT_MEMLOCK allowance (ulimit -r, -l)",
                        " and ".join(refused))
        self.prioritized = not fifo or not lock

    def unprioritize(self) -> None:
        if getattr(self, "prioritized", False):
            self.lib.mdof_unprioritize()
