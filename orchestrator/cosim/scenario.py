"""Scenarios: TOML files naming components, parameter sets, connections and the experiment.

The format is documented in ``docs/scenarios.md``. Loading resolves ``extends``, applies
parameter sets and ``--set`` overrides, expands vector connections against the FMUs' variable
lists (:mod:`orchestrator.cosim.vectors`), and checks everything that can be checked without
loading the FMUs; :mod:`orchestrator.cosim.master` checks the rest against the instances.
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
from pathlib import Path
from typing import Any

from orchestrator import paths
from orchestrator.cosim import parameter_sets, schema, vectors
from orchestrator.cosim.scenario_data import (  # noqa: F401 (the scenario's types, here too)
    SOLVER_KEYS,
    Component,
    Connection,
    Scenario,
    file_parameter,
)
from orchestrator.errors import MdofError
from orchestrator.files import read_toml
from structure_fmu.structure import damping_conflict

#: the tolerances CVode can meet (docs/master.md): rtol from 100 machine epsilons (scipy's
#: solve_ivp floor; below it CVode asks for "too much accuracy") to 0.1 (above it there is no
#: error control); atol within 1e-100 .. 1e100, so that CVode's squared error weights
#: 1 / atol^2 stay far inside double range (from about 1e-154 they overflow: NaN steps)
TOLERANCES = {"rtol": (100 * 2.220446049250313e-16, 0.1), "atol": (1e-100, 1e100)}
RESERVED = {"experiment", "delay", "guard", "record", "step_multiple"}
#: the shortest step and the most steps of a run
MIN_STEP, MAX_STEPS = 1e-9, 1e12
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_\-]*$")
_RUN_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.+\-]*$")


def list_scenarios() -> list[str]:
    """Names of the shipped scenarios."""
    return sorted(p.stem for p in paths.SCENARIOS.glob("*.toml"))


_TOML: dict[tuple[str, int, int], dict[str, Any]] = {}  # (file, mtime, size) -> checked data


def _checked_toml(p: Path) -> dict[str, Any]:
    """A scenario file's data, checked against the schema; parsed once while the file is
    unchanged (a sweep loads the same file for every point), a copy each call."""
    st = p.stat()
    key = (str(p.resolve()), st.st_mtime_ns, st.st_size)
    if key not in _TOML:
        data = read_toml(p)
        schema.check(data, str(p))
        if len(_TOML) > 256:
            _TOML.clear()
        _TOML[key] = data
    return copy.deepcopy(_TOML[key])


def _read(ref: str | Path, seen: tuple[Path, ...] = ()) -> tuple[dict[str, Any], Path, str]:
    """Read a scenario file by name or path, with ``extends`` merged in; each file is checked
    against the schema before it is merged."""
    p = Path(ref)
    if p.suffix != ".toml":
        shipped = paths.SCENARIOS / f"{ref}.toml"
        if not shipped.is_file():
            why = " (a path must end in .toml)" if p.exists() or "/" in str(ref) else ""
            raise MdofError(f"unknown scenario {str(ref)!r}{why}; shipped: "
                            f"{', '.join(list_scenarios())}")
        p = shipped
    if not p.is_file():
        raise MdofError(f"scenario file not found: {ref}")
    data = _checked_toml(p)
    real = p.resolve()
    if real in seen:
        raise MdofError(f"{p}: 'extends' cycle: {' -> '.join(str(s) for s in (*seen, real))}")
    parent = data.pop("extends", None)
    if parent is not None:
        base_ref = parent if not str(parent).endswith(".toml") else str(p.parent / parent)
        base, _, _ = _read(base_ref, (*seen, real))
        base.pop("name", None)  # a child without a name is named after its own file
        data = merge(base, data)
    return data, p.parent, p.stem


def merge(base: dict[str, Any], child: dict[str, Any]) -> dict[str, Any]:
    """Deep-merge ``child`` into ``base``; connections are keyed by their ``to`` input.

    A child connection with ``remove = true`` drops the parent's connection to that input; one
    that names no parent's connection as written (an element of a vector connection, or a
    vector of scalar connections) stays, for :func:`load` to drop the inputs it names.
    """
    out = copy.deepcopy(base)
    for k, v in child.items():
        if k == "connections":
            conns = {object() if c.get("remove") else c.get("to"): c
                     for c in out.get("connections", [])}
            for c in v:
                if c.get("remove"):
                    if conns.pop(c.get("to"), None) is None:
                        conns[object()] = c  # in order: it drops what was written before it
                else:
                    conns[c.get("to")] = {**conns.get(c.get("to"), {}), **c}
            out["connections"] = list(conns.values())
        elif isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def parse_value(text: str) -> Any:
    """A ``--set`` value: TOML scalar (number, true/false, quoted string) or a bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_override(data: dict[str, Any], assignment: str) -> None:
    """Apply one ``KEY=VALUE`` override (syntax in docs/scenarios.md) to raw scenario data."""
    if "=" not in assignment:
        raise MdofError(f"--set {assignment!r}: expected KEY=VALUE")
    key, text = assignment.split("=", 1)
    key = key.strip()
    value = parse_value(text.strip())
    head, _, rest = key.partition(".")
    if not rest:
        raise MdofError(f"--set {key!r}: expected COMPONENT.PARAMETER, experiment.KEY, "
                        "guard.KEY, record.KEY, delay.COMPONENT.INPUT or SET.PARAMETER")
    if head in ("experiment", "guard", "record"):
        if rest not in schema.TABLES[head]:
            raise schema.unknown_key("--set", key, rest, schema.TABLES[head])
        data.setdefault(head, {})[rest] = value
    elif head == "delay":
        for c in data.get("connections", []):
            if c.get("to") == rest and not c.get("remove"):
                c["delay"] = value
                return
        raise _Unfed(f"--set {key!r}: no connection feeds {rest!r}", rest, value)
    elif head in data.get("parameter_sets", {}):
        data["parameter_sets"][head].setdefault("values", {})[rest] = value
    elif head in data.get("components", {}):
        comp = data["components"][head]
        if rest in ("fmu", "step_multiple", "period", *SOLVER_KEYS):
            comp[rest] = value
        else:
            comp.setdefault("parameters", {})[rest] = value
    else:
        known = [*data.get("components", {}), *data.get("parameter_sets", {}),
                 "experiment", "guard", "record", "delay"]
        near = schema.nearest(head, known)
        raise MdofError(f"--set {key!r}: unknown component or parameter set {head!r}; "
                        + (f"did you mean {near!r}? " if near else "")
                        + f"components: {', '.join(data.get('components', {}))}")


class _Unfed(MdofError):
    """``--set delay.C.IN``: no connection is written as feeding ``C.IN``; :func:`load` looks
    for it among the elements of the vector connections."""

    def __init__(self, message: str, input_: str, value: Any) -> None:
        super().__init__(message)
        self.input, self.value = input_, value


def _connections(raw: list[dict[str, Any]], comps: dict[str, Component], base: Path, step: float,
                 where: str, pending: dict[str, tuple[Any, str]]) -> list[Connection]:
    """The scalar connections of a scenario's ``[[connections]]`` in order, vector connections
    expanded (:mod:`orchestrator.cosim.vectors`), each ``remove = true`` entry dropping the
    inputs it names from the connections before it, ``pending`` delays (an element's
    ``--set delay.C.IN``) applied; each checked. Where that changes what ``raw`` says, ``raw``
    becomes the scalar connections (the scenario's ``source``, which a sweep's workers load)."""
    from orchestrator.cosim.resolve import variables_of

    known: dict[str, Any] = {}

    def variables(comp: str):
        if comp not in known:
            known[comp] = variables_of(comps[comp].fmu, base)
        return known[comp]

    out: list[tuple[Connection, dict[str, Any]]] = []  # each with its scalar raw entry
    changed, used = False, set()
    for i, c in enumerate(raw):
        loc = f"{where}: connections[{i}]"
        try:
            src, dst = (str(c["to"]),) * 2 if c.get("remove") else (str(c["from"]), str(c["to"]))
        except KeyError as exc:
            raise MdofError(f"{loc}: missing {exc.args[0]!r}") from None
        for ref_ in (src, dst):
            comp, _, var = ref_.partition(".")
            if not var:
                raise MdofError(f"{loc}: {ref_!r} is not COMPONENT.VARIABLE")
            if comp not in comps:
                raise MdofError(f"{loc}: unknown component {comp!r} in {ref_!r}")
        try:
            if c.get("remove"):  # a child's remove that named no parent's connection as written
                gone = vectors.inputs(dst, variables)
                out = [k for k in out if f"{k[0].dst}.{k[0].dst_var}" not in gone]
                changed = True
                continue
            scalars = vectors.pairs(src, dst, variables)
        except MdofError as exc:
            raise MdofError(f"{loc}: {exc}") from None
        for s_c, s_v, d_c, d_v in scalars:
            label, key = f"{s_c}.{s_v} -> {d_c}.{d_v}", f"{d_c}.{d_v}"
            value = pending[key][0] if key in pending else c.get("delay", 0.0)
            delay = _number({"delay": value}, "delay", loc)
            if delay < 0:
                raise MdofError(f"{loc}: negative delay {delay} s ({label})")
            if multiple_of(delay, step) is None:
                raise MdofError(f"{loc}: delay {delay} s is not a multiple of the step {step} s "
                                f"({label})")
            entry = c
            if (f"{s_c}.{s_v}", key) != (src, dst) or key in pending:
                entry = {"from": f"{s_c}.{s_v}", "to": key,
                         **({"delay": value} if "delay" in c or key in pending else {})}
                changed = True
            used.add(key)
            out.append((Connection(s_c, s_v, d_c, d_v, delay), entry))
    for key, (_, why) in pending.items():
        if key not in used:
            raise MdofError(why)
    if changed:
        raw[:] = [entry for _, entry in out]
    return [conn for conn, _ in out]


def _number(data: dict[str, Any], key: str, where: str, default: float | None = None) -> float:
    v = data.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise MdofError(f"{where}.{key}: expected a finite number, got {v!r}")
    return float(v)


def multiple_of(value: float, step: float) -> int | None:
    """``value / step`` if it is an integer to 1e-9 relative, else None."""
    n = round(value / step)
    return n if abs(n * step - value) <= 1e-9 * max(abs(value), step) else None


def check_overrides(overrides: Any, what: str = "overrides") -> list[str]:
    """``overrides`` as a list of strings; MdofError unless None or a list/tuple of str (a bare
    string would be read character by character)."""
    if overrides is None:
        return []
    if isinstance(overrides, str | bytes) or not isinstance(overrides, list | tuple) \
            or not all(isinstance(o, str) for o in overrides):
        raise MdofError(f"{what}: expected a list of 'KEY=VALUE' strings, got "
                        f"{type(overrides).__name__} {overrides!r:.60}")
    return list(overrides)


def check_ref(ref: Any, what: str = "scenario") -> None:
    """MdofError unless ``ref`` is a name, a path or scenario data (dict)."""
    if isinstance(ref, bool) or not isinstance(ref, str | Path | dict):
        raise MdofError(f"{what}: expected a name, a .toml path or scenario data (dict), got "
                        f"{type(ref).__name__} {ref!r:.60}")
def _solver(c: dict[str, Any], where: str) -> tuple[Any, ...]:
    """A component's interface, rtol, atol and max_step, checked (None where not given)."""
    iface = c.get("interface")
    if iface is not None and iface not in ("cs", "me"):
        raise MdofError(f"{where}.interface: expected \"cs\" or \"me\", got {iface!r}")
    out: list[Any] = [iface]
    for key in SOLVER_KEYS[1:]:
        if c.get(key) is None:
            out.append(None)
            continue
        v = _number(c, key, where)
        lo, hi = TOLERANCES.get(key, (0.0, math.inf))
        if not (lo <= v <= hi and v > 0):
            rule = f"in [{lo:.3g}, {hi:g}]" if key in TOLERANCES else "> 0"
            raise MdofError(f"{where}.{key} must be {rule} (docs/master.md), got {v!r}")
        out.append(v)
    return tuple(out)


def load(ref: str | Path | dict[str, Any], overrides: list[str] | None = None) -> Scenario:
    """Load and resolve a scenario (name, path or raw dict) with ``--set`` overrides."""
    check_ref(ref)
    overrides = check_overrides(overrides)
    if isinstance(ref, dict):
        data, base, name = copy.deepcopy(ref), Path.cwd(), str(ref.get("name", "scenario"))
        schema.check(data, name)
        parent = data.pop("extends", None)
        if parent is not None:
            base_data = _read(parent)[0]
            base_data.pop("name", None)
            data = merge(base_data, data)
    else:
        data, base, name = _read(ref)
    parameter_sets.expand(data, base, name)  # [parameter_sets.X] file = ...: the file's values
    pending: dict[str, tuple[Any, str]] = {}  # delays of elements of vector connections
    for o in overrides or []:
        try:
            apply_override(data, o)
        except _Unfed as exc:
            pending[exc.input] = (exc.value, str(exc))
    schema.check(data, f"{name} (with --set)" if overrides else name)
    name = str(data.get("name", name))
    if not _RUN_NAME.match(name) or ".." in name:
        raise MdofError(f"{name!r}: invalid scenario name: letters, digits, '_', '-', '.' and "
                        "'+' only, not starting with '.' (it names the results folder)")
    where = name
    exp = data.get("experiment", {})
    start = _number(exp, "start", f"{where}: experiment", 0.0)
    stop = _number(exp, "stop", f"{where}: experiment", 10.0)
    step = _number(exp, "step", f"{where}: experiment", 0.001)
    if step <= 0:
        raise MdofError(f"{where}: experiment.step must be > 0, got {step}")
    if stop <= start:
        raise MdofError(f"{where}: experiment.stop ({stop}) must be > start ({start})")
    if step < MIN_STEP:
        raise MdofError(f"{where}: experiment.step {step:g} s is below {MIN_STEP:g} s: no model "
                        "here needs it, and its rates (1/step) overflow the analysis")
    if (stop - start) / step > MAX_STEPS:
        raise MdofError(f"{where}: experiment.stop - start = {stop - start:g} s is "
                        f"{(stop - start) / step:.3g} steps of {step:g} s, more than the "
                        f"{MAX_STEPS:g} a run can take")
    oi = exp.get("output_interval")
    if oi is not None:
        oi = _number(exp, "output_interval", f"{where}: experiment")
        if oi <= 0 or multiple_of(oi, step) is None:
            raise MdofError(f"{where}: experiment.output_interval {oi} is not a positive "
                            f"multiple of the step {step}")

    raw_comps = data.get("components", {})
    if not raw_comps:
        raise MdofError(f"{where}: no [components]")
    comps: dict[str, Component] = {}
    for cname, c in raw_comps.items():
        if not _NAME.match(cname) or cname in RESERVED:
            raise MdofError(f"{where}: invalid component name {cname!r}")
        if not isinstance(c, dict) or "fmu" not in c:
            raise MdofError(f"{where}: components.{cname}: missing 'fmu'")
        m = c.get("step_multiple", 1)
        if isinstance(m, float) and m.is_integer():
            m = int(m)
        if not isinstance(m, int) or isinstance(m, bool) or m < 1:
            raise MdofError(f"{where}: components.{cname}.step_multiple must be an integer "
                            f">= 1 (the step must divide the component's period), got {m!r}")
        comps[cname] = Component(cname, str(c["fmu"]), {}, m, *_solver(c, f"{where}: "
                                                                       f"components.{cname}"))
    # parameter sets first, then each component's own parameters (which win)
    for sname, s in data.get("parameter_sets", {}).items():
        if sname in comps or sname in RESERVED:
            raise MdofError(f"{where}: parameter set {sname!r} has the name of a component or "
                            "a reserved word: --set would be ambiguous; rename the set")
        targets = s.get("apply_to", [])
        if not targets:
            raise MdofError(f"{where}: parameter set {sname!r} reaches no component: give "
                            "apply_to = [\"COMPONENT\", ...] (in the scenario or in the set's "
                            "file)")
        for t in targets:
            if t not in comps:
                raise MdofError(f"{where}: parameter_sets.{sname}.apply_to: unknown component "
                                f"{t!r}")
            comps[t].parameters.update(s.get("values", {}))
    for cname, c in raw_comps.items():
        comps[cname].parameters.update(c.get("parameters", {}))
        period = c.get("period")
        if period is not None:
            m = multiple_of(float(period), step)
            if m is None or m < 1:
                raise MdofError(f"{where}: components.{cname}.period {period} s is not a "
                                f"multiple of the step {step} s")
            comps[cname].step_multiple = m
    for cname, comp in comps.items():  # the structure set's two damping models do not mix
        why = damping_conflict(comp.parameters)
        if why:
            raise MdofError(f"{where}: components.{cname}: {why}")
        for k, v in comp.parameters.items():  # the hosts' rule, for analyze and export-ssp too
            if isinstance(v, float) and not math.isfinite(v):
                raise MdofError(f"{where}: components.{cname}.parameters: {cname}.{k} = {v}: a "
                                "parameter must be a finite number")
    n_steps = multiple_of(stop - start, step)
    if n_steps is None or n_steps < 1:
        raise MdofError(f"{where}: experiment: stop - start = {stop - start:g} s must be a whole "
                        f"number (>= 1) of steps of {step:g} s" + (
                            " (the step is longer than the run)" if step > stop - start else ""))
    for c in comps.values():
        if n_steps % c.step_multiple:
            raise MdofError(f"{where}: components.{c.name} steps every {c.step_multiple} steps "
                            f"({c.step_multiple * step:g} s), so its last step would pass stop = "
                            f"{stop:g} s: the run ({n_steps} steps) must be a multiple of its "
                            "step multiple")

    conns = _connections(data.get("connections", []), comps, base, step, where, pending)
    seen: dict[str, str] = {}
    for c in conns:
        key = f"{c.dst}.{c.dst_var}"
        if key in seen:
            raise MdofError(f"{where}: input {key} is fed twice ({seen[key]} and "
                            f"{c.src}.{c.src_var})")
        seen[key] = f"{c.src}.{c.src_var}"

    rec = data.get("record", {})
    variables = rec.get("variables") if isinstance(rec, dict) else rec
    guard = data.get("guard", {})
    bounds = {str(k): float(v) for k, v in guard.get("bounds", {}).items()}
    return Scenario(
        name=name, description=str(data.get("description", "")),
        components=comps, connections=conns, start=start, stop=stop, step=step,
        output_interval=oi, record=list(variables) if variables else None,
        bound=_number(guard, "bound", f"{where}: guard", 1e9), bounds=bounds,
        base_dir=base, source=data)
