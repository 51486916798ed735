"""``mdof build --native``: FMI 2.0 and FMI 3.0 co-simulation FMUs that need only libc and libm.

Every core's :meth:`~fmu_kit.ports.Core.describe` (its equations at the exported parameters and
step as a block graph, :mod:`fmu_kit.description`) is serialized into a generated C file
``model_data.c``: block records, signal indices, a parameter pool (matrices, clamp bounds,
scales, sample periods) and the constant data (record tables, pre-drawn noise), every double
as a C99 hexadecimal literal (exact). One generic runtime (``native/mdof_runtime.c``, plain
C99) executes it with one FMI 2 (``native/fmi2.c``) and one FMI 3 (``native/fmi3.c``)
plumbing; each of those is the one translation unit of its FMU (it includes the runtime and
the data), so only the FMI functions are exported and ``FMI2_FUNCTION_PREFIX`` /
``FMI3_FUNCTION_PREFIX`` let several FMUs link into one program.

What a parameter may change in the runtime is found by probing the core: it is described again
at other values of that parameter; when the block structure and the constant data stay the
same and every changed pool entry (and calculated parameter) is the parameter itself, its
negative or proportional to it, those are its rules (``docs/native.md``, "What is tunable").
Anything else needs the Python design step and is fixed at export.

The interface (names, causality, units, descriptions, value references, FMI 3 arrays) is the
pythonfmu twin's modelDescription with the exported parameter values as start values. Each FMU
carries its sources and a reference result of its default experiment computed by the twin.
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
import os
import shutil
import tempfile
import warnings
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from xml.etree.ElementTree import Element, SubElement, fromstring, indent, tostring

import fmpy
import numpy as np

from fmu_kit.description import (
    Clamp,
    DelayLine,
    Description,
    Lti,
    NotDescribable,
    Sampled,
    Sequence,
    Table,
    Trip,
    _order,
)
from fmu_kit.fmi3_vars import fmi3_variables
from fmu_kit.ports import Core
from orchestrator import ccompile, paths
from orchestrator.errors import MdofError
from orchestrator.export import fmi2, fmi3
from orchestrator.export.model_description import content_guid
from orchestrator.export.models import select_cores
from orchestrator.host.archive import write_archive
from orchestrator.version import __version__

SOURCES = Path(__file__).resolve().parent / "native"
RUNTIME = ("mdof_runtime.h", "mdof_runtime.c")
FLAGS = ("-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O2", "-fPIC", "-shared",
         "-fvisibility=default")
MINGW = "x86_64-w64-mingw32-gcc"
CODES = {Lti: 1, Clamp: 2, Table: 3, Sequence: 4, DelayLine: 5, Trip: 6, Sampled: 7}
CAUSALITY = {"parameter": 1, "calculatedParameter": 2, "input": 3, "output": 4}
TYPES = {"Real": 1, "Integer": 2, "Boolean": 3, "String": 4}
SET, NEG, RATIO = 1, 2, 3
FIXED, NO_ZERO, NO_NEGATIVE = 1, 2, 4
REFERENCE = "documentation/reference.csv"
KEY_MEMBER = "documentation/export.txt"


def native_dir() -> Path:
    """Default output folder: ``fmus/native`` (FMI 2) and ``fmus/native/fmi3`` (FMI 3)."""
    return paths.fmu_dir() / "native"


# -- the description as flat arrays ------------------------------------------------------------
@dataclass
class Flat:
    """A description serialized: C block records, index lists, parameter pool, constant data."""

    blocks: list[dict[str, Any]] = field(default_factory=list)
    ints: list[int] = field(default_factory=list)
    pool: list[float] = field(default_factory=list)
    pool_names: list[str] = field(default_factory=list)
    big: list[np.ndarray] = field(default_factory=list)
    signals: dict[str, int] = field(default_factory=dict)
    n_states: int = 0
    n_top: int = 0
    scratch: int = 1
    h: float = 0.0
    start: float = 0.0

    @property
    def big_size(self) -> int:
        return sum(a.size for a in self.big)

    def structure(self) -> tuple:
        """Everything but the pool values and the constant data."""
        recs = tuple(tuple(sorted((k, str(v)) for k, v in b.items())) for b in self.blocks)
        return (recs, tuple(self.ints), len(self.pool), tuple(self.signals.items()),
                self.n_states, self.n_top, tuple(a.size for a in self.big), self.h)

    def same_data(self, other: Flat) -> bool:
        return all(np.array_equal(a, b) for a, b in zip(self.big, other.big, strict=True))


def _signal(flat: Flat, name: str) -> int:
    return flat.signals.setdefault(name, len(flat.signals))


def _ilist(flat: Flat, names: Iterable[str]) -> int:
    off = len(flat.ints)
    flat.ints.extend(_signal(flat, n) for n in names)
    return off


def _put(flat: Flat, name: str, values: Any) -> int:
    a = np.asarray(values, dtype=np.float64)
    off = len(flat.pool)
    flat.pool.extend(float(v) for v in a.ravel())
    if a.ndim == 2:
        flat.pool_names += [f"{name}[{i + 1},{j + 1}]" for i in range(a.shape[0])
                            for j in range(a.shape[1])]
    else:
        flat.pool_names += [f"{name}[{i + 1}]" for i in range(a.size)] if a.ndim else [name]
    return off


def _big(flat: Flat, values: Any) -> int:
    off = flat.big_size
    flat.big.append(np.ascontiguousarray(values, dtype=np.float64).ravel())
    return off


def flatten(desc: Description) -> Flat:
    """Serialize ``desc``: top-level blocks in evaluation order, then each Sampled block's inner
    blocks (their signals renamed ``<sampled>/<signal>``)."""
    flat = Flat(h=float(desc.h), start=float(desc.start))
    for n in desc.inputs:
        _signal(flat, n)
    pending: list[tuple[int, Sampled]] = []

    def emit(b: Any, pre: str) -> None:
        rec: dict[str, Any] = {"type": CODES[type(b)], "n_in": len(b.inputs),
                               "in": _ilist(flat, [pre + s for s in b.inputs]),
                               "n_out": len(b.outputs),
                               "out": _ilist(flat, [pre + s for s in b.outputs]), "n": 0,
                               "first": 0, "in2": 0, "out2": 0, "s": flat.n_states,
                               "p": [0] * 5, "big": [0, 0], "name": pre + b.name, "message": ""}
        nm = pre + b.name
        if isinstance(b, Lti):
            nx = b.x0.size
            rec["n"] = nx
            rec["p"] = [_put(flat, f"{nm}.A", b.A), _put(flat, f"{nm}.B", b.B),
                        _put(flat, f"{nm}.C", b.C), _put(flat, f"{nm}.D", b.D),
                        _put(flat, f"{nm}.x0", b.x0)]
            flat.n_states += nx
            flat.scratch = max(flat.scratch, nx, len(b.outputs))
        elif isinstance(b, Clamp):
            rec["p"][:2] = [_put(flat, f"{nm}.lo", b.lo), _put(flat, f"{nm}.hi", b.hi)]
        elif isinstance(b, Table):
            rec["n"] = b.times.size
            rec["p"][:2] = [_put(flat, f"{nm}.scale", float(b.scale)),
                            _put(flat, f"{nm}.time_scale", float(b.time_scale))]
            rec["big"] = [_big(flat, b.times), _big(flat, b.values)]
        elif isinstance(b, Sequence):
            rec["n"] = b.values.shape[0]
            rec["p"][0] = _put(flat, f"{nm}.scale", b.scale)
            rec["big"][0] = _big(flat, b.values)
        elif isinstance(b, DelayLine):
            rec["n"] = b.n
            rec["p"][0] = _put(flat, f"{nm}.init", b.init)
            flat.n_states += b.n
        elif isinstance(b, Trip):
            rec["p"][0] = _put(flat, f"{nm}.threshold", float(b.threshold))
            rec["message"] = f"|{b.input}| beyond the threshold: {b.message}"
        elif isinstance(b, Sampled):
            rec["p"][:3] = [_put(flat, f"{nm}.period", float(b.period)),
                            _put(flat, f"{nm}.start", float(b.start)),
                            _put(flat, f"{nm}.y0", b.y0)]
            flat.n_states += 1 + len(b.outputs)
            pending.append((len(flat.blocks), b))
        flat.blocks.append(rec)

    for b in _order(desc.blocks, desc.inputs, desc.model):
        emit(b, "")
    flat.n_top = len(flat.blocks)
    while pending:
        idx, b = pending.pop(0)
        pre = f"{b.name}/"
        rec = flat.blocks[idx]
        inner = _order(b.blocks, b.inputs, f"{desc.model}/{b.name}")
        rec["first"], rec["n"] = len(flat.blocks), len(inner)
        rec["in2"] = _ilist(flat, [pre + s for s in b.inputs])
        rec["out2"] = _ilist(flat, [pre + s for s in b.outputs])
        for ib in inner:
            emit(ib, pre)
    missing = [o for o in desc.outputs if o not in flat.signals]
    if missing:
        raise NotDescribable(desc.model, f"outputs {missing} produced by no block")
    return flat


# -- an export: a core at its parameters, and what the runtime may change --------------------
@dataclass
class Rule:
    port: int
    kind: int
    target: int  # pool index, or -1 - port index of a calculated parameter
    zero_inf: bool
    v0: float
    p0: float


@dataclass
class Export:
    """A core described at ``params`` for the step ``h``: what one native FMU holds."""

    core: type[Core]
    params: dict[str, Any]
    h: float
    start: float
    stop: float
    desc: Description
    flat: Flat
    calc: dict[str, Any]
    flags: dict[str, int]
    rules: list[Rule]
    reexport: str
    shown: dict[str, str] = field(default_factory=dict)  # String values as written

    def value(self, name: str) -> Any:
        """A parameter's exported value as the FMU declares it."""
        return self.shown.get(name, self.params[name])

    @property
    def model(self) -> str:
        return self.core.MODEL


def _describe(core: type[Core], params: dict[str, Any], h: float, start: float,
              stop: float) -> tuple[Description, Flat, dict[str, Any]]:
    inst = core(dict(params), start_time=start)
    desc = inst.describe(h, stop)
    return desc, flatten(desc), inst.calculated()


def _close(v: float, want: float) -> bool:
    if v == want:
        return True
    if not (math.isfinite(v) and math.isfinite(want)):
        return False
    return abs(v - want) <= 1e-12 * max(abs(v), abs(want))


def _probe_values(p0: Any, typ: str) -> list[Any]:
    if typ == "Boolean":
        return [not p0]
    if typ == "Integer":
        return [int(p0) + 1, int(p0) + 2]
    p0 = float(p0)
    return [p0 * 1.5 + 0.25, p0 * 0.75 + 0.125] if p0 != 0 else [0.5, 0.25]


def _probe(core: type[Core], params: dict[str, Any], h: float, start: float, stop: float,
           base: Flat, calc0: dict[str, Any]) -> tuple[dict[str, int], list[Rule]]:
    """Flags of every parameter and the rules of the tunable ones (module docstring)."""
    ports = core.ports()
    index = {p.name: i for i, p in enumerate(ports)}
    calc_names = [p.name for p in ports if p.causality == "calculatedParameter"]
    flags: dict[str, int] = {}
    rules: list[Rule] = []

    def run_many(changes: dict[str, Any]) -> tuple[Flat, dict[str, Any]] | None:
        try:
            with warnings.catch_warnings(), np.errstate(all="ignore"):
                warnings.simplefilter("ignore")
                _, f, c = _describe(core, {**params, **changes}, h, start, stop)
        except Exception:
            return None
        if f.structure() != base.structure() or not f.same_data(base):
            return None
        return f, c

    def run(name: str, q: Any) -> tuple[Flat, dict[str, Any]] | None:
        return run_many({name: q})

    def values(f: Flat, c: dict[str, Any]) -> list[float]:
        return [*f.pool, *(float(c[n]) for n in calc_names)]

    v_base = values(base, calc0)
    for p in ports:
        if p.causality != "parameter":
            continue
        p0 = params[p.name]
        if p.type == "String":
            flags[p.name] = FIXED
            continue
        probes = []
        for q in _probe_values(p0, p.type):
            r = run(p.name, q)
            if r is None:
                break
            probes.append((float(q), values(*r)))
        else:
            found = _rules_of(index[p.name], float(p0), v_base, probes, len(base.pool),
                              [index[n] for n in calc_names])
            if found is not None:
                flag = 0
                if p.type == "Real" and float(p0) != 0:
                    zero = run(p.name, 0.0)
                    vz = values(*zero) if zero is not None else None
                    if vz is None or not all(_at_zero(r, vz[_slot(r, len(base.pool), calc_names,
                                                                   index)]) for r in found):
                        flag |= NO_ZERO
                    if run(p.name, -abs(float(p0))) is None:
                        flag |= NO_NEGATIVE
                elif p.type == "Real" and run(p.name, -0.5) is None:
                    flag |= NO_NEGATIVE
                flags[p.name] = flag
                rules += found
                continue
        flags[p.name] = FIXED
    # parameters interact (trip_on_limit acts only with a stroke limit): change every tunable
    # one at once and check that the rules still predict the description; if not, the
    # parameters without rules are fixed, then all
    for attempt in range(2):
        tunable = [p for p in ports if p.causality == "parameter" and not flags[p.name] & FIXED]
        if not tunable or _joint_ok(run_many, values, tunable, params, rules, v_base,
                                    len(base.pool), calc_names, index):
            break
        with_rules = {r.port for r in rules}
        for p in tunable:
            if attempt == 1 or index[p.name] not in with_rules:
                flags[p.name] = FIXED
        rules = [r for r in rules if not flags[ports[r.port].name] & FIXED]
    return flags, rules


def _rule_value(r: Rule, q: float) -> float:
    if r.kind == RATIO:
        return r.v0 * q / r.p0
    if r.zero_inf and q == 0:
        return -math.inf if r.kind == NEG else math.inf
    return -q if r.kind == NEG else q


def _joint_ok(run_many: Any, values: Any, tunable: list, params: dict[str, Any],
              rules: list[Rule], v_base: list[float], n_pool: int, calc_names: list[str],
              index: dict[str, int]) -> bool:
    changes = {p.name: _probe_values(params[p.name], p.type)[0] for p in tunable}
    r = run_many(changes)
    if r is None:
        return False
    got = values(*r)
    want = list(v_base)
    names = [p.name for p in tunable]
    for rule in rules:
        q = float(changes[names[[index[n] for n in names].index(rule.port)]])
        want[_slot(rule, n_pool, calc_names, index)] = _rule_value(rule, q)
    return all(_close(g, w) for g, w in zip(got, want, strict=True))


def _at_zero(r: Rule, v: float) -> bool:
    return _close(v, _rule_value(r, 0.0))


def _slot(r: Rule, n_pool: int, calc_names: list[str], index: dict[str, int]) -> int:
    if r.target >= 0:
        return r.target
    port = -1 - r.target
    return n_pool + [index[n] for n in calc_names].index(port)


def _rules_of(port: int, p0: float, v0: list[float], probes: list[tuple[float, list[float]]],
              n_pool: int, calc_ports: list[int]) -> list[Rule] | None:
    """The rules that explain every probe and the exported value, or None."""
    changed = [i for i in range(len(v0)) if any(v[i] != v0[i] for _, v in probes)]
    out = []
    for i in changed:
        target = i if i < n_pool else -1 - calc_ports[i - n_pool]
        for kind, zero_inf in ((SET, False), (NEG, False), (SET, True), (NEG, True),
                               (RATIO, False)):
            if kind == RATIO and (p0 == 0 or not math.isfinite(v0[i]) or v0[i] == 0):
                continue
            r = Rule(port, kind, target, zero_inf, v0[i], p0)
            if _close(v0[i], _rule_value(r, p0)) and all(_close(v[i], _rule_value(r, q))
                                                         for q, v in probes):
                out.append(r)
                break
        else:
            return None
    return out


def make_export(core: type[Core], params: dict[str, Any] | None = None, h: float | None = None,
                start: float | None = None, stop: float | None = None,
                reexport: str | None = None) -> Export:
    """Describe ``core`` at ``params`` (default: its defaults) for the step ``h`` (default: its
    default experiment's) and find what the runtime may change.

    Raises
    ------
    MdofError
        The core uses an element the runtime cannot express (naming the component and the
        element), or refuses the parameters.
    """
    if core.NOT_NATIVE:
        raise MdofError(f"--native: {core.MODEL} cannot be a native FMU: {core.NOT_NATIVE}")
    t0, t1, h0 = core.DEFAULT_EXPERIMENT
    h = float(h0 if h is None else h)
    start = float(t0 if start is None else start)
    stop = float(t1 if stop is None else stop)
    full = {p.name: p.start for p in core.ports() if p.causality == "parameter"}
    for k, v in (params or {}).items():
        if k not in full:
            raise MdofError(f"{core.MODEL}: unknown parameter {k!r}")
        full[k] = v
    try:
        desc, flat, calc = _describe(core, full, h, start, stop)
    except NotDescribable as exc:
        raise MdofError(f"--native: component {core.MODEL}: {exc.element} (the native runtime "
                        "cannot express it; use the pythonfmu FMU)") from None
    except (ValueError, KeyError, TypeError) as exc:
        raise MdofError(f"--native: {core.MODEL}: {exc}") from None
    flags, rules = _probe(core, full, h, start, stop, flat, calc)
    ex = Export(core, full, h, start, stop, desc, flat, calc, flags, rules,
                reexport or "mdof build --native --scenario SCENARIO")
    # a String naming a file is shown by its file name: the data is in the FMU, and the
    # archive holds no absolute path (the runtime compares file names)
    for p in core.ports():
        if p.type == "String" and p.causality == "parameter":
            v = str(full[p.name])
            if ("/" in v or "\\" in v) and Path(v).is_file():
                ex.shown[p.name] = Path(v).name
    return ex


# -- generated C ------------------------------------------------------------------------------
def _c_double(v: float) -> str:
    if math.isnan(v):
        return "NAN"
    if math.isinf(v):
        return "INFINITY" if v > 0 else "-INFINITY"
    return float(v).hex()


def _c_string(s: str) -> str:
    out = s.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
    return f'"{out}"'


def _array(ctype: str, name: str, items: list[str], per_line: int = 4) -> str:
    if not items:
        items = ["0"] if ctype in ("double", "int") else ["{0}"]
    lines = [", ".join(items[i:i + per_line]) for i in range(0, len(items), per_line)]
    return f"static const {ctype} {name}[{len(items)}] = {{\n    " + ",\n    ".join(lines) + \
        "\n};\n"


def model_data(ex: Export, token: str) -> str:
    """The generated ``model_data.c`` of ``ex``."""
    f = ex.flat
    ports = ex.core.ports()
    blocks = []
    for b in f.blocks:
        blocks.append("{" + ", ".join(str(b[k]) for k in ("type", "n_in", "in", "n_out", "out", "n",
                                                          "first", "in2", "out2", "s"))
                      + ", {" + ", ".join(map(str, b["p"])) + "}, {"
                      + ", ".join(map(str, b["big"])) + "}, "
                      + _c_string(b["name"]) + ", " + _c_string(b["message"]) + "}")
    port_items = []
    for p in ports:
        if p.causality == "parameter":
            value = ex.value(p.name)
        elif p.causality == "calculatedParameter":
            value = ex.calc[p.name]
        else:
            value = p.start
        sig = f.signals.get(p.name, -1) if p.causality in ("input", "output") else -1
        num = 0.0 if p.type == "String" else float(value)
        s = str(value) if p.type == "String" else ""
        port_items.append(f"{{{_c_string(p.name)}, {CAUSALITY[p.causality]}, {TYPES[p.type]}, "
                          f"{sig}, {_c_double(num)}, {_c_string(s)}, "
                          f"{ex.flags.get(p.name, 0)}}}")
    rules = [f"{{{r.port}, {r.kind}, {r.target}, {int(r.zero_inf)}, {_c_double(r.v0)}, "
             f"{_c_double(r.p0)}}}" for r in ex.rules]
    vars3 = [f"{{{_c_string(v.name)}, {v.index[0]}, {v.size}}}" for v in fmi3_variables(ports)]
    big = np.concatenate(f.big) if f.big else np.zeros(0)
    head = (f"/* {ex.model}: the description of {ex.core.__module__}.{ex.core.__name__} at the "
            f"exported parameters, step h = {ex.h!r} s (generated by mdof build --native; the "
            "format: docs/native.md). */\n\n")
    model = (f"static const mdof_model MDOF_MODEL = {{\n    {_c_string(ex.model)}, {_c_string(token)}, "
             f"{_c_string(ex.reexport)},\n    {_c_double(ex.h)}, {_c_double(ex.start)}, "
             f"{_c_double(ex.stop)},\n    {len(f.blocks)}, {f.n_top}, {len(f.signals)}, "
             f"{f.n_states}, {f.scratch},\n    blocks_, ints_, {len(f.pool)}, pool_, big_,\n    "
             f"{len(ports)}, ports_, {len(ex.rules)}, rules_, {len(vars3)}, vars3_}};\n")
    return (head
            + _array("mdof_block", "blocks_", blocks, 1)
            + _array("int", "ints_", [str(i) for i in f.ints], 16)
            + _array("double", "pool_", [_c_double(v) for v in f.pool])
            + _array("double", "big_", [_c_double(v) for v in big.tolist()])
            + _array("mdof_port", "ports_", port_items, 1)
            + _array("mdof_rule", "rules_", rules, 1)
            + _array("mdof_var3", "vars3_", vars3, 1)
            + "\n" + model)


def build_description3(model: str) -> str:
    return ('<?xml version="1.0" encoding="UTF-8"?>\n'
            '<fmiBuildDescription fmiVersion="3.0">\n'
            f'  <BuildConfiguration modelIdentifier="{model}">\n'
            '    <SourceFileSet language="C99">\n'
            '      <SourceFile name="fmi3.c"/>\n'
            '    </SourceFileSet>\n'
            '  </BuildConfiguration>\n'
            '</fmiBuildDescription>\n')


# -- modelDescriptions: the twin's, with the exported values and honest capabilities -----------
def _tool() -> str:
    return f"mdof-active-control {__version__} (mdof build --native: C99 runtime, libc and libm)"


def _experiment(root: Element, ex: Export) -> None:
    de = root.find("DefaultExperiment")
    de.attrib.update({"startTime": repr(ex.start), "stopTime": repr(ex.stop),
                      "stepSize": repr(ex.h)})


def _description_note(ex: Export) -> str:
    return (f"{ex.core.DESCRIPTION} (native: discretized for h = {ex.h!r} s; communication "
            "steps must be integer multiples)")


def md2(ex: Export, guid: str) -> bytes:
    root = fromstring(fmi2.model_description(ex.core, guid))
    root.set("generationTool", _tool())
    root.set("description", _description_note(ex))
    cs = root.find("CoSimulation")
    cs.attrib.update({"canHandleVariableCommunicationStepSize": "false",
                      "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true",
                      "canNotUseMemoryManagementFunctions": "true",
                      "providesDirectionalDerivative": "false"})
    sf = SubElement(cs, "SourceFiles")
    SubElement(sf, "File", {"name": "fmi2.c"})
    _experiment(root, ex)
    ports = {p.name: p for p in ex.core.ports()}
    for sv in root.find("ModelVariables"):
        p = ports[sv.get("name")]
        if p.causality == "parameter":
            sv[0].set("start", _fmt(ex.value(p.name), p.type))
    indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="utf-8") + b"\n"


def md3(ex: Export, token: str) -> bytes:
    root = fromstring(fmi3.model_description3(ex.core, token))
    root.set("generationTool", _tool())
    root.set("description", _description_note(ex))
    cs = root.find("CoSimulation")
    cs.attrib.update({"canHandleVariableCommunicationStepSize": "false",
                      "fixedInternalStepSize": repr(ex.h), "canGetAndSetFMUState": "true",
                      "canSerializeFMUState": "true"})
    _experiment(root, ex)
    ports = ex.core.ports()
    for el, v in zip(list(root.find("ModelVariables"))[1:], fmi3_variables(ports), strict=True):
        p = v.first
        if p.causality != "parameter":
            continue
        vals = [ex.value(q.name) for q in v.ports]
        if p.type == "String":
            el.find("Start").set("value", str(vals[0]))
        else:
            el.set("start", " ".join(_fmt(x, p.type) for x in vals))
    indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="utf-8") + b"\n"


def _fmt(v: Any, typ: str) -> str:
    if typ == "Real":
        return f"{float(v):.17g}"
    if typ == "Boolean":
        return "true" if v else "false"
    return str(int(v)) if typ == "Integer" else str(v)


# -- compiling ---------------------------------------------------------------------------------
def fmi_headers() -> Path:
    return Path(fmpy.__file__).parent / "c-code"


def _cache_dir() -> Path:
    return ccompile.cache_dir() / "native"


def compilers() -> dict[str, str]:
    """platform folder (FMI 2 name) -> C compiler found on this machine."""
    out = {}
    cc = ccompile.c_compiler()
    if cc:
        out["linux64"] = cc
    mingw = shutil.which(MINGW)
    if mingw:
        out["win64"] = mingw
    return out


def compile_sources(sources: dict[str, bytes], main: str, platform: str, cc: str) -> bytes:
    """Compile ``main`` (with the other ``sources`` beside it) to a shared library; cached by the
    hash of the sources, compiler, flags and FMI headers."""
    ext = ".dll" if platform == "win64" else ".so"
    flags = [*FLAGS] if platform == "linux64" else [f for f in FLAGS if f != "-fPIC"] + [
        "-static-libgcc"]
    headers = [h.read_bytes() for h in sorted(fmi_headers().glob("fmi[23]*.h"))]
    lib = ccompile.shared_library(sources, main, cc, flags, "native", ext=ext,
                                  includes=[fmi_headers()], libs=["-lm"], key_extra=headers)
    return lib.read_bytes()


# -- the reference result, by the pythonfmu twin ---------------------------------------------
def twin_reference(ex: Export) -> bytes:
    """The default experiment of the pythonfmu twin at the exported parameters (inputs at their
    start values), as CSV: time, then every output; ends early where the twin refuses a step."""
    from orchestrator.host.archive import load
    from orchestrator.host.fmi2 import Instance2

    twin = paths.fmu_dir() / f"{ex.model}.fmu"
    guid, _ = fmi2.fmu_contents(ex.core)
    key = hashlib.sha256(repr((guid, sorted((k, repr(v)) for k, v in ex.params.items()),
                               ex.h, ex.start, ex.stop)).encode()).hexdigest()[:24]
    cached = _cache_dir() / f"reference-{ex.model}-{key}.csv"
    if cached.is_file():
        return cached.read_bytes()
    from orchestrator.host.archive import md_attribute

    if md_attribute(twin, "guid") != guid:
        fmi2.build_fmu(ex.core, paths.fmu_dir())
    inst = Instance2(f"twin_{ex.model}", load(twin))
    try:
        for name, value in ex.params.items():
            p = inst.vars[name]
            if value != p.start:
                inst.set_parameter(name, value, f"{ex.model} reference")
        inst.enter_initialization(ex.start)
        inst.exit_initialization()
        import ctypes

        outs = [v for v in inst.vars.values() if v.causality == "output" and v.type == "Real"]
        n = len(outs)
        vrs = (ctypes.c_uint * max(n, 1))(*[v.vr for v in outs])
        buf = (ctypes.c_double * max(n, 1))()
        steps = int(round((ex.stop - ex.start) / ex.h))
        text = io.StringIO()
        w = csv.writer(text, lineterminator="\n")
        w.writerow(["time", *[v.name for v in outs]])
        for k in range(steps + 1):
            t = ex.start + k * ex.h
            if n and inst.get_real(inst.c, vrs, n, buf) > 1:
                break
            w.writerow([repr(t), *[repr(float(x)) for x in buf[:n]]])
            if k == steps or inst.do_step(inst.c, t, ex.h) > 1:
                break
    finally:
        inst.free()
    data = text.getvalue().encode()
    cached.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=cached.parent, suffix=".csv")
    os.close(fd)
    Path(tmp).write_bytes(data)
    os.replace(tmp, cached)
    return data


# -- the FMUs -----------------------------------------------------------------------------------
def _runtime_sources() -> dict[str, bytes]:
    return {name: (SOURCES / name).read_bytes() for name in RUNTIME}


def native_contents(ex: Export, version: int) -> tuple[str, dict[str, bytes]]:
    """(GUID / instantiation token, archive members) of the FMI ``version`` native FMU."""
    main = f"fmi{version}.c"
    src = {**_runtime_sources(), main: (SOURCES / main).read_bytes()}
    ref = twin_reference(ex)
    md = md2 if version == 2 else md3
    placeholder = {**{f"sources/{k}": v for k, v in src.items()},
                   "sources/model_data.c": model_data(ex, "{token}").encode(), REFERENCE: ref}
    token = content_guid(md(ex, "{token}"), placeholder)
    src["model_data.c"] = model_data(ex, token).encode()
    files: dict[str, bytes] = {f"sources/{k}": v for k, v in src.items()}
    if version == 3:
        files["sources/buildDescription.xml"] = build_description3(ex.model).encode()
    files[REFERENCE] = ref
    files[KEY_MEMBER] = (f"export key {export_key(ex.core, ex.params, ex.h, ex.start, ex.stop)}\n"
                         f"re-export: {ex.reexport}\n").encode()
    plat = {"linux64": "x86_64-linux", "win64": "x86_64-windows"}
    for platform, cc in compilers().items():
        lib = compile_sources(src, main, platform, cc)
        folder = platform if version == 2 else plat[platform]
        files[f"binaries/{folder}/{ex.model}{'.dll' if platform == 'win64' else '.so'}"] = lib
    if "binaries/linux64/" not in "".join(files) and version == 2 or \
            version == 3 and "binaries/x86_64-linux/" not in "".join(files):
        raise MdofError("--native needs a C compiler (gcc or $CC)")
    files["modelDescription.xml"] = md(ex, token)
    return token, files


def build_native(ex: Export, dest2: Path, dest3: Path) -> tuple[Path, Path]:
    """Write the FMI 2 and FMI 3 native FMUs of ``ex`` into ``dest2`` / ``dest3``."""
    out2 = write_archive(native_contents(ex, 2)[1], dest2 / f"{ex.model}.fmu")
    out3 = write_archive(native_contents(ex, 3)[1], dest3 / f"{ex.model}.fmu")
    return out2, out3


def build_all_native(dest: Path | None = None, only: Iterable[str] | None = None) -> list[Path]:
    """Every core at its defaults and default step: ``dest``/<Name>.fmu (FMI 2) and
    ``dest``/fmi3/<Name>.fmu (FMI 3); default ``dest`` fmus/native."""
    dest = Path(dest) if dest else native_dir()
    out: list[Path] = []
    for core in select_cores(only):
        if core.NOT_NATIVE and not only:  # named explicitly: refused by make_export
            continue
        out += ensure_native(core, None, None, None, None, dest / f"{core.MODEL}.fmu",
                             dest / "fmi3" / f"{core.MODEL}.fmu",
                             "mdof build --native --scenario SCENARIO (or mdof run --native)")
    return out


def export_key(core: type[Core], params: dict[str, Any], h: float, start: float,
               stop: float) -> str:
    """What an export depends on: the core's carried sources, the runtime and this builder,
    the parameters (a file parameter by its content), the step and the experiment."""
    from orchestrator.export.closure import carried_files

    d = hashlib.sha256(repr((core.MODEL, h, start, stop)).encode())
    for rel, f in carried_files([core.__module__]):
        d.update(rel.encode() + b"\0" + f.read_bytes())
    for f in sorted(SOURCES.iterdir()):
        d.update(f.name.encode() + b"\0" + f.read_bytes())
    d.update(Path(__file__).read_bytes())
    for k in sorted(params):
        v = params[k]
        d.update(f"{k}={v!r}".encode())
        if isinstance(v, str) and ("/" in v or "\\" in v) and Path(v).is_file():
            d.update(Path(v).read_bytes())
    return d.hexdigest()[:24]


def _key_of(fmu: Path) -> str | None:
    import zipfile

    try:
        with zipfile.ZipFile(fmu) as z:
            return z.read(KEY_MEMBER).decode().split()[2]
    except (OSError, KeyError, IndexError, zipfile.BadZipFile):
        return None


def ensure_native(core: type[Core], params: dict[str, Any] | None, h: float | None,
                  start: float | None, stop: float | None, out2: Path, out3: Path,
                  reexport: str | None = None) -> tuple[Path, Path]:
    """The FMI 2 and FMI 3 native FMUs ``out2`` / ``out3`` of ``core`` at these parameters,
    built unless they exist with the same export key."""
    t0, t1, h0 = core.DEFAULT_EXPERIMENT
    h, start, stop = (float(h0 if h is None else h), float(t0 if start is None else start),
                      float(t1 if stop is None else stop))
    full = {p.name: p.start for p in core.ports() if p.causality == "parameter"}
    full.update(params or {})
    key = export_key(core, full, h, start, stop)
    if _key_of(out2) == key and _key_of(out3) == key:
        return out2, out3
    ex = make_export(core, params, h, start, stop, reexport)
    return (write_archive(native_contents(ex, 2)[1], out2),
            write_archive(native_contents(ex, 3)[1], out3))
