"""Vector connections: ``frame.x -> sensors.x`` (every element) and ``frame.x[2:3] ->
sensors.x[1:2]`` (a 1-based, inclusive range) as the scalar connections they stand for.

An endpoint ``comp.NAME`` is, against the variables of the component's FMU
(:func:`orchestrator.cosim.resolve.variables_of`):

* the scalar ``NAME`` when the FMU has a variable of that name (``x[2]``: an FMI 2 scalar or an
  element of an FMI 3 array);
* else the FMI 3 array variable ``NAME``: its elements, row-major;
* else the scalars ``NAME[1]`` .. ``NAME[n]`` (or ``NAME[i,j]``, a full grid, row-major) that are
  not elements of an FMI 3 array: an FMU whose scalars are *named* like elements is connected
  element by element, never confused with an array (the FMI 3 host refuses an FMU whose scalar
  has the name of one of its arrays' elements);
* else left as written, for the master to refuse (``has no variable``).

The expansion keeps the written order, element by element, so a vector connection stands exactly
where its scalar connections were written. docs/scenarios.md describes the syntax.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import TYPE_CHECKING

from fmu_kit.fmi3_vars import element_names
from orchestrator.errors import MdofError

if TYPE_CHECKING:
    from orchestrator.cosim.resolve import Variables

_RANGE = re.compile(r"^(?P<base>[^\[\]]+)\[(?P<a>\d+):(?P<b>\d+)\]$")
_INDEX = re.compile(r"^(?P<base>[^\[\]]+)\[(?P<i>\d+)(?:,(?P<j>\d+))?\]$")


def _count(n: int) -> str:
    return f"{n} element" + ("" if n == 1 else "s")


def _vector(comp: str, name: str, vs: Variables) -> tuple[list[str], int] | None:
    """(element names, number of dimensions) of the vector ``name``, or None if none."""
    if name in vs.arrays:
        return element_names(name, vs.arrays[name]), len(vs.arrays[name])
    in_arrays = {n for a, sh in vs.arrays.items() for n in element_names(a, sh)}
    idx = []
    for n in vs.names:
        m = _INDEX.match(n)
        if m and m["base"] == name and n not in in_arrays:
            idx.append(tuple(int(g) for g in (m["i"], m["j"]) if g is not None))
    if not idx:
        return None
    shape = tuple(max(i[k] for i in idx) for k in range(len(idx[0])))
    full = element_names(name, shape)
    if len({len(i) for i in idx}) > 1 or len(idx) != len(full):
        raise MdofError(f"{comp}.{name} is not a vector: its scalars {name}[...] are not every "
                        f"element of 1..{shape[0]}" + (f" x 1..{shape[1]}" if len(shape) > 1
                                                       else "") + f" ({len(idx)} of them)")
    return full, len(shape)


def elements(comp: str, var: str, vs: Variables | None) -> list[str]:
    """The scalar variable names endpoint ``comp.var`` stands for, in order (see the module
    docstring); ``vs`` None (the FMU cannot be read here): ``[var]``, for the run to refuse."""
    m = _RANGE.match(var)
    if m is None and ":" in var:
        raise MdofError(f"{comp}.{var}: not a range: write NAME[first:last], 1-based, both "
                        "included (e.g. x[2:3])")
    if vs is None or (m is None and var in vs.names):
        return [var]
    name = m["base"] if m else var
    found = _vector(comp, name, vs)
    if found is None:
        if m:
            raise MdofError(f"{comp}.{var}: {comp} has no vector {name!r} (a variable {name} "
                            f"or scalars {name}[1], {name}[2], ...)")
        return [var]
    whole, dims = found
    if m is None:
        return whole
    a, b = int(m["a"]), int(m["b"])
    if dims != 1:
        raise MdofError(f"{comp}.{var}: a range takes a one-dimensional vector; {comp}.{name} "
                        "is a matrix (connect it whole, or its elements one by one)")
    if not 1 <= a <= b <= len(whole):
        raise MdofError(f"{comp}.{var}: range out of bounds: {comp}.{name} has "
                        f"{_count(len(whole))} ({name}[1]..{name}[{len(whole)}]); a range is "
                        "1-based and inclusive, first <= last")
    return whole[a - 1:b]


def pairs(src: str, dst: str, variables: Callable[[str], Variables | None]
          ) -> list[tuple[str, str, str, str]]:
    """(source component, output, destination component, input) of every scalar connection
    ``src -> dst`` (``COMPONENT.VARIABLE`` each) stands for; ``variables(comp)`` lists a
    component's variables. MdofError, naming both sides and their sizes, when they differ."""
    (s_c, _, s_v), (d_c, _, d_v) = src.partition("."), dst.partition(".")
    outs, ins = elements(s_c, s_v, variables(s_c)), elements(d_c, d_v, variables(d_c))
    if len(outs) != len(ins):
        raise MdofError(f"{src} ({_count(len(outs))}) -> {dst} ({_count(len(ins))}): the sizes "
                        "differ")
    return [(s_c, o, d_c, i) for o, i in zip(outs, ins, strict=True)]


def inputs(dst: str, variables: Callable[[str], Variables | None]) -> set[str]:
    """The ``COMPONENT.INPUT`` names of endpoint ``dst`` (a connection ``remove`` names)."""
    d_c, _, d_v = dst.partition(".")
    return {f"{d_c}.{i}" for i in elements(d_c, d_v, variables(d_c))}
