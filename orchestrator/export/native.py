"""``mdof build --native``: FMI 2.0 and FMI 3.0 co-simulation FMUs that need only libc and libm.

Every core's :meth:`~fmu_kit.ports.Core.describe` (its equations at the exported parameters and
step as a block graph, :mod:`fmu_kit.description`) is flattened (:func:`flatten`: block records,
signal indices, a parameter pool of matrices, clamp bounds, scales and sample periods, and the
constant data of records and pre-drawn noise) and written as a **description file**
(:mod:`orchestrator.export.description_file`, every double exact). One generic runtime
(``native/mdof_runtime.c`` and the file reader ``native/mdof_data.c``, plain C99) executes it
with one FMI 2 (``native/fmi2.c``) and one FMI 3 (``native/fmi3.c``) plumbing: the binary is the
same for every model (compiled once per FMI version and platform, cached) and the model is
``resources/description.txt``; the String parameter ``description_file`` names another one.
So a design point is data: :func:`step_fmus` gives the one FMU of a model at a step and
:func:`point_file` a point's description file, in milliseconds and without a compile.

What a parameter may change in the runtime is found by probing the core: it is described again
at other values of that parameter; when the block structure and the constant data stay the
same and every changed pool entry (and calculated parameter) is the parameter itself, its
negative or proportional to it, those are its rules (``docs/native.md``, "What is tunable").
Anything else needs the Python design step: a new description.

The interface (names, causality, units, descriptions, value references, FMI 3 arrays) is the
pythonfmu twin's modelDescription with the exported parameter values as start values, plus
``description_file``. A full build (``mdof build --native``) carries the sources, the win64
binary where mingw is installed (left out, with a warning, when it fails to compile) and a
reference result of its default experiment computed by the twin. This machine's binaries are
named by its architecture (:func:`host_target`).
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
import os
import platform
import shutil
import sys
import threading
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
from orchestrator.export import description_file, fmi2, fmi3
from orchestrator.export.description_file import (
    DEFAULT_FILE,
    Stated,
    description_text,
    interface,
    stated,
    with_token,
)
from orchestrator.export.model_description import content_guid
from orchestrator.export.models import all_cores, select_cores
from orchestrator.files import content_digest
from orchestrator.host.archive import md_attribute, write_archive
from orchestrator.version import __version__

SOURCES = Path(__file__).resolve().parent / "native"
RUNTIME = ("mdof_runtime.h", "mdof_runtime.c", "mdof_data.c")
FILE_PARAMETER = "description_file"
DESCRIPTION = f"resources/{DEFAULT_FILE}"
# -ffp-contract=off: no fused multiply-add on any target or compiler (clang contracts by
# default), so a binary computes the bits of the C source on every host (docs/native.md)
FLAGS = ("-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O2", "-ffp-contract=off",
         "-fPIC", "-shared", "-fvisibility=default")
MINGW = "x86_64-w64-mingw32-gcc"
CODES = {Lti: 1, Clamp: 2, Table: 3, Sequence: 4, DelayLine: 5, Trip: 6, Sampled: 7}
SET, NEG, RATIO = 1, 2, 3
FIXED, NO_ZERO, NO_NEGATIVE = 1, 2, 4
REFERENCE = "documentation/reference.csv"
KEY_MEMBER = "documentation/export.txt"
CODE_LINE = "code "  # KEY_MEMBER's line of the digest of the code that made the FMU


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
    full, desc, flat, calc = _described(core, params, h, start, stop)
    flags, rules = _probe(core, full, h, start, stop, flat, calc)
    return _shown(Export(core, full, h, start, stop, desc, flat, calc, flags, rules,
                         reexport or "mdof build --native --scenario SCENARIO"))


def _described(core: type[Core], params: dict[str, Any] | None, h: float, start: float,
               stop: float) -> tuple[dict[str, Any], Any, Any, Any]:
    """Every parameter's value (the core's defaults, then ``params``) and the core's
    description there: (values, description, flat, calculated); MdofError for an unknown
    parameter, an element the runtime cannot express or parameters the core refuses."""
    full = {p.name: p.start for p in interface(core)[0] if p.causality == "parameter"}
    for k, v in (params or {}).items():
        if k not in full:
            raise MdofError(f"{core.MODEL}: unknown parameter {k!r}")
        full[k] = v
    try:
        return (full, *_describe(core, full, h, start, stop))
    except NotDescribable as exc:
        raise MdofError(f"--native: component {core.MODEL}: {exc.element} (the native runtime "
                        "cannot express it; use the pythonfmu FMU)") from None
    except (ValueError, KeyError, TypeError) as exc:
        raise MdofError(f"--native: {core.MODEL}: {exc}") from None


def _shown(ex: Export) -> Export:
    """A String naming a file is shown by its file name: the data is in the FMU, and the
    archive holds no absolute path (the runtime compares file names)."""
    for p in interface(ex.core)[0]:
        if p.type == "String" and p.causality == "parameter":
            v = str(ex.params[p.name])
            if ("/" in v or "\\" in v) and Path(v).is_file():
                ex.shown[p.name] = Path(v).name
    return ex


# -- FMI 3 build description ---------------------------------------------------------------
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
    mv = root.find("ModelVariables")
    for sv in mv:
        p = ports[sv.get("name")]
        if p.causality == "parameter":
            sv[0].set("start", _fmt(ex.value(p.name), p.type))
    # the description's file: value reference = number of ports (the runtime's FILE_VR)
    sv = SubElement(mv, "ScalarVariable", {
        "name": FILE_PARAMETER, "valueReference": str(len(ports)),
        "description": FILE_NOTE, "causality": "parameter", "variability": "fixed",
        "initial": "exact"})
    SubElement(sv, "String", {"start": DEFAULT_FILE})
    index = str(len(ports) + 1)
    iu = root.find("ModelStructure/InitialUnknowns")
    for u in iu if iu is not None else []:
        u.set("dependencies", (u.get("dependencies", "") + " " + index).strip())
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
    vr = str(len(fmi3_variables(ports)) + 1)  # the runtime's FILE_VR
    el = SubElement(root.find("ModelVariables"), "String", {
        "name": FILE_PARAMETER, "valueReference": vr, "description": FILE_NOTE,
        "causality": "parameter", "variability": "fixed", "initial": "exact"})
    SubElement(el, "Start", {"value": DEFAULT_FILE})
    for u in root.find("ModelStructure"):
        if u.tag == "InitialUnknown":
            u.set("dependencies", (u.get("dependencies", "") + " " + vr).strip())
    indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="utf-8") + b"\n"


FILE_NOTE = ("the description this FMU runs: a file of its resources folder (default: its own, "
             "description.txt) or an absolute path; it names the parameter values it was made "
             "for, and a fixed parameter set to another value is refused")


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
    return ccompile.cache_folder("native")


@dataclass(frozen=True)
class Target:
    """A platform the runtime is compiled for: its FMI 2 folder, FMI 3 platform tuple and
    library extension; ``cross``: built by a cross compiler, left out when that fails."""

    fmi2: str
    fmi3: str
    ext: str
    cross: bool = False

    def folder(self, version: int) -> str:
        return self.fmi2 if version == 2 else self.fmi3


WIN64 = Target("win64", "x86_64-windows", ".dll", cross=True)
#: platform.machine() -> FMI 3 architecture (FMI 3.0, 2.5.1.4.1), where the runtime is built
ARCHES = {"x86_64": "x86_64", "amd64": "x86_64", "aarch64": "aarch64", "arm64": "aarch64",
          "riscv64": "riscv64"}


def host_target() -> Target:
    """This machine's binaries (docs/native.md, "Platforms"): FMI 3 ``<arch>-linux``; FMI 2
    ``linux64`` on x86_64 (FMI 2 defines linux64 as 64-bit x86) and the FMI 3 tuple on another
    architecture (FMI 2.0.4, 2.3: "for any other platforms the platform tuples defined in FMI
    3.0 should be used"). MdofError in one line on a system or architecture without a name."""
    machine = platform.machine()
    arch = ARCHES.get(machine.lower())
    if not sys.platform.startswith("linux") or arch is None:
        raise MdofError(f"--native: no FMI platform name for this machine ({sys.platform}, "
                        f"{machine or 'unknown architecture'}): the native build runs on "
                        f"Linux on {', '.join(sorted(set(ARCHES.values())))}")
    tup = f"{arch}-linux"
    return Target("linux64" if arch == "x86_64" else tup, tup, ".so")


_FAILED: dict[Target, str] = {}  # cross targets whose compile failed in this process
_LOCK = threading.Lock()


def compilers() -> dict[Target, str]:
    """Target -> C compiler found on this machine: this machine's (``$CC``, gcc, cc), and
    win64 where mingw-w64 is installed and has not failed in this process."""
    out = {}
    cc = ccompile.c_compiler()
    if cc:
        out[host_target()] = cc
    mingw = shutil.which(MINGW)
    if mingw and WIN64 not in _FAILED:
        out[WIN64] = mingw
    return out


def target_flags(target: Target) -> list[str]:
    """The compiler flags of ``target``'s shared library."""
    if not target.cross:
        return list(FLAGS)
    return [f for f in FLAGS if f != "-fPIC"] + ["-static-libgcc"]


def compile_sources(sources: dict[str, bytes], main: str, target: Target, cc: str) -> bytes:
    """Compile ``main`` (with the other ``sources`` beside it) to a shared library; cached by the
    hash of the sources, compiler, flags and FMI headers."""
    headers = [h.read_bytes() for h in sorted(fmi_headers().glob("fmi[23]*.h"))]
    lib = ccompile.shared_library(sources, main, cc, target_flags(target), "native",
                                  ext=target.ext, includes=[fmi_headers()], libs=["-lm"],
                                  key_extra=headers)
    return lib.read_bytes()


def _compiled(sources: dict[str, bytes], main: str, target: Target, cc: str) -> bytes | None:
    """:func:`compile_sources`; for a cross target that fails: None, and one warning per
    process naming the target and the compiler's first error (this machine's FMUs are still
    written). This machine's compile failing raises."""
    try:
        return compile_sources(sources, main, target, cc)
    except ccompile.CompileError as exc:
        if not target.cross:
            raise
        with _LOCK:
            first = target not in _FAILED
            _FAILED.setdefault(target, exc.first)
        if first:
            print(f"mdof: warning: {target.fmi2}: {Path(cc).name} failed on {main}: {exc.first}; "
                  f"the FMUs are written with their {host_target().fmi2} binaries only",
                  file=sys.stderr)
        return None


def cross_failures() -> dict[str, str]:
    """FMI 2 platform name -> first error line of each cross compile that failed here."""
    return {t.fmi2: first for t, first in _FAILED.items()}


def binaries(sources: dict[str, bytes], main: str, model: str, version: int,
             cross: bool = True) -> dict[str, bytes]:
    """The members ``binaries/<folder>/<model><ext>`` of ``main`` compiled for every target
    of :func:`compilers` (``cross``: also the cross targets); MdofError without this machine's
    binary."""
    files = {}
    for target, cc in compilers().items():
        if target.cross and not cross:
            continue
        lib = _compiled(sources, main, target, cc)
        if lib is not None:
            files[f"binaries/{target.folder(version)}/{model}{target.ext}"] = lib
    if not any(k.startswith(f"binaries/{host_target().folder(version)}/") for k in files):
        raise MdofError("--native needs a C compiler (gcc or $CC)")
    return files


# -- the reference result, by the pythonfmu twin ---------------------------------------------
def twin_reference(ex: Export) -> bytes:
    """The default experiment of the pythonfmu twin at the exported parameters (inputs at their
    start values), as CSV: time, then every output; ends early where the twin refuses a step."""
    from orchestrator.host.archive import load
    from orchestrator.host.fmi2 import Instance2

    twin = paths.fmu_dir() / f"{ex.model}.fmu"
    guid, _ = fmi2.fmu_contents(ex.core)
    d = hashlib.sha256(repr((guid, ex.h, ex.start, ex.stop)).encode())
    _digest_params(d, ex.params)  # a file parameter by its content too
    key = d.hexdigest()[:24]
    cached = _cache_dir() / f"reference-{ex.model}-{key}.csv"
    got = ccompile.cached(cached)
    if got is not None:
        return got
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
    ccompile.store(cached, data)
    return data


# -- the FMUs -----------------------------------------------------------------------------------
def _runtime_sources() -> dict[str, bytes]:
    return {name: (SOURCES / name).read_bytes() for name in RUNTIME}


def native_contents(ex: Export, version: int, full: bool = True) -> tuple[str, dict[str, bytes]]:
    """(GUID / instantiation token, archive members) of the FMI ``version`` native FMU.

    The binary is the generic runtime (the same for every model, compiled once per FMI version
    and platform, cached); the model is ``resources/description.txt``. ``full``: also the
    pythonfmu twin's reference result and the win64 binary (``mdof build --native``); without
    it (an FMU made for a scenario's step) only this machine's binary.
    """
    main = f"fmi{version}.c"
    src = {**_runtime_sources(), main: (SOURCES / main).read_bytes()}
    md = md2 if version == 2 else md3
    files: dict[str, bytes] = {f"sources/{k}": v for k, v in src.items()}
    if version == 3:
        files["sources/buildDescription.xml"] = build_description3(ex.model).encode()
    if full:
        files[REFERENCE] = twin_reference(ex)
    files[KEY_MEMBER] = (f"export key {export_key(ex.core, ex.params, ex.h, ex.start, ex.stop, full)}"
                         f"\nre-export: {ex.reexport}\n"
                         f"{CODE_LINE}{_code_digest(ex.core.__module__).hex()}\n").encode()
    placeholder = {**files, DESCRIPTION: description_text(ex, "{token}").encode()}
    token = content_guid(md(ex, "{token}"), placeholder)
    files[DESCRIPTION] = description_text(ex, token).encode()
    files.update(binaries(src, main, ex.model, version, cross=full))
    files["modelDescription.xml"] = md(ex, token)
    return token, files


def build_native(ex: Export, dest2: Path, dest3: Path) -> tuple[Path, Path]:
    """Write the FMI 2 and FMI 3 native FMUs of ``ex`` into ``dest2`` / ``dest3``."""
    out2 = write_archive(native_contents(ex, 2)[1], dest2 / f"{ex.model}.fmu")
    out3 = write_archive(native_contents(ex, 3)[1], dest3 / f"{ex.model}.fmu")
    return out2, out3


REEXPORT = "mdof build --native --scenario SCENARIO (or mdof run --native)"


def compile_runtimes(full: bool = True) -> None:
    """Compile the generic runtime for FMI 2 and 3 on every platform with a compiler (in
    parallel; cached, so only the first build compiles); a failing cross compile is left out
    with a warning (:func:`_compiled`), before the models' processes fork."""
    from concurrent.futures import ThreadPoolExecutor

    src = _runtime_sources()
    jobs = [(v, target, cc) for v in (2, 3) for target, cc in compilers().items()
            if full or not target.cross]
    with ThreadPoolExecutor(max(1, min(len(jobs), os.cpu_count() or 1))) as pool:
        list(pool.map(lambda j: _compiled(
            {**src, f"fmi{j[0]}.c": (SOURCES / f"fmi{j[0]}.c").read_bytes()},
            f"fmi{j[0]}.c", j[1], j[2]), jobs))


def _build_one(model: str, dest: str) -> list[Path]:
    core = select_cores([model])[0]
    d = Path(dest)
    return list(ensure_native(core, None, None, None, None, d / f"{model}.fmu",
                              d / "fmi3" / f"{model}.fmu", REEXPORT))


def build_all_native(dest: Path | None = None, only: Iterable[str] | None = None,
                     jobs: int | None = None) -> list[Path]:
    """Every core at its defaults and default step: ``dest``/<Name>.fmu (FMI 2) and
    ``dest``/fmi3/<Name>.fmu (FMI 3); default ``dest`` fmus/native.

    The runtime is compiled first (once per FMI version and platform); then the models, each
    its probing and its twin's reference run, on ``jobs`` processes (default: one per core).
    """
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    dest = Path(dest) if dest else native_dir()
    cores = [c for c in select_cores(only) if only or not c.NOT_NATIVE]  # named: refused by make_export
    compile_runtimes()
    n = max(1, min(len(cores), jobs or os.cpu_count() or 1))
    if n == 1 or "fork" not in multiprocessing.get_all_start_methods():
        return [f for core in cores for f in _build_one(core.MODEL, str(dest))]
    with ProcessPoolExecutor(n, mp_context=multiprocessing.get_context("fork")) as pool:
        done = list(pool.map(_build_one, [c.MODEL for c in cores], [str(dest)] * len(cores)))
    return [f for pair in done for f in pair]


_CODE: dict[str, bytes] = {}


def _code_digest(module: str) -> bytes:
    """The digest of a core's carried sources, the runtime and this builder; computed once
    per process (parsing the imports is not free, nor safe beside other threads in 3.11)."""
    from orchestrator.export.closure import carried_files

    if module not in _CODE:
        d = hashlib.sha256()
        for rel, f in carried_files([module]):
            d.update(rel.encode() + b"\0" + f.read_bytes())
        for f in sorted(SOURCES.iterdir()):
            d.update(f.name.encode() + b"\0" + f.read_bytes())
        for f in (Path(__file__), Path(description_file.__file__)):  # the builder, the writer
            d.update(f.read_bytes())
        _CODE[module] = d.digest()
    return _CODE[module]


def export_key(core: type[Core], params: dict[str, Any], h: float, start: float,
               stop: float, full: bool = True) -> str:
    """What an FMU archive depends on: the core's carried sources, the runtime and this
    builder, the parameters of its own description (a file parameter by its content), the step
    and the experiment, and whether it is a full build."""

    d = hashlib.sha256(repr((core.MODEL, h, start, stop, full)).encode())
    d.update(_code_digest(core.__module__))
    _digest_params(d, params)
    return d.hexdigest()[:24]


def _digest_params(d: Any, params: dict[str, Any]) -> None:
    """Each parameter into the hash ``d`` by name and value, and every String value that
    names a file (absolute, or relative to the working folder, with or without a slash) also
    by its content: a cached artifact made from a file is made again when the file changes."""
    for k in sorted(params):
        v = params[k]
        d.update(f"\0{k}={v!r}".encode())
        if isinstance(v, str) and v and "\n" not in v:
            d.update(content_digest(v))


def _key_of(fmu: Path) -> str | None:
    """The export key of a native FMU; None when it has none or is damaged (then built
    again)."""
    import zipfile
    import zlib

    try:
        with zipfile.ZipFile(fmu) as z:
            if z.testzip() is not None:
                return None
            return z.read(KEY_MEMBER).decode().split()[2]
    except (OSError, KeyError, IndexError, EOFError, zipfile.BadZipFile, zlib.error,
            UnicodeDecodeError):
        return None


def _current(fmu: Path, key: str, model: str, version: int, full: bool) -> bool:
    """Whether ``fmu`` holds the export ``key`` and a binary for every target with a compiler
    (so a win64 binary left out by a failing cross compile is built once the compiler works)."""
    import zipfile

    if _key_of(fmu) != key:
        return False
    try:
        with zipfile.ZipFile(fmu) as z:
            names = set(z.namelist())
    except (OSError, zipfile.BadZipFile):
        return False
    return all(f"binaries/{t.folder(version)}/{model}{t.ext}" in names
               for t in compilers() if full or not t.cross)


def ensure_native(core: type[Core], params: dict[str, Any] | None, h: float | None,
                  start: float | None, stop: float | None, out2: Path, out3: Path,
                  reexport: str | None = None, full: bool = True) -> tuple[Path, Path]:
    """The FMI 2 and FMI 3 native FMUs ``out2`` / ``out3`` of ``core`` at these parameters,
    built unless they exist with the same export key and every binary there is a compiler
    for."""
    t0, t1, h0 = core.DEFAULT_EXPERIMENT
    h, start, stop = (float(h0 if h is None else h), float(t0 if start is None else start),
                      float(t1 if stop is None else stop))
    values = {p.name: p.start for p in core.ports() if p.causality == "parameter"}
    values.update(params or {})
    key = export_key(core, values, h, start, stop, full)
    if _current(out2, key, core.MODEL, 2, full) and _current(out3, key, core.MODEL, 3, full):
        return out2, out3
    ex = make_export(core, params, h, start, stop, reexport)
    return (write_archive(native_contents(ex, 2, full)[1], out2),
            write_archive(native_contents(ex, 3, full)[1], out3))


# -- design points: one FMU per model and step, a description file per point ------------------
_STEP_FMUS: dict[tuple, tuple[Path, Path]] = {}


def step_fmus(core: type[Core], h: float, reexport: str = REEXPORT,
              params: dict[str, Any] | None = None) -> tuple[Path, Path]:
    """The FMI 2 and FMI 3 native FMUs of ``core`` for the step ``h``, in
    fmus/native/step/<export key>/: its own description at the defaults (at ``params`` when
    the defaults cannot be described at ``h``), this machine's binary, no twin reference run.
    Every design point of the model at this step runs on them with its own description file
    (:func:`point_file`); built once (the binary comes from the compile cache)."""
    memo = (core.MODEL, float(h))
    got = _STEP_FMUS.get(memo)
    if got is not None and got[0].is_file() and got[1].is_file():
        return got
    t0, t1, _ = core.DEFAULT_EXPERIMENT
    defaults = {p.name: p.start for p in core.ports() if p.causality == "parameter"}
    for own in (None, params):
        values = {**defaults, **(own or {})}
        dest = native_dir() / "step" / export_key(core, values, h, t0, t1, False)
        try:
            got = ensure_native(core, own, h, t0, t1, dest / f"{core.MODEL}.fmu",
                                dest / "fmi3" / f"{core.MODEL}.fmu", reexport, full=False)
        except MdofError:
            if own is not None or params is None:
                raise
            continue
        if own is None:
            _STEP_FMUS[memo] = got
        return got
    raise AssertionError("unreachable")


def point_export(core: type[Core], params: dict[str, Any], h: float, start: float,
                 stop: float, reexport: str) -> Export:
    """``core`` described at a design point, without probing: in its description file every
    parameter is fixed at the point's value (:func:`description_text` ``all_fixed``)."""
    full, desc, flat, calc = _described(core, params, h, start, stop)
    return _shown(Export(core, full, h, start, stop, desc, flat, calc, {}, [], reexport))


def point_key(token: str, core: type[Core], params: dict[str, Any], h: float, start: float,
              stop: float) -> str:
    """What a point's description depends on: the FMU it is for (its token covers the core's
    code, the runtime and the builder), the parameters (a file by its content), the step and
    the experiment."""
    d = hashlib.sha256(repr((token, core.MODEL, float(h), float(start), float(stop))).encode())
    _digest_params(d, params)
    return d.hexdigest()[:32]


def points_dir() -> Path:
    """Where the design points' description files go: ``<cache>/native/points``."""
    return ccompile.cache_folder("native", "points")


_TOKENS: dict[tuple[str, int, int], str] = {}


def _token(fmu: Path) -> str:
    """The GUID / instantiation token of a native FMU (read once per version of the file)."""
    st = fmu.stat()
    key = (str(fmu), st.st_mtime_ns, st.st_size)
    if key not in _TOKENS:
        _TOKENS[key] = md_attribute(fmu, "guid") or md_attribute(fmu, "instantiationToken") or ""
    return _TOKENS[key]


def point_file(fmu: Path, core: type[Core], params: dict[str, Any], h: float, start: float,
               stop: float, reexport: str) -> Path:
    """The description file of ``core`` at ``params`` (file parameters as absolute paths),
    step ``h`` and experiment [start, stop] for the native FMU ``fmu``: its
    ``description_file``. Written once per point (content-addressed); no compile."""
    token = _token(fmu)
    path = points_dir() / f"{core.MODEL}-{point_key(token, core, params, h, start, stop)}.txt"
    if ccompile.cached(path) is not None:
        return path
    text = description_text(point_export(core, params, h, start, stop, reexport), token,
                            all_fixed=True)
    return ccompile.store(path, text.encode())


# -- what a native FMU is made of (mdof analyze, docs/analysis.md) ----------------------------
_CARRIED: dict[tuple[str, int, int], tuple[Stated | None, str]] = {}


def carried(fmu: Path, model: str) -> Stated | None:
    """What a native FMU of ``model`` made by this source tree runs unless told otherwise: its
    own description's statement (:class:`~orchestrator.export.description_file.Stated`; its
    ``token`` is the FMU's); None when ``fmu`` is no native FMU (no export note or
    description).

    Ours and described means: its description is whole (CRC-32), names ``model`` and the
    FMU's token, and the content hash of the archive (modelDescription and every member but
    the binaries, :func:`~orchestrator.export.model_description.content_guid`) is that token
    (nothing edited since it was built); and its export note carries the digest of the code
    that made it, equal to the current source's (:func:`_code_digest`: the core's sources, the
    runtime, this builder).

    Raises
    ------
    MdofError
        A native FMU that is damaged or edited, or stale (made by another version of this
        source), in one line with what re-exports it.
    """
    st = fmu.stat()
    memo = (str(fmu), st.st_mtime_ns, st.st_size)
    if memo not in _CARRIED:
        _CARRIED[memo] = _check_native(fmu, model)
    got, problem = _CARRIED[memo]
    if problem:
        raise MdofError(problem)
    return got


def _check_native(fmu: Path, model: str) -> tuple[Stated | None, str]:
    """(statement, "") of a sound native FMU, (None, "") of no native FMU, (None, why) of an
    unsound one (:func:`carried`)."""
    import zipfile

    try:
        with zipfile.ZipFile(fmu) as z:
            names = set(z.namelist())
            if KEY_MEMBER not in names or DESCRIPTION not in names:
                return None, ""
            files = {n: z.read(n) for n in names if not n.startswith("binaries/")}
    except (OSError, zipfile.BadZipFile):
        return None, ""
    md = files.pop("modelDescription.xml", b"")
    text = files[DESCRIPTION].decode("utf-8", "replace")
    what = f"a native {model} FMU"
    try:
        own = stated(text)
    except ValueError as exc:
        return None, f"{what} whose description is damaged: {exc}; rebuild it: {REEXPORT}"
    rebuild = f"rebuild it: {own.reexport}"
    token = md_attribute(fmu, "guid") or md_attribute(fmu, "instantiationToken") or ""
    files[DESCRIPTION] = with_token(text, "{token}").encode()
    if own.model != model or own.token != token or not token or content_guid(
            md.replace(token.encode(), b"{token}"), files) != token:
        return None, (f"{what} whose description does not match its token (edited or "
                      f"damaged after it was built); {rebuild}")
    note = files[KEY_MEMBER].decode("utf-8", "replace").splitlines()
    code = next((ln[len(CODE_LINE):] for ln in note if ln.startswith(CODE_LINE)), None)
    core = {c.MODEL: c for c in all_cores()}.get(model)
    if core is None or code != _code_digest(core.__module__).hex():
        return None, (f"{what} made by another version of this source (stale: its equations "
                      f"may not be the current {model}'s); {rebuild}")
    return own, ""


def point_stated(fmu: Path, file: str, own: Stated) -> Stated:
    """The statement of the description ``file`` (``description_file``: an absolute path, or
    a file of the resources folder of ``fmu``, whose own description is ``own``) the native
    FMU runs; MdofError when it is missing, damaged or made for another FMU."""
    import zipfile

    from orchestrator.files import read_text

    where = f"{FILE_PARAMETER} {file}"
    if file == DEFAULT_FILE:
        return own
    try:
        if Path(file).is_absolute():
            text = read_text(file, FILE_PARAMETER)
        else:
            with zipfile.ZipFile(fmu) as z:
                text = z.read(f"resources/{file}").decode("utf-8", "replace")
        got = stated(text)
    except KeyError:
        raise MdofError(f"{where}: no such file in the FMU's resources folder") from None
    except ValueError as exc:
        raise MdofError(f"{where}: {exc}") from None
    if got.model != own.model or got.token != own.token:
        raise MdofError(f"{where}: made for another FMU (model {got.model}, token "
                        f"{got.token}), not for this {own.model} FMU")
    return got
