"""Parameter sweeps: a sweep file names a base scenario and axes; the points run on Dask.

The sweep file format is documented in ``docs/sweeps.md``. A point is the base scenario with
``--set`` overrides (:func:`orchestrator.scenario.apply_override`): the sweep's ``set``, its
grid's ``set``, the command line's ``--set``, then one assignment per axis. The grid is the
product of the axes; ``zip`` pairs axes instead. Every point is resolved here, on the client,
so that a bad point fails before anything runs; its FMU and record files are read here and
travel to the workers with the task (:mod:`orchestrator.sweep_worker`).
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import logging
import math
import os
import re
import sys
import time
import tomllib
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import paths, sweep_worker
from . import scenario as sc
from .errors import MdofError
from .fmu_files import resolve_fmu

SWEEPS = paths.PACKAGE / "sweeps"
SCENARIO_AXIS = "scenario"  # the one axis that is not a --set key: it varies the base scenario
REDUCTIONS = ["frame.x[*]", "frame.drift[*]", "frame.a[*]"]
_KEYS = {"name", "description", "scenario", "set", "zip", "axes", "grid", "reference", "metrics"}
_GRID_KEYS = {"name", "scenario", "set", "zip", "axes"}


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
    """``value`` as the TOML scalar that :func:`orchestrator.scenario.parse_value` reads back."""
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
    try:
        return tomllib.loads(p.read_text()), p.resolve().parent, p.stem
    except tomllib.TOMLDecodeError as exc:
        raise MdofError(f"{p}: TOML syntax error: {exc}") from None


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
        if all(isinstance(x, int) for x in (a, b, h)):
            return [a + i * h for i in range(n)]
        return [float(f"{a + i * h:.12g}") for i in range(n)]
    n = spec["num"]
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise MdofError(f"{where}: num must be an integer >= 1, got {n!r}")
    if spec.get("log"):
        if a <= 0 or b <= 0:
            raise MdofError(f"{where}: a log range needs start and stop > 0")
        la, lb = math.log10(a), math.log10(b)
        vals = [10 ** (la + (lb - la) * i / (n - 1)) if n > 1 else a for i in range(n)]
    else:
        vals = [a + (b - a) * i / (n - 1) if n > 1 else a for i in range(n)]
    return [float(f"{v:.12g}") for v in vals]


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


def _set_list(raw: Any, where: str) -> list[str]:
    if raw is None:
        return []
    if not isinstance(raw, list) or not all(isinstance(s, str) and "=" in s for s in raw):
        raise MdofError(f"{where}: expected a list of \"KEY=VALUE\" strings")
    return list(raw)


def load(ref: str | Path, overrides: list[str] | None = None) -> Sweep:
    """Load a sweep (shipped name or TOML path) and expand its points.

    Parameters
    ----------
    ref : str or Path
        A shipped sweep name (``orchestrator/sweeps/NAME.toml``) or a path to a TOML file.
    overrides : list of str
        ``KEY=VALUE`` assignments applied to every point before the axes (``mdof sweep --set``).
    """
    data, base, stem = _read(ref)
    name = str(data.get("name", stem))
    unknown = set(data) - _KEYS
    if unknown:
        raise MdofError(f"{name}: unknown key(s) {', '.join(sorted(unknown))}; "
                        f"expected {', '.join(sorted(_KEYS))}")
    top_set = _set_list(data.get("set"), f"{name}: set")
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
        if not isinstance(g, dict) or set(g) - _GRID_KEYS:
            raise MdofError(f"{where}: unknown key(s) "
                            f"{', '.join(sorted(set(g) - _GRID_KEYS)) if isinstance(g, dict) else g}")
        gname = str(g.get("name", gi if "grid" in data else ""))
        axes = _axes(g.get("axes"), base, where)
        base_ref = (None if SCENARIO_AXIS in axes and "scenario" not in g else
                    _scenario_ref(g.get("scenario", data.get("scenario")), base, f"{where}: scenario"))
        groups = _groups(axes, g.get("zip"), where)
        fixed = top_set + _set_list(g.get("set"), f"{where}.set") + list(overrides or [])
        for a in axes:
            if a not in axis_names:
                axis_names.append(a)
        for combo in itertools.product(*[range(len(axes[g_[0]])) for g_ in groups]):
            values = {a: axes[a][i] for g_, i in zip(groups, combo, strict=True) for a in g_}
            scen = values.get(SCENARIO_AXIS, base_ref)
            sets = fixed + [f"{a}={literal(v)}" for a, v in values.items() if a != SCENARIO_AXIS]
            points.append(Point(len(points), gname, scen, values, tuple(sets)))
    return Sweep(name, str(data.get("description", "")), points, axis_names,
                 _reference(data.get("reference", {}), base, name), _reductions(data, name),
                 base, data)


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


# -- client side: resolve a run and collect the files it needs ------------------------------

@dataclass
class Task:
    """What one worker task gets: resolved scenario data and the files it names."""

    id: str
    kind: str  # "point" or "reference"
    data: dict[str, Any]
    files: list[tuple[str, str, str, str]]  # (component, "fmu" or parameter, sha256, file name)
    blobs: dict[str, bytes]  # sha256 -> the file's bytes, read once (what is hashed is sent)
    ref: str | None = None  # the reference run's id (points)
    outputs: bool = False

    @property
    def file_key(self) -> list[str]:
        """The sha256 of every file the run reads: a resumed run reruns when one changed."""
        return sorted(self.blobs)


_FILES: dict[tuple[str, int, int], tuple[str, bytes]] = {}


def read_file(path: Path) -> tuple[str, bytes]:
    """(sha256, bytes) of a file, read once per (path, mtime, size): a snapshot that stays
    consistent if the file is rebuilt while the sweep runs."""
    st = path.stat()
    key = (str(path.resolve()), st.st_mtime_ns, st.st_size)
    if key not in _FILES:
        blob = path.read_bytes()
        _FILES[key] = (hashlib.sha256(blob).hexdigest(), blob)
    return _FILES[key]


def _file_param(value: Any, base: Path | None) -> Path | None:
    if not isinstance(value, str) or not value or "\n" in value:
        return None
    p = Path(value)
    if not p.is_absolute() and base is not None:
        p = base / p
    try:
        return p.resolve() if p.is_file() else None
    except OSError:
        return None


def prepare(scenario: str | dict[str, Any], overrides: tuple[str, ...] | list[str] = (),
            kind: str = "point", id_: str | None = None) -> tuple[Task, sc.Scenario]:
    """Resolve one run on the client: its scenario data and every FMU and record it reads.

    Raises MdofError for a run that cannot start (bad key, missing FMU or file).
    """
    s = sc.load(scenario, list(overrides))
    data = copy.deepcopy(s.source)
    data["name"] = s.name
    files, blobs = [], {}
    for name, comp in s.components.items():
        path = resolve_fmu(comp.fmu, s.base_dir).resolve()
        sha, blob = read_file(path)
        blobs[sha] = blob
        files.append((name, "fmu", sha, path.name))
        for pname, value in comp.parameters.items():
            f = _file_param(value, s.base_dir)
            if f is not None:
                sha, blob = read_file(f)
                blobs[sha] = blob
                files.append((name, pname, sha, f.name))
    rid = id_ or run_id(str(scenario), overrides)
    return Task(rid, kind, data, files, blobs), s


def _absolute(comp: sc.Component, base: Path | None) -> dict[str, Any]:
    """A resolved component as raw scenario data, its FMU and file parameters absolute."""
    params = {}
    for p, v in comp.parameters.items():
        f = _file_param(v, base)
        params[p] = str(f) if f is not None else v
    return {"fmu": str(resolve_fmu(comp.fmu, base).resolve()), "step_multiple": comp.step_multiple,
            "parameters": params}


def reference_data(ref: Reference, s: sc.Scenario) -> dict[str, Any]:
    """The reference run of point ``s``: the reference scenario with the point's experiment
    (start, stop, step, output interval) and the point's copies of ``ref.components``
    (FMU, step multiple and every resolved parameter, replacing the reference's own)."""
    r = sc.load(ref.scenario)
    data = copy.deepcopy(r.source)
    data["name"] = r.name
    data["experiment"] = {"start": s.start, "stop": s.stop, "step": s.step,
                          "output_interval": s.output_interval or s.step}
    for cname, comp in r.components.items():
        data["components"][cname] = _absolute(comp, r.base_dir)
    for sdata in data.get("parameter_sets", {}).values():  # already applied above
        sdata["apply_to"] = []
    for cname in ref.components:
        if cname not in s.components:
            raise MdofError(f"reference.components: the point has no component {cname!r}")
        if cname not in data["components"]:
            raise MdofError(f"reference.components: {ref.scenario} has no component {cname!r}")
        data["components"][cname] = _absolute(s.components[cname], s.base_dir)
    return data


def plan_tasks(sweep: Sweep, outputs: bool = False
               ) -> tuple[dict[str, Task], dict[str, str], dict[int, str]]:
    """Resolve every point and reference run.

    Returns
    -------
    tasks : dict
        id -> Task (each distinct run once; references first).
    failed : dict
        id -> error of the runs that failed to resolve (they are recorded, not run).
    refs : dict
        point index -> reference run id.
    """
    _FILES.clear()  # one snapshot of the files per sweep
    tasks: dict[str, Task] = {}
    failed: dict[str, str] = {}
    refs: dict[int, str] = {}
    points: dict[str, Task] = {}
    for p in sweep.points:
        if p.id in points or p.id in failed:
            if p.id in points and points[p.id].ref:
                refs[p.index] = points[p.id].ref
            continue
        try:
            task, s = prepare(p.scenario, p.overrides)
        except MdofError as exc:
            failed[p.id] = str(exc)
            continue
        task.outputs = outputs
        points[p.id] = task
        if sweep.reference is not None:
            try:
                rdata = reference_data(sweep.reference, s)
                rid = run_id(sweep.reference.scenario,
                             [json.dumps(rdata, sort_keys=True, default=str)])
                if rid not in tasks and rid not in failed:
                    tasks[rid] = prepare(rdata, (), "reference", rid)[0]
            except MdofError as exc:
                rid = run_id(sweep.reference.scenario, [p.id])
                failed[rid] = f"reference run: {exc}"
            task.ref = refs[p.index] = rid
    tasks.update(points)
    return tasks, failed, refs


# -- running a sweep ------------------------------------------------------------------------

@dataclass
class SweepRun:
    """What :func:`run` did: the results table and where it is."""

    table: Any  # pandas.DataFrame, one row per point
    out: Path
    ran: int  # runs executed now (points and references); the rest were resumed
    counts: dict[str, int]  # status -> points
    wall_time_s: float


def _payload(t: Task) -> dict[str, Any]:
    return {"id": t.id, "kind": t.kind, "data": t.data, "files": t.files, "outputs": t.outputs}


@contextmanager
def _client(workers: int | None, scheduler: str | None) -> Iterator[Any]:
    """A Dask client: on ``scheduler``, or on a LocalCluster of ``workers`` processes."""
    from dask.distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError) as exc:
            raise MdofError(f"--scheduler {scheduler}: cannot connect: {exc}") from None
        try:
            client.wait_for_workers(1, timeout=60)
        except TimeoutError:
            client.close()
            raise MdofError(f"--scheduler {scheduler}: no worker joined within 60 s") from None
        try:
            yield client
        finally:
            with suppress(Exception):
                client.run(sweep_worker.release)
            client.close()
        return
    n = workers or os.cpu_count() or 1
    # one worker process per core, one thread each: pythonfmu FMUs share one interpreter
    try:
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR)
    except Exception as exc:
        raise MdofError(f"could not start a LocalCluster of {n} workers: {exc}") from None
    try:
        with Client(cluster) as client:
            yield client
    finally:
        cluster.close()


def _default_out(name: str, resume: bool) -> Path:
    from .commands import default_out

    if resume:
        done = sorted(Path("results").glob(f"{name}-*/points.jsonl"))
        if not done:
            raise MdofError(f"--resume: no earlier run of {name!r} under results/; give --out")
        return done[-1].parent
    return default_out(name)


def _read_rows(path: Path) -> dict[str, dict[str, Any]]:
    rows: dict[str, dict[str, Any]] = {}
    if path.is_file():
        for line in path.read_text().splitlines():
            if line.strip():
                try:
                    row = json.loads(line)
                except json.JSONDecodeError:
                    continue  # a line cut by an interruption
                rows[row["id"]] = row
    return rows


def run(sweep: Sweep | str | Path, out: str | Path | None = None, workers: int | None = None,
        scheduler: str | None = None, resume: bool = False, outputs: bool = False,
        progress: bool | None = None, overrides: list[str] | None = None) -> SweepRun:
    """Run a sweep on Dask distributed and write its results table.

    Parameters
    ----------
    sweep : Sweep, str or Path
        A loaded sweep, a shipped sweep name or a TOML path.
    out : str or Path
        Results folder (default ``results/<sweep>-<UTC time>``; with ``resume``, the latest).
    workers : int
        Worker processes of the embedded LocalCluster (default: one per core); 0 runs the
        points in this process, one after the other (no Dask).
    scheduler : str
        ``tcp://host:port`` of an existing Dask scheduler (``workers`` is then ignored).
    resume : bool
        Skip the runs already recorded in ``out/points.jsonl``; failed ones, and those whose
        FMU or record files changed since, run again.
    outputs : bool
        Also write every point's time series to ``out/points/<id>.parquet``.
    progress : bool or None
        A progress bar on stderr (None: on a terminal).
    overrides : list of str
        ``KEY=VALUE`` applied to every point (when ``sweep`` is a name or path).

    Returns
    -------
    SweepRun
        ``table`` (pandas DataFrame, a row per point), the folder, counts and timing.
    """
    from tqdm import tqdm

    t0 = time.perf_counter()
    if not isinstance(sweep, Sweep):
        sweep = load(sweep, overrides)
    out = Path(out) if out is not None else _default_out(sweep.name, resume)
    log_path = out / "points.jsonl"
    if log_path.is_file() and not resume:
        raise MdofError(f"{out} already holds a sweep: use --resume or another --out")
    tasks, unresolved, refs = plan_tasks(sweep, outputs)
    rows = _read_rows(log_path) if resume else {}
    todo = [t for t in tasks.values() if t.id not in rows or rows[t.id].get("status") == "failed"
            or rows[t.id].get("files") != t.file_key
            or (outputs and t.kind == "point" and not (out / "points" / f"{t.id}.parquet").is_file())]
    out.mkdir(parents=True, exist_ok=True)
    if log_path.is_file() and not log_path.read_bytes().endswith(b"\n"):
        with open(log_path, "a") as log:  # a line cut by an interruption stays a line of its own
            log.write("\n")
    (out / "sweep.json").write_text(json.dumps(_provenance(sweep, refs), indent=2, default=str))
    with open(log_path, "a") as log, tqdm(total=len(todo), desc=sweep.name, unit="run",
                                          disable=None if progress is None else not progress,
                                          file=sys.stderr) as bar:
        def record(row: dict[str, Any]) -> None:
            series = row.pop("_outputs", None)
            if series is not None:
                _write_series(out / "points" / f"{row['id']}.parquet", series)
            rows[row["id"]] = row
            log.write(json.dumps(row, default=str) + "\n")
            log.flush()

        ref_ids = set(refs.values())
        for rid, err in unresolved.items():
            record({"id": rid, "kind": "reference" if rid in ref_ids else "point",
                    "status": "failed", "diverged": False, "error": err})
        if todo and workers == 0 and not scheduler:
            for t in todo:
                record({**sweep_worker.run_task(_payload(t), t.blobs), "files": t.file_key})
                bar.update()
        elif todo:
            with _client(workers, scheduler) as client:
                _submit_all(client, todo, record, bar)
    table = results_table(sweep, rows, refs)
    _write_tables(out, table, rows, refs)
    counts = {k: int(v) for k, v in table["status"].value_counts().items()}
    return SweepRun(table, out, len(todo), counts, time.perf_counter() - t0)


def _submit_all(client: Any, todo: list[Task], record: Callable[[dict], None], bar: Any) -> None:
    """Submit every task (files scattered once, by content) and record rows as they finish."""
    from dask.distributed import as_completed

    files = {sha: b for t in todo for sha, b in t.blobs.items()}
    blobs = client.scatter({f"mdof-file-{sha}": b for sha, b in files.items()},
                           broadcast=True, hash=False)
    futures = {}
    for t in todo:
        fut = client.submit(sweep_worker.run_task, _payload(t),
                            {sha: blobs[f"mdof-file-{sha}"] for sha in t.blobs},
                            key=f"mdof-{t.kind}-{t.id}-{uuid.uuid4().hex[:8]}", pure=False,
                            priority=1 if t.kind == "reference" else 0)
        futures[fut] = t
    for fut in as_completed(futures):
        t = futures.pop(fut)
        try:
            row = fut.result()
        except Exception as exc:  # the worker died or the task could not run: record it
            row = {"id": t.id, "kind": t.kind, "status": "failed", "diverged": False,
                   "error": f"{type(exc).__name__}: {exc}"}
        fut.release()
        record({**row, "files": t.file_key})
        bar.update()


def _write_series(path: Path, series: dict[str, Any]) -> None:
    import pandas as pd

    path.parent.mkdir(parents=True, exist_ok=True)
    df = pd.DataFrame(series["data"], columns=series["names"])
    df.insert(0, "time", series["time"])
    df.to_parquet(path, index=False)


def results_table(sweep: Sweep, rows: dict[str, dict[str, Any]], refs: dict[int, str]) -> Any:
    """One row per point: axis values, status, timing, peaks, reductions (%) and efficiencies.

    ``red_pct:VAR = 100 (1 - peak / reference peak)`` for every peak matching the sweep's
    reduction patterns (Table 5-III's "Red."); ``eff_pct:GROUP`` averages them over floors
    (its "Effi."), ``efficiency_pct`` over all of them. Only points that ran to the end
    (status ok) against a reference that did too get reductions.
    """
    import pandas as pd

    recs = []
    grids = len({p.grid for p in sweep.points}) > 1
    for p in sweep.points:
        r = rows.get(p.id, {"status": "missing"})
        rec: dict[str, Any] = {"point": p.index}
        if grids:
            rec["grid"] = p.grid
        rec["scenario"] = p.scenario
        for a in sweep.axes:
            if a != SCENARIO_AXIS:
                rec[a] = p.values.get(a)
        rec["id"] = p.id
        for k in ("status", "diverged", "error", "wall_time_s", "cpu_time_s", "run_time_s", "steps",
                  "worker", "reused"):
            rec[k] = r.get(k)
        peaks = {k: v for k, v in r.items() if k.startswith("peak:")}
        rec.update(peaks)
        rid = refs.get(p.index)
        rec["reference"] = rid
        ref = rows.get(rid or "", {})
        reds: dict[str, float] = {}
        if r.get("status") == "ok" and ref.get("status") == "ok":
            for k, v in peaks.items():
                n = k[len("peak:"):]
                base = ref.get(k)
                if base and any(matches(n, pat) for pat in sweep.reductions):
                    reds[n] = 100.0 * (1.0 - v / base)
        groups: dict[str, list[float]] = {}
        for n, v in reds.items():
            rec[f"red_pct:{n}"] = v
            groups.setdefault(n.split("[", 1)[0], []).append(v)
        for g, vs in groups.items():
            rec[f"eff_pct:{g}"] = sum(vs) / len(vs)
        rec["efficiency_pct"] = sum(reds.values()) / len(reds) if reds else float("nan")
        recs.append(rec)
    return pd.DataFrame.from_records(recs)


def _arrow_safe(df: Any) -> Any:
    """Object columns of mixed types (axis values) become strings for Parquet."""
    df = df.copy()
    for c in df.columns:
        if df[c].dtype == object:
            kinds = {type(v) for v in df[c] if v is not None and v == v}
            if len(kinds) > 1:
                df[c] = [None if v is None or v != v else str(v) for v in df[c]]
    return df


def _write_tables(out: Path, table: Any, rows: dict[str, dict[str, Any]],
                  refs: dict[int, str]) -> None:
    import pandas as pd

    table.to_csv(out / "results.csv", index=False)
    _arrow_safe(table).to_parquet(out / "results.parquet", index=False)
    ref_rows = [rows.get(rid, {"id": rid, "status": "missing"}) for rid in dict.fromkeys(refs.values())]
    if ref_rows:
        pd.DataFrame.from_records(ref_rows).to_csv(out / "references.csv", index=False)


def _provenance(sweep: Sweep, refs: dict[int, str]) -> dict[str, Any]:
    from .results import package_versions

    return {"name": sweep.name, "description": sweep.description, "file": sweep.source,
            "axes": sweep.axes, "reductions": sweep.reductions,
            "reference": None if sweep.reference is None else vars(sweep.reference),
            "points": [{"point": p.index, "id": p.id, "grid": p.grid, "scenario": p.scenario,
                        "values": p.values, "overrides": list(p.overrides),
                        "reference": refs.get(p.index)} for p in sweep.points],
            "versions": package_versions()}
