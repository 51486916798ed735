"""The description file a native FMU runs (``resources/description.txt``, docs/native.md).

One text file holds everything a model is to the generic native runtime: the block records of
:func:`orchestrator.export.native.flatten`, the signal lists, the parameter pool, the constant
data (record tables, pre-drawn noise), the ports with the values the description was made for
(their flags and physical ranges), the parameter rules and the FMI 3 variables. The C reader
(``native/mdof_data.c``) is strict: keywords in a fixed order, counts that must match, every
double as a hexadecimal float (``float.hex``: exact, no locale), every index checked, and a
CRC-32 of the text before ``end``.

The binary is the same for every model; a design point is a file, not a compile.
"""

from __future__ import annotations

import functools
import hashlib
import math
import re
import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np

from fmu_kit.fmi3_vars import fmi3_variables

FORMAT = 2  # 2: a port line ends with its range (min max)
DEFAULT_FILE = "description.txt"
CAUSALITY = {"parameter": 1, "calculatedParameter": 2, "input": 3, "output": 4}
TYPES = {"Real": 1, "Integer": 2, "Boolean": 3, "String": 4}
FIXED = 1
FIELDS = ("type", "n_in", "in", "n_out", "out", "n", "first", "in2", "out2", "s")


def hexfloat(v: float) -> str:
    """``v`` as the reader takes it: ``float.hex``, ``inf``, ``-inf``, ``nan``."""
    v = float(v)
    if math.isnan(v):
        return "nan"
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return v.hex()


def quoted(s: str) -> str:
    out = str(s).replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
    return f'"{out}"'


def _rows(items: list[str], per_line: int) -> str:
    return "".join(" ".join(items[i:i + per_line]) + "\n" for i in range(0, len(items), per_line))


@functools.cache
def interface(core: type) -> tuple[list, list]:
    """(ports, FMI 3 variables) of a core class: the same for every description of it."""
    ports = core.ports()
    return ports, fmi3_variables(ports)


_BIG: dict[bytes, str] = {}  # sha256 of the constant data -> their rows (records, noise)


def _big_rows(big: np.ndarray) -> str:
    """The ``big`` rows; the constant data of most design points are the same (a record at
    another scale), so their text is made once per content."""
    key = hashlib.sha256(big.tobytes()).digest()
    text = _BIG.get(key)
    if text is None:
        if len(_BIG) > 64:
            _BIG.clear()
        text = _BIG[key] = _rows([hexfloat(v) for v in big.tolist()], 8)
    return text


def description_text(ex: Any, token: str, all_fixed: bool = False) -> str:
    """The description file of ``ex`` for the FMU of GUID / instantiation token ``token``.

    Parameters
    ----------
    ex : orchestrator.export.native.Export
        The core described at its parameters, with the flags and rules found by probing.
    token : str
        The FMU's GUID (FMI 2) or instantiation token (FMI 3): the runtime refuses a file made
        for another FMU.
    all_fixed : bool
        A design point's file: every parameter accepts only the value the file was made for
        (no rules; the numbers are the point's own), so a disagreeing parameter is refused.
    """
    f = ex.flat
    ports, vars3 = interface(ex.core)
    out = [f"mdof-description {FORMAT}\n",
           f"model {quoted(ex.model)}\ntoken {quoted(token)}\nreexport {quoted(ex.reexport)}\n",
           f"experiment {hexfloat(ex.h)} {hexfloat(ex.start)} {hexfloat(ex.stop)}\n"]
    big = np.concatenate(f.big) if f.big else np.zeros(0)
    rules = [] if all_fixed else ex.rules
    counts = (len(f.blocks), f.n_top, len(f.signals), f.n_states, len(f.ints), len(f.pool),
              big.size, len(ports), len(rules), len(vars3))
    out.append("counts " + " ".join(map(str, counts)) + "\n")
    for b in f.blocks:
        nums = [*(b[k] for k in FIELDS), *b["p"], *b["big"]]
        out.append("block " + " ".join(map(str, nums)) + f" {quoted(b['name'])} "
                   f"{quoted(b['message'])}\n")
    out.append("ints\n" + _rows([str(i) for i in f.ints], 32))
    out.append("pool\n" + _rows([hexfloat(v) for v in f.pool], 8))
    out.append("big\n" + _big_rows(big))
    for p in ports:
        out.append(_port(ex, p, all_fixed))
    for r in rules:
        out.append(f"rule {r.port} {r.kind} {r.target} {int(r.zero_inf)} {hexfloat(r.v0)} "
                   f"{hexfloat(r.p0)}\n")
    for v in vars3:
        out.append(f"var3 {quoted(v.name)} {v.index[0]} {v.size}\n")
    body = "".join(out)
    return body + f"end {zlib.crc32(body.encode()) & 0xFFFFFFFF:08x}\n"


def _port(ex: Any, p: Any, all_fixed: bool) -> str:
    if p.causality == "parameter":
        value = ex.value(p.name)
        flags = FIXED if all_fixed else ex.flags.get(p.name, 0)
    elif p.causality == "calculatedParameter":
        value, flags = ex.calc[p.name], 0
    else:
        value, flags = p.start, 0
    sig = ex.flat.signals.get(p.name, -1) if p.causality in ("input", "output") else -1
    shown = quoted(str(value)) if p.type == "String" else hexfloat(float(value))
    lo = -math.inf if p.min is None else p.min
    hi = math.inf if p.max is None else p.max
    return (f"port {quoted(p.name)} {CAUSALITY[p.causality]} {TYPES[p.type]} {sig} {flags} "
            f"{shown} {hexfloat(lo)} {hexfloat(hi)}\n")


# -- what a description file states (read back: mdof analyze of a native FMU) ----------------
_HEAD = re.compile(r'mdof-description (\d+)\nmodel ("(?:[^"\\]|\\.)*")\ntoken ("(?:[^"\\]|\\.)*")\n'
                   r'reexport ("(?:[^"\\]|\\.)*")\nexperiment (\S+) (\S+) (\S+)\n')
#: a port line: name, causality, type, signal, flags, value, then its range (format 2)
_PORT = re.compile(r'^port ("(?:[^"\\]|\\.)*") (\d+) (\d+) (-?\d+) (\d+) '
                   r'("(?:[^"\\]|\\.)*"|\S+) (\S+) (\S+)$', re.M)
_END = re.compile(r"end ([0-9a-f]{8})\n\Z")


@dataclass(frozen=True)
class Stated:
    """What a description file states about itself (:func:`stated`).

    Attributes
    ----------
    model, token, reexport : str
        Its model, the GUID / token of the FMU it is for, the re-export hint.
    h, start, stop : float
        The step it is discretized for and its experiment.
    values : dict
        Every parameter's value (typed by its port; a file as its file name).
    fixed : frozenset
        The parameters it accepts at that value only.
    """

    model: str
    token: str
    reexport: str
    h: float
    start: float
    stop: float
    values: dict[str, Any]
    fixed: frozenset[str]


def _unquoted(s: str) -> str:
    return re.sub(r"\\(.)", lambda m: "\n" if m.group(1) == "n" else m.group(1), s[1:-1])


def _typed(typ: int, text: str) -> Any:
    if typ == TYPES["String"]:
        return _unquoted(text)
    v = float.fromhex(text) if text not in ("inf", "-inf", "nan") else float(text)
    return int(v) if typ == TYPES["Integer"] else bool(v) if typ == TYPES["Boolean"] else v


def stated(text: str) -> Stated:
    """The header and parameter values of a description file (:func:`description_text`).

    Raises
    ------
    ValueError
        Not a whole description file of this format (its CRC-32 does not match its text).
    """
    end = _END.search(text)
    head = _HEAD.match(text)
    if end is None or head is None or int(head.group(1)) != FORMAT:
        raise ValueError("not a description file of format "
                         f"{FORMAT} (its header or its 'end' line is missing)")
    body = text[:end.start()]
    if zlib.crc32(body.encode()) & 0xFFFFFFFF != int(end.group(1), 16):
        raise ValueError("its CRC-32 does not match its text (edited or cut short)")
    values, fixed = {}, set()
    for m in _PORT.finditer(body):
        if int(m.group(2)) != CAUSALITY["parameter"]:
            continue
        name = _unquoted(m.group(1))
        values[name] = _typed(int(m.group(3)), m.group(6))
        if int(m.group(5)) & FIXED:
            fixed.add(name)
    h, start, stop = (float.fromhex(head.group(i)) for i in (5, 6, 7))
    return Stated(_unquoted(head.group(2)), _unquoted(head.group(3)), _unquoted(head.group(4)),
                  h, start, stop, values, frozenset(fixed))


def with_token(text: str, token: str) -> str:
    """The description file ``text`` made for the FMU of GUID / token ``token`` instead (its
    token line and CRC): how the FMU's content hash is recomputed."""
    body = text[:_END.search(text).start()]
    body = re.sub(r'^token "(?:[^"\\]|\\.)*"$', lambda _: f"token {quoted(token)}", body,
                  count=1, flags=re.M)
    return body + f"end {zlib.crc32(body.encode()) & 0xFFFFFFFF:08x}\n"
