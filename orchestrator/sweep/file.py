"""Sweep files: a base scenario, axes of ``--set`` keys, grids; expanded into points.

The format is documented in ``docs/sweeps.md``. A point is the base scenario with ``--set``
overrides (:func:`orchestrator.cosim.scenario.apply_override`): the sweep's ``set``, its grid's
``set``, the command line's ``--set``, then one assignment per axis. The grid is the product of
the axes; ``zip`` pairs axes instead; several ``[[grid]]`` tables add up. Running the points is
:mod:`orchestrator.sweep.engine`.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from orchestrator import paths
from orchestrator.cosim import scenario as sc
from orchestrator.cosim import schema
from orchestrator.errors import MdofError
from orchestrator.files import read_toml

SWEEPS = paths.PACKAGE / "sweeps"
SCENARIO_AXIS = "scenario"  # the one axis that is not a --set key: it varies the base scenario
REDUCTIONS = ["frame.x[*]", "frame.drift[*]", "frame.a[*]"]
_KEYS = {"name", "description", "scenario", "set", "zip", "axes", "grid", "reference", "metrics"}
_GRID_KEYS = {"name", "scenario", "set", "zip", "axes"}
MAX_POINTS = 100_000  # a sweep larger than this is refused unless max_points is raised


@dataclass(frozen=True)
class Point:
    """One run of a sweep: a base scenario and its overrides."""

    index: int
    grid: str
    scenario: str  # a shipped scenario name or an absolute path
    values: dict[str, Any]  # axis -> value
    overrides: tuple[str, ...]

    @property
    def id(self) -> str:
        """Content id (base scenario and overrides): what ``--resume`` recognizes."""
        return run_id(self.scenario, self.overrides)


@dataclass(frozen=True)
class Reference:
    """The uncontrolled run the reductions are measured against."""

    scenario: str = "uncontrolled"
    components: tuple[str, ...] = ("ground",)  # copied from each point: fmu and parameters


@dataclass
class Sweep:
    """A loaded sweep: its points and how to reduce them."""

    name: str
    description: str
    points: list[Point]
    axes: list[str]
    reference: Reference | None = field(default_factory=Reference)
    reductions: list[str] = field(default_factory=lambda: list(REDUCTIONS))
    path: Path | None = None
    source: dict[str, Any] = field(default_factory=dict)


def run_id(scenario: str, overrides: tuple[str, ...] | list[str]) -> str:
    """A stable id of one run: sha256 of its base scenario and overrides (16 hex digits)."""
    text = json.dumps([scenario, list(overrides)], separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def literal(value: Any) -> str:
    """``value`` as the TOML scalar that :func:`orchestrator.cosim.scenario.parse_value` reads back."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        return repr(value) if math.isfinite(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, str | Path):
        return json.dumps(str(value))  # a TOML basic string (\\uXXXX escapes are TOML too)
    raise MdofError(f"cannot pass {value!r} ({type(value).__name__}) as a --set value")


def matches(name: str, pattern: str) -> bool:
    """``*`` and ``?`` wildcards; brackets are literal (``frame.x[*]`` matches ``frame.x[1]``)."""
    rx = re.escape(pattern).replace(r"\*", ".*").replace(r"\?", ".")
    return re.fullmatch(rx, name) is not None


def list_sweeps() -> list[str]:
    """Names of the shipped sweeps."""
    return sorted(p.stem for p in SWEEPS.glob("*.toml"))


def _read(ref: str | Path) -> tuple[dict[str, Any], Path, str]:
    p = Path(ref)
    if p.suffix != ".toml":
        p = SWEEPS / f"{ref}.toml"
        if not p.is_file():
            raise MdofError(f"unknown sweep {str(ref)!r}; shipped: {', '.join(list_sweeps())}")
    if not p.is_file():
        raise MdofError(f"sweep file not found: {ref}")
    return read_toml(p), p.resolve().parent, p.stem


def _scenario_ref(ref: Any, base: Path, where: str) -> str:
    """A base scenario: a shipped name, or a .toml path relative to the sweep file."""
    if not isinstance(ref, str) or not ref:
        raise MdofError(f"{where}: expected a scenario name or .toml path, got {ref!r}")
    if ref.endswith(".toml"):
        p = Path(ref) if Path(ref).is_absolute() else base / ref
        if not p.is_file():
            raise MdofError(f"{where}: scenario file not found: {p}")
        return str(p.resolve())
    if ref not in sc.list_scenarios():
        raise MdofError(f"{where}: unknown scenario {ref!r}; shipped: "
                        f"{', '.join(sc.list_scenarios())}")
    return ref


def _value(v: Any, base: Path, where: str) -> Any:
    if isinstance(v, dict | list):
        raise MdofError(f"{where}: axis values are TOML scalars, got {v!r}")
    if isinstance(v, float) and math.isnan(v):
        raise MdofError(f"{where}: nan is not a value a parameter can take")
    if isinstance(v, str) and not Path(v).is_absolute() and (base / v).is_file():
        return str((base / v).resolve())  # a record (or FMU) file relative to the sweep file
    return v


def _range(spec: dict[str, Any], where: str) -> list[Any]:
    """``{start, stop, step}`` (stop included) or ``{start, stop, num[, log]}``."""
    unknown = set(spec) - {"start", "stop", "step", "num", "log"}
    if unknown:
        raise MdofError(f"{where}: unknown range key(s) {', '.join(sorted(unknown))}; "
                        "expected start, stop and step or num (and log)")
    for k in ("start", "stop"):
        if isinstance(spec.get(k), bool) or not isinstance(spec.get(k), int | float):
            raise MdofError(f"{where}: range needs a number '{k}'")
    a, b = spec["start"], spec["stop"]
    if ("step" in spec) == ("num" in spec):
        raise MdofError(f"{where}: a range takes either 'step' or 'num'")
    if "step" in spec:
        h = spec["step"]
        if isinstance(h, bool) or not isinstance(h, int | float) or h == 0 or (b - a) * h < 0:
            raise MdofError(f"{where}: step {h!r} does not lead from {a} to {b}")
        if spec.get("log"):
            raise MdofError(f"{where}: 'log' needs 'num', not 'step'")
        n = math.floor((b - a) / h + 1e-9) + 1
        _check_size(n, where)
        if all(isinstance(x, int) for x in (a, b, h)):
            return [a + i * h for i in range(n)]
        return [float(f"{a + i * h:.12g}") for i in range(n)]
    n = spec["num"]
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise MdofError(f"{where}: num must be an integer >= 1, got {n!r}")
    _check_size(n, where)
    if not isinstance(spec.get("log", False), bool):
        raise MdofError(f"{where}: log must be true or false, got {spec['log']!r}")
    if spec.get("log"):
        if a <= 0 or b <= 0:
            raise MdofError(f"{where}: a log range needs start and stop > 0")
        la, lb = math.log10(a), math.log10(b)
        vals = [10 ** (la + (lb - la) * i / (n - 1)) if n > 1 else a for i in range(n)]
    else:
        vals = [a + (b - a) * i / (n - 1) if n > 1 else a for i in range(n)]
    return [float(f"{v:.12g}") for v in vals]


_LIMIT = [MAX_POINTS]  # the limit of the sweep being loaded (load's max_points)


def _check_size(n: int, where: str) -> None:
    if n > _LIMIT[0]:
        raise MdofError(f"{where}: {n} values, more than the limit of {_LIMIT[0]} points of a "
                        "sweep (raise it with --max-points)")


def _axes(raw: Any, base: Path, where: str) -> dict[str, list[Any]]:
    if not isinstance(raw, dict) or not raw:
        raise MdofError(f"{where}: expected a table of axes (KEY = [values] or a range)")
    out: dict[str, list[Any]] = {}
    for key, spec in raw.items():
        loc = f"{where}.{key!r}"
        if key != SCENARIO_AXIS and "." not in key:
            raise MdofError(f"{loc}: an axis is a --set key (COMP.PARAM, experiment.KEY, "
                            f"delay.COMP.INPUT, SET.PARAM) or {SCENARIO_AXIS!r}")
        values = _range(spec, loc) if isinstance(spec, dict) else spec
        if not isinstance(values, list) or not values:
            raise MdofError(f"{loc}: expected a non-empty list of values or a range table")
        if key == SCENARIO_AXIS:
            out[key] = [_scenario_ref(v, base, loc) for v in values]
        else:
            out[key] = [_value(v, base, loc) for v in values]
    return out


def _groups(axes: dict[str, list[Any]], zip_: Any, where: str) -> list[list[str]]:
    """Axes that vary together; the grid is the product over these groups."""
    if zip_ is None or zip_ is False:
        zipped: list[list[str]] = []
    elif zip_ is True:
        zipped = [list(axes)]
    elif isinstance(zip_, list) and all(isinstance(g, list) for g in zip_):
        zipped = [list(g) for g in zip_]
    else:
        raise MdofError(f"{where}.zip: expected true or a list of lists of axis names")
    seen: set[str] = set()
    for g in zipped:
        for a in g:
            if a not in axes:
                raise MdofError(f"{where}.zip: {a!r} is not an axis ({', '.join(axes)})")
            if a in seen:
                raise MdofError(f"{where}.zip: axis {a!r} is in two zip groups")
            seen.add(a)
        lengths = {a: len(axes[a]) for a in g}
        if len(set(lengths.values())) > 1:
            raise MdofError(f"{where}.zip: zipped axes differ in length: "
                            + ", ".join(f"{a} has {n}" for a, n in lengths.items()))
    groups, placed = [], set()
    for a in axes:  # in the order of the axes table: the first varies slowest
        if a in placed:
            continue
        g = next((g for g in zipped if a in g), [a])
        groups.append(g)
        placed.update(g)
    return groups


def _set_list(raw: Any, base: Path, where: str) -> list[str]:
    """A ``set = ["KEY=VALUE", ...]``; a VALUE naming a file relative to the sweep file is
    made absolute, as the same value of an axis is (:func:`_value`)."""
    if raw is None:
        return []
    if not isinstance(raw, list) or not all(isinstance(s, str) and "=" in s for s in raw):
        raise MdofError(f"{where}: expected a list of \"KEY=VALUE\" strings")
    out = []
    for s in raw:
        key, _, text = s.partition("=")
        v = sc.parse_value(text.strip())
        if isinstance(v, str):
            resolved = _value(v, base, where)
            if resolved != v:
                s = f"{key}={literal(resolved)}"
        out.append(s)
    return out


def load(ref: str | Path, overrides: list[str] | None = None,
         max_points: int = MAX_POINTS) -> Sweep:
    """Load a sweep (shipped name or TOML path) and expand its points.

    Parameters
    ----------
    ref : str or Path
        A shipped sweep name (``orchestrator/sweeps/NAME.toml``) or a path to a TOML file.
    overrides : list of str
        ``KEY=VALUE`` assignments applied to every point before the axes (``mdof sweep --set``).
    max_points : int
        Refuse a sweep (a range, or the product of the axes) of more points than this.
    """
    _LIMIT[0] = max_points
    data, base, stem = _read(ref)
    name = str(data.get("name", stem))
    for k in data:
        if k not in _KEYS:
            raise schema.unknown_key(name, k, k, _KEYS)
    top_set = _set_list(data.get("set"), base, f"{name}: set")
    grids = data.get("grid")
    if grids is None:
        grids = [{k: data[k] for k in ("axes", "zip") if k in data}]
    elif "axes" in data or "zip" in data:
        raise MdofError(f"{name}: put 'axes' and 'zip' either at the top or in each [[grid]]")
    if not isinstance(grids, list) or not grids:
        raise MdofError(f"{name}: [[grid]] must be a non-empty array of tables")
    points: list[Point] = []
    axis_names: list[str] = []
    for gi, g in enumerate(grids):
        where = f"{name}: grid[{gi}]" if "grid" in data else f"{name}: axes"
        if not isinstance(g, dict):
            raise MdofError(f"{where}: expected a table ([[grid]]), got {g!r}")
        for k in g:
            if k not in _GRID_KEYS:
                raise schema.unknown_key(where, k, k, _GRID_KEYS)
        gname = str(g.get("name", gi if "grid" in data else ""))
        axes = _axes(g.get("axes"), base, where)
        base_ref = (None if SCENARIO_AXIS in axes and "scenario" not in g else
                    _scenario_ref(g.get("scenario", data.get("scenario")), base, f"{where}: scenario"))
        groups = _groups(axes, g.get("zip"), where)
        fixed = top_set + _set_list(g.get("set"), base, f"{where}.set") + list(overrides or [])
        for a in axes:
            if a not in axis_names:
                axis_names.append(a)
        size = math.prod(len(axes[g_[0]]) for g_ in groups)
        if len(points) + size > max_points:
            raise MdofError(f"{where}: {len(points) + size} points, more than the limit of "
                            f"{max_points} (raise it with --max-points)")
        for combo in itertools.product(*[range(len(axes[g_[0]])) for g_ in groups]):
            values = {a: axes[a][i] for g_, i in zip(groups, combo, strict=True) for a in g_}
            scen = values.get(SCENARIO_AXIS, base_ref)
            sets = fixed + [f"{a}={literal(v)}" for a, v in values.items() if a != SCENARIO_AXIS]
            points.append(Point(len(points), gname, scen, values, tuple(sets)))
    _check_names(points, name)
    return Sweep(name, str(data.get("description", "")), points, axis_names,
                 _reference(data.get("reference", {}), base, name), _reductions(data, name),
                 base, data)


def _check_names(points: list[Point], name: str) -> None:
    """A parameter the model does not have (a typo in an axis or a set) is refused before the
    sweep, not failed at every point: checked on the first point of each scenario."""
    from orchestrator.cosim.resolve import check_parameter_names

    seen: list[Any] = []
    for p in points:
        if p.scenario in seen:
            continue
        seen.append(p.scenario)
        try:
            s = sc.load(p.scenario, list(p.overrides))
        except MdofError:
            continue  # a point that does not load: its row says why
        try:
            check_parameter_names(s)
        except MdofError as exc:
            raise MdofError(f"{name}: {exc}") from None


def _reference(raw: Any, base: Path, name: str) -> Reference | None:
    if raw is False:
        return None
    if not isinstance(raw, dict) or set(raw) - {"scenario", "components"}:
        raise MdofError(f"{name}: reference: expected false or a table with scenario, components")
    comps = raw.get("components", ["ground"])
    if not isinstance(comps, list) or not all(isinstance(c, str) for c in comps):
        raise MdofError(f"{name}: reference.components: expected a list of component names")
    return Reference(_scenario_ref(raw.get("scenario", "uncontrolled"), base,
                                   f"{name}: reference.scenario"), tuple(comps))


def _reductions(data: dict[str, Any], name: str) -> list[str]:
    metrics = data.get("metrics", {})
    if not isinstance(metrics, dict) or set(metrics) - {"reductions"}:
        raise MdofError(f"{name}: metrics: expected a table with 'reductions' (patterns)")
    reductions = metrics.get("reductions", REDUCTIONS)
    if not isinstance(reductions, list) or not all(isinstance(r, str) for r in reductions):
        raise MdofError(f"{name}: metrics.reductions: expected a list of variable patterns")
    return list(reductions)
