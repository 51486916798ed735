"""FMI 3.0 variables derived from a core's scalar port declarations: arrays where they fit.

The cores declare scalar ports once (:mod:`fmu_kit.ports`): ``x[1]``, ``x[2]``, ``x[3]``,
``K[1,1]`` .. ``K[3,3]``. FMI 3.0 has array variables, so the FMI 3 build groups them:

* ``base[1]`` .. ``base[n]`` (every index 1..n, in order) -> one variable ``base`` of shape (n,);
* ``base[i,j]`` for every i in 1..n, j in 1..m, row-major -> one variable ``base`` of shape (n, m);

when all elements share causality, type, unit and (not String) type. Anything else stays a
scalar under its own name. Element ``base[i,j]`` is flat element ``(i-1) m + (j-1)`` of the
array (FMI 3 serializes arrays in row-major order), so the FMI 2 scalar names keep addressing
the same values: :func:`element_names` gives them for every variable.

Value reference 0 is the independent variable ``time``; variable k (0-based in the list
returned by :func:`fmi3_variables`) has value reference k + 1. Nothing here imports FMI code:
the FMI 3 adapter, the FMI 3 builder and the master share it.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from typing import Any

from .ports import Port

_INDEXED = re.compile(r"^(?P<base>[A-Za-z_]\w*)\[(?P<i>\d+)(?:,(?P<j>\d+))?\]$")

#: FMI 2 type name -> FMI 3 type element.
FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}


@dataclass(frozen=True)
class Var3:
    """One FMI 3 variable made of one or more scalar ports."""

    name: str
    vr: int
    index: tuple[int, ...]  # positions in the core's port list, row-major
    ports: tuple[Port, ...]  # the element ports (causality, unit and type of the first)
    shape: tuple[int, ...]  # () for a scalar
    description: str
    depends: tuple[str, ...]  # FMI 3 names of the input variables an output depends on

    @property
    def first(self) -> Port:
        """The first element's port (causality, type and unit are common to all)."""
        return self.ports[0]

    @property
    def size(self) -> int:
        """Number of scalar elements."""
        return len(self.ports)

    @property
    def start(self) -> list[Any]:
        """Start values of the elements, row-major."""
        return [p.start for p in self.ports]


def _common_description(descs: list[str], labels: list[str]) -> str:
    """``"Displacement of floor 1"``, ``... 2`` -> ``"Displacement of floor i"``."""
    if len(set(descs)) == 1:
        return descs[0]
    pre = os.path.commonprefix(descs)
    suf = os.path.commonprefix([d[len(pre):][::-1] for d in descs])[::-1]
    middles = [d[len(pre):len(d) - len(suf)] for d in descs]
    if middles == labels:
        return pre + ("i,j" if "," in labels[0] else "i") + suf
    return descs[0]


def _group(ports: list[Port], start: int) -> tuple[int, tuple[int, ...]] | None:
    """(end, shape) of the array starting at ``ports[start]``, or None for a scalar."""
    m0 = _INDEXED.match(ports[start].name)
    if m0 is None or ports[start].type == "String":
        return None
    base, matrix = m0["base"], m0["j"] is not None
    p0 = ports[start]
    end = start
    idx: list[tuple[int, ...]] = []
    while end < len(ports):
        m = _INDEXED.match(ports[end].name)
        p = ports[end]
        if (m is None or m["base"] != base or (m["j"] is not None) != matrix
                or (p.causality, p.type, p.unit) != (p0.causality, p0.type, p0.unit)):
            break
        idx.append((int(m["i"]), int(m["j"])) if matrix else (int(m["i"]),))
        end += 1
    if matrix:
        n, mm = max(i for i, _ in idx), max(j for _, j in idx)
        expected = [(i, j) for i in range(1, n + 1) for j in range(1, mm + 1)]
        shape: tuple[int, ...] = (n, mm)
    else:
        n = len(idx)
        expected = [(i,) for i in range(1, n + 1)]
        shape = (n,)
    return (end, shape) if idx == expected else None


def fmi3_variables(ports: list[Port]) -> list[Var3]:
    """Group a core's scalar ports into FMI 3 variables (value references from 1).

    Parameters
    ----------
    ports : list of Port
        The core's port declarations, in order.

    Returns
    -------
    list of Var3
        Variables in port order; array variables cover consecutive ports.
    """
    groups: list[tuple[str, tuple[int, ...], tuple[int, ...]]] = []
    k = 0
    while k < len(ports):
        g = _group(ports, k)
        if g is None:
            groups.append((ports[k].name, (k,), ()))
            k += 1
        else:
            end, shape = g
            groups.append((_INDEXED.match(ports[k].name)["base"], tuple(range(k, end)), shape))
            k = end
    names = [g[0] for g in groups]
    if len(set(names)) != len(names):  # e.g. x[1], y, x[2]: fall back to scalars
        groups = [(p.name, (i,), ()) for i, p in enumerate(ports)]
    owner = {ports[i].name: name for name, idx, _ in groups for i in idx}
    out = []
    for vr, (name, idx, shape) in enumerate(groups, start=1):
        ps = [ports[i] for i in idx]
        labels = [p.name[len(name) + 1:-1] for p in ps] if shape else [""]
        deps: list[str] = []
        for p in ps:
            for d in p.depends:
                if owner[d] not in deps:
                    deps.append(owner[d])
        out.append(Var3(name, vr, idx, tuple(ps), shape,
                        _common_description([p.description for p in ps], labels), tuple(deps)))
    return out


def element_names(name: str, shape: tuple[int, ...]) -> list[str]:
    """Scalar (FMI 2) names of a variable's elements in row-major order.

    ``("x", (3,))`` -> ``x[1] x[2] x[3]``; ``("K", (2, 2))`` -> ``K[1,1] K[1,2] K[2,1] K[2,2]``;
    ``("ag", ())`` -> ``ag``.
    """
    if not shape:
        return [name]
    if len(shape) == 1:
        return [f"{name}[{i}]" for i in range(1, shape[0] + 1)]
    if len(shape) == 2:
        return [f"{name}[{i},{j}]" for i in range(1, shape[0] + 1) for j in range(1, shape[1] + 1)]
    raise ValueError(f"{name}: arrays of more than 2 dimensions are not supported")
