"""The coupling scheme: a scenario turned into an ordered plan of reads, writes and steps.

This module alone decides how components are coupled (``docs/master.md``); the stepping loop
(:mod:`orchestrator.cosim.master`) only executes the plan. At each communication point
t_k = start + k h:

1. every delayed connection's input gets its source's value at t_k - delay (a ring buffer of
   the source's values; delays are whole numbers of steps);
2. the zero-delay data flow is evaluated in topological order of variables: outputs that depend
   on no input are read first, then each input is set as soon as its source is known and each
   feedthrough output is read once all inputs it depends on are set (Gauss-Seidel along
   feedthrough chains; components without feedthrough in a loop are effectively Jacobi);
3. values are recorded and checked, and the delay buffers pushed;
4. every component due at k (k divisible by its step multiple m) steps from t_k by m h, its
   inputs held (zero-order hold).

So an input at t_k holds its source's output at t_k - delay exactly, whatever the order.
Another scheme (Jacobi, iterations) means another :func:`make_schedule`; nothing else changes.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from orchestrator.cosim import scenario as sc
from orchestrator.errors import MdofError
from orchestrator.host.base import STORE, Var, conversion, store_of, unit_conversion


@dataclass(frozen=True)
class Transfer:
    """One batched read ("get": outputs into value slots) or write ("set": slots into inputs)."""

    kind: str
    comp: str
    names: tuple[str, ...]
    slots: tuple[int, ...]  # get: where the outputs go; set: where each input's value comes from
    multiple: int  # done only at steps k divisible by the component's step multiple
    store: str = "float"  # the value store of ``slots`` (get: the outputs'; set: the sources')
    to_store: str = "float"  # set: the inputs' own store (differs for a converting connection)


@dataclass(frozen=True)
class Schedule:
    """The data flow of one scenario, independent of any FMU instance."""

    transfers: tuple[Transfer, ...]
    out_names: list[str]  # value vector slots 0..n_out-1: "comp.var" outputs
    n_out: int  # the delayed connections' inputs take slots n_out.. (one each)
    delayed_src: np.ndarray  # value slot of each delayed connection's source
    delayed_n: np.ndarray  # its delay in steps
    delayed_init: np.ndarray  # its prehistory (the destination input's start value)
    record_names: list[str]
    record_idx: np.ndarray  # value slot of each recorded variable
    bounds: np.ndarray  # divergence bound of each output slot
    steps: tuple[tuple[str, int], ...]  # (component, step multiple), in scenario order
    #: values other than float64: the size of each store ("int", "uint", "bool", "object")
    typed_sizes: dict[str, int] | None = None
    #: recorded non-float64 variables: (name, FMI type, store, slot)
    typed_records: tuple[tuple[str, str, str, int], ...] = ()
    columns: tuple[str, ...] = ()  # every recorded variable, in record order
    #: the exchange in initialization mode, once, on the same slots (see :func:`init_order`)
    init_transfers: tuple[Transfer, ...] = ()
    #: unit conversions of connections: destination "comp.var" -> (a, b), input = a src + b
    scales: dict[str, tuple[float, float]] | None = None
    #: what the master says about the plan (unit conversions), for the log and run.json
    notes: tuple[str, ...] = ()


def _checked_feeds(s: sc.Scenario, vars_: dict[str, dict[str, Var]]
                   ) -> dict[tuple[str, str], sc.Connection]:
    """Connections by destination input, after causality and type checks."""
    feeds: dict[tuple[str, str], sc.Connection] = {}
    for c in s.connections:
        where = f"{s.name}: connection {c.label}"
        src, dst = _var(vars_, c.src, c.src_var, where), _var(vars_, c.dst, c.dst_var, where)
        if src.causality != "output":
            raise MdofError(f"{where}: {c.src}.{c.src_var} is a {src.causality}, not an output")
        if dst.causality != "input":
            raise MdofError(f"{where}: {c.dst}.{c.dst_var} is a {dst.causality}, not an input"
                            + (" (an output connected to an output)"
                               if dst.causality == "output" else ""))
        why = conversion(src, dst)
        if why is not None:
            raise MdofError(f"{where}: type mismatch: {src.type} output to {dst.type} input "
                            f"({why})")
        why, _ = unit_conversion(src, dst)
        if why is not None:
            raise MdofError(f"{where}: {why}")
        if c.delay > 0 and store_of(src) != "float":
            raise MdofError(f"{where}: a delay on a {src.type} connection is not supported "
                            "(only floating-point signals are delayed)")
        feeds[(c.dst, c.dst_var)] = c
    return feeds


def _var(vars_: dict[str, dict[str, Var]], comp: str, name: str, where: str) -> Var:
    try:
        return vars_[comp][name]
    except KeyError:
        raise MdofError(f"{where}: {comp} has no variable {name!r}") from None


def _wanted(s: sc.Scenario, vars_: dict[str, dict[str, Var]],
            feeds: dict[tuple[str, str], sc.Connection]) -> dict[str, list[str]]:
    """The outputs read at every step: every floating-point output of every component (the
    divergence guard checks them all, recorded or not), the other outputs when recorded
    (every output when there is no record list), and every connected source."""
    wanted = {n: [v.name for v in vs.values() if v.causality == "output"
                  and (s.record is None or STORE.get(v.type) == "float")]
              for n, vs in vars_.items()}
    for r in s.record or []:
        comp, _, var = r.partition(".")
        if comp not in vars_:
            raise MdofError(f"{s.name}: record: unknown component {comp!r} in {r!r}")
        v = _var(vars_, comp, var, f"{s.name}: record")
        if v.causality == "output":
            if var not in wanted[comp]:
                wanted[comp].append(var)
        elif (comp, var) not in feeds:
            raise MdofError(f"{s.name}: record: {r} is neither an output nor a connected "
                            "input")
    for c in s.connections:
        if c.src_var not in wanted[c.src]:
            wanted[c.src].append(c.src_var)
    return wanted


def _order(s: sc.Scenario, vars_: dict[str, dict[str, Var]], wanted: dict[str, list[str]],
           feeds: dict[tuple[str, str], sc.Connection], initial: bool = False
           ) -> list[tuple[str, str, list[str]]]:
    """(kind, component, variables) batches in a topological order of the zero-delay flow.

    An output depends on the inputs its ModelStructure lists: Outputs (step mode), or with
    ``initial`` InitialUnknowns (initialization mode; an output not listed there depends on
    nothing). A cycle is refused, naming its variables."""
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

    for n in vars_:
        inputs = [(n, v) for (cn, v) in feeds if cn == n]
        for var in wanted[n]:
            o = ("out", n, var)
            node(o)
            dep = vars_[n][var].init_depends if initial else vars_[n][var].depends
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
    # one batch moves values of one FMI type between one store and one component
    def kind_of(k):
        v = vars_[k[1]][k[2]]
        if k[0] == "out":
            return k[0], k[1], v.type
        c = feeds[(k[1], k[2])]
        src = vars_[c.src][c.src_var]
        return k[0], k[1], (v.type, store_of(src) if c.delay == 0 else "float")

    gkey = {k: kind_of(k) for k in indeg}
    ready = [k for k, d in indeg.items() if d == 0]
    left: dict[tuple, int] = {}
    for k in indeg:
        left[gkey[k]] = left.get(gkey[k], 0) + 1
    comp_order = {n: i for i, n in enumerate(vars_)}
    order: list[tuple[str, str, list[str]]] = []
    done = 0
    while ready:
        count: dict[tuple, int] = {}
        for k in ready:
            count[gkey[k]] = count.get(gkey[k], 0) + 1
        group = min(count, key=lambda g: (count[g] < left[g], -count[g] if count[g] < left[g]
                                          else 0, g[0] != "out", comp_order[g[1]], str(g[2])))
        batch = [k for k in ready if gkey[k] == group]
        ready = [k for k in ready if gkey[k] != group]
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
        if initial:
            raise MdofError(f"{s.name}: initialization loop: in initialization mode "
                            f"{', '.join(sorted(loop))} depend on each other along zero-delay "
                            "connections (ModelStructure/InitialUnknowns); put a delay on one "
                            "of its connections")
        raise MdofError(f"{s.name}: algebraic loop with no delay through direct feedthrough: "
                        f"{', '.join(sorted(loop))}; put a delay on one of its connections")
    return order


def _bounds(s: sc.Scenario, slots: dict[str, int]) -> np.ndarray:
    bounds = np.full(len(slots), s.bound)
    for pattern, b in s.bounds.items():
        rx = re.compile(re.escape(pattern).replace(r"\*", ".*").replace(r"\?", ".") + "$")
        hit = [i for name, i in slots.items() if rx.match(name)]
        if not hit:
            raise MdofError(f"{s.name}: guard.bounds: {pattern!r} matches no floating-point "
                            "output")
        bounds[hit] = b
    return bounds


def make_schedule(s: sc.Scenario, vars_: dict[str, dict[str, Var]]) -> Schedule:
    """The plan of scenario ``s`` for components with variables ``vars_`` (scenario order)."""
    feeds = _checked_feeds(s, vars_)
    wanted = _wanted(s, vars_, feeds)
    slots: dict[str, int] = {}  # float64 outputs: the value vector
    tslots: dict[str, int] = {}  # other outputs: a slot in their store
    sizes: dict[str, int] = {}
    store = {f"{n}.{v.name}": store_of(v) for n, vs in vars_.items() for v in vs.values()
             if f"{n}.{v.name}" in {f"{n}.{w}" for w in wanted[n]}}
    for n in vars_:
        for var in wanted[n]:
            key = f"{n}.{var}"
            st = store_of(vars_[n][var])
            if st == "float":
                slots.setdefault(key, len(slots))
            elif key not in tslots:
                tslots[key] = sizes.get(st, 0)
                sizes[st] = tslots[key] + 1
    n_out = len(slots)

    # delayed connections get slots after the outputs
    delayed = [c for c in s.connections if c.delay > 0]
    dslot = {(c.dst, c.dst_var): n_out + i for i, c in enumerate(delayed)}
    source_slot = {}
    source_store = {}
    for c in s.connections:
        key = (c.dst, c.dst_var)
        src = f"{c.src}.{c.src_var}"
        source_store[key] = store[src] if c.delay == 0 else "float"
        source_slot[key] = (dslot[key] if c.delay > 0 else
                            slots[src] if store[src] == "float" else tslots[src])

    def transfers_of(order: list[tuple[str, str, list[str]]]) -> tuple[Transfer, ...]:
        out = []
        for kind, comp, names in order:
            if kind == "out":
                st = store_of(vars_[comp][names[0]])
                idx = tuple((slots if st == "float" else tslots)[f"{comp}.{v}"] for v in names)
                out.append(Transfer("get", comp, tuple(names), idx,
                                    s.components[comp].step_multiple, st, st))
            else:
                out.append(Transfer("set", comp, tuple(names),
                                    tuple(source_slot[(comp, v)] for v in names),
                                    s.components[comp].step_multiple,
                                    source_store[(comp, names[0])],
                                    store_of(vars_[comp][names[0]])))
        return tuple(out)

    transfers = transfers_of(_order(s, vars_, wanted, feeds))
    init_transfers = transfers_of(init_order(s, vars_, feeds))
    scales, notes = _scales(s, vars_)

    # records: outputs, or connected inputs (their source value)
    rec_names = ([*slots, *tslots] if s.record is None else list(s.record))
    rec_idx, typed_rec, float_names = [], [], []
    for r in rec_names:
        comp, _, var = r.partition(".")
        v = vars_[comp][var]
        if r in slots or r in tslots:
            st, slot = store[r], (slots if store[r] == "float" else tslots)[r]
        else:
            st, slot = source_store[(comp, var)], source_slot[(comp, var)]
        if st == "float":
            rec_idx.append(slot)
            float_names.append(r)
        else:
            typed_rec.append((r, v.type, st, slot))
    if s.record is None:  # default order: float64 columns first, as they are read
        rec_names = [*float_names, *[t[0] for t in typed_rec]]
    h = s.step
    return Schedule(
        tuple(transfers), list(slots), n_out,
        np.array([slots[f"{c.src}.{c.src_var}"] for c in delayed], dtype=int),
        np.array([sc.multiple_of(c.delay, h) for c in delayed], dtype=int),
        np.array([prehistory(s, vars_, c, scales) for c in delayed]),
        float_names, np.array(rec_idx, dtype=int), _bounds(s, slots),
        tuple((name, comp.step_multiple) for name, comp in s.components.items()),
        sizes, tuple(typed_rec), tuple(rec_names), init_transfers, scales, notes)


def init_order(s: sc.Scenario, vars_: dict[str, dict[str, Var]],
               feeds: dict[tuple[str, str], sc.Connection]) -> list[tuple[str, str, list[str]]]:
    """The exchange in initialization mode: batches in a topological order along the
    zero-delay connections by the InitialUnknowns dependencies.

    Every connected input is set once: a zero-delay one from its source's initial value (read
    once every input that value depends on is set), a delayed one to its prehistory value
    (:func:`prehistory`, the delay slot). Only the sources of zero-delay connections are read.
    """
    wanted: dict[str, list[str]] = {n: [] for n in vars_}
    for c in s.connections:
        if c.delay == 0 and c.src_var not in wanted[c.src]:
            wanted[c.src].append(c.src_var)
    return _order(s, vars_, wanted, feeds, initial=True)


def prehistory(s: sc.Scenario, vars_: dict[str, dict[str, Var]], c: sc.Connection,
               scales: dict[str, tuple[float, float]]) -> float:
    """What a delayed connection's input receives in initialization and until start + delay:
    the scenario's value for that input when it sets one, else its start value; in the
    source's unit when the connection converts units (the ring holds source values)."""
    dst = vars_[c.dst][c.dst_var]
    value = s.components[c.dst].parameters.get(c.dst_var, dst.start)
    value = float(value or 0.0)
    ab = scales.get(f"{c.dst}.{c.dst_var}")
    return value if ab is None else (value - ab[1]) / ab[0]


def _scales(s: sc.Scenario, vars_: dict[str, dict[str, Var]]
            ) -> tuple[dict[str, tuple[float, float]], tuple[str, ...]]:
    """The unit conversions of the connections (checked by :func:`_checked_feeds`) and a
    note on each."""
    scales, notes = {}, []
    for c in s.connections:
        src, dst = vars_[c.src][c.src_var], vars_[c.dst][c.dst_var]
        _, ab = unit_conversion(src, dst)
        if ab is None:
            continue
        scales[f"{c.dst}.{c.dst_var}"] = ab
        a, b = ab
        how = f"x {a:.17g}" + (f" + {b:.17g}" if b else "")
        notes.append(f"connection {c.label}: converts {src.unit} to {dst.unit} ({how}, through "
                     "their common base unit)")
    return scales, tuple(notes)
