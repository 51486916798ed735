"""The scenario file schema, written once: every table, its keys and their types.

:func:`check` walks raw scenario data (one file, or the merged data after ``--set``) and
refuses an unknown key, naming the nearest valid one, and a value of the wrong type or
structure, naming the key and the type it expects. The tests are generated from
:data:`TABLES`.
"""

from __future__ import annotations

import difflib
from typing import Any

from orchestrator.errors import MdofError

# a key's type: a scalar kind, a list of strings, a free table of scalars / numbers, or a
# reference to another table: ("table", T) one table, ("tables", T) named tables of kind T,
# ("list", T) an array of tables of kind T
TABLES: dict[str, dict[str, Any]] = {
    "scenario": {"name": "string", "description": "string", "extends": "string",
                 "experiment": ("table", "experiment"), "parameter_sets": ("tables", "parameter_set"),
                 "components": ("tables", "component"), "connections": ("list", "connection"),
                 "record": ("table", "record"), "guard": ("table", "guard")},
    "experiment": {"start": "number", "stop": "number", "step": "number",
                   "output_interval": "number"},
    "parameter_set": {"file": "string", "apply_to": "strings", "values": "scalars"},
    "component": {"fmu": "string", "step_multiple": "integer", "period": "number",
                  "parameters": "scalars", "interface": "string", "rtol": "number",
                  "atol": "number", "max_step": "number"},
    "connection": {"from": "string", "to": "string", "delay": "number", "remove": "boolean"},
    "record": {"variables": "strings"},
    "guard": {"bound": "number", "bounds": "numbers"},
}

#: tables that may also be written as one value: ``record = ["frame.x[1]"]`` is
#: ``[record] variables = ["frame.x[1]"]``
SHORTHAND = {"record": "strings"}

EXPECTED = {"string": "a string", "number": "a number", "integer": "an integer",
            "boolean": "true or false", "strings": "a list of strings",
            "scalars": "a table of numbers, booleans or strings",
            "numbers": "a table of numbers", "table": "a table", "tables": "a table of tables",
            "list": "an array of tables ([[...]])"}


def _distance(a: str, b: str) -> int:
    """Edit distance with adjacent transpositions (``stpe`` is one edit from ``step``)."""
    d = [[i + j if i * j == 0 else 0 for j in range(len(b) + 1)] for i in range(len(a) + 1)]
    for i in range(1, len(a) + 1):
        for j in range(1, len(b) + 1):
            d[i][j] = min(d[i - 1][j] + 1, d[i][j - 1] + 1, d[i - 1][j - 1] + (a[i - 1] != b[j - 1]))
            if i > 1 and j > 1 and a[i - 1] == b[j - 2] and a[i - 2] == b[j - 1]:
                d[i][j] = min(d[i][j], d[i - 2][j - 2] + 1)
    return d[-1][-1]


def nearest(key: str, valid: list[str] | set[str] | dict) -> str | None:
    """The valid key closest to ``key`` (difflib's candidates, ranked by edit distance)."""
    cands = difflib.get_close_matches(key, list(valid), n=5, cutoff=0.5)
    if not cands:
        return None
    return min(cands, key=lambda c: (_distance(key, c), -difflib.SequenceMatcher(None, key, c).ratio()))


def unknown_key(where: str, path: str, key: str, valid) -> MdofError:
    near = nearest(key, valid)
    hint = f"did you mean {near!r}?" if near else f"valid keys: {', '.join(sorted(valid))}"
    return MdofError(f"{where}: unknown key {path!r}; {hint}")


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _type_ok(kind: str, v: Any) -> bool:
    if kind == "string":
        return isinstance(v, str)
    if kind == "number":
        return _is_number(v)
    if kind == "integer":
        return _is_number(v) and float(v).is_integer()
    if kind == "boolean":
        return isinstance(v, bool)
    if kind == "strings":
        return isinstance(v, list) and all(isinstance(x, str) for x in v)
    if kind == "scalars":
        return isinstance(v, dict) and all(isinstance(x, str | int | float) for x in v.values())
    if kind == "numbers":
        return isinstance(v, dict) and all(_is_number(x) for x in v.values())
    raise AssertionError(kind)


def _got(v: Any) -> str:
    name = {dict: "a table", list: "an array", str: "a string", bool: "a boolean"}.get(
        type(v), f"a {type(v).__name__}")
    text = repr(v)
    return f"{name} {text if len(text) <= 40 else text[:37] + '...'}"


def _bad_type(where: str, path: str, kind: str, v: Any) -> MdofError:
    return MdofError(f"{where}: {path}: expected {EXPECTED[kind]}, got {_got(v)}")


def check(data: Any, where: str, table: str = "scenario", path: str = "") -> None:
    """Refuse unknown keys and wrong types in ``data``, a table of kind ``table``."""
    if not isinstance(data, dict):
        raise _bad_type(where, path or table, "table", data)
    spec = TABLES[table]
    for key, v in data.items():
        p = f"{path}.{key}" if path else key
        if key not in spec:
            raise unknown_key(where, p, key, spec)
        kind = spec[key]
        if isinstance(kind, tuple):
            form, sub = kind
            if form == "table":
                if sub in SHORTHAND and not isinstance(v, dict):
                    if not _type_ok(SHORTHAND[sub], v):
                        raise MdofError(f"{where}: {p}: expected {EXPECTED['table']} or "
                                        f"{EXPECTED[SHORTHAND[sub]]}, got {_got(v)}")
                    continue
                check(v, where, sub, p)
            elif form == "tables":
                if not isinstance(v, dict):
                    raise _bad_type(where, p, "tables", v)
                for name, t in v.items():
                    check(t, where, sub, f"{p}.{name}")
            else:
                if not isinstance(v, list):
                    raise _bad_type(where, p, "list", v)
                for i, t in enumerate(v):
                    check(t, where, sub, f"{p}[{i}]")
        elif not _type_ok(kind, v):
            raise _bad_type(where, p, kind, v)
