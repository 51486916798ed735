"""Parameter sweeps on Dask distributed: resolve every point, run it, tabulate the results.

A sweep (:mod:`orchestrator.sweep.file`, format in ``docs/sweeps.md``) is a list of points, each
a base scenario with ``--set`` overrides. Every point is resolved here, on the client, so that a
bad point fails before anything runs; its FMU and record files are read here and travel to the
workers with the task (:mod:`orchestrator.sweep.worker`). Each point is measured against an
uncontrolled reference run with the same ground motion, computed once per sweep.
"""

from __future__ import annotations

import copy
import json
import logging
import os
import re
import signal
import sys
import time
import uuid
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager, nullcontext, suppress
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from orchestrator.cosim import interrupt
from orchestrator.cosim import scenario as sc
from orchestrator.cosim.output import claim
from orchestrator.cosim.resolve import FILE_PARAMETER, as_native, resolve_fmu
from orchestrator.cosim.results import default_out, package_versions
from orchestrator.errors import Interrupted, MdofError
from orchestrator.files import json_text, write_json
from orchestrator.host.archive import read_file, release_snapshots, scrub_sys_path
from orchestrator.sweep import worker as sweep_worker
from orchestrator.sweep.file import (  # noqa: F401  (the public names of a sweep, re-exported)
    REDUCTIONS,
    SCENARIO_AXIS,
    SWEEPS,
    Point,
    Reference,
    Sweep,
    list_sweeps,
    literal,
    load,
    matches,
    run_id,
)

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
        """What defines the run: the sha256 of its resolved scenario content (base scenario,
        extends, overrides) and of every file it reads (FMUs, records). A resumed run reruns
        when any of them changed."""
        import hashlib

        text = json.dumps(self.data, sort_keys=True, default=str)
        return [f"scenario:{hashlib.sha256(text.encode()).hexdigest()}", *sorted(self.blobs)]


def prepare(scenario: str | dict[str, Any], overrides: tuple[str, ...] | list[str] = (),
            kind: str = "point", id_: str | None = None,
            fmus: str = "pythonfmu") -> tuple[Task, sc.Scenario]:
    """Resolve one run on the client: its scenario data and every FMU and record it reads.

    ``fmus = "native"``: the components built from this source tree run on native FMUs, the
    point as a description file (:func:`orchestrator.cosim.resolve.as_native`); the FMU and
    the description file travel to the workers as any other file.

    Raises MdofError for a run that cannot start (bad key, missing FMU or file).
    """
    s = sc.load(scenario, list(overrides))
    data = copy.deepcopy(s.source)
    data["name"] = s.name
    if fmus == "native":
        s = as_native(s)
        for name, comp in s.components.items():
            if FILE_PARAMETER in comp.parameters:
                d = data["components"][name]
                d["fmu"] = comp.fmu
                d.setdefault("parameters", {})[FILE_PARAMETER] = comp.parameters[FILE_PARAMETER]
    elif fmus != "pythonfmu":
        raise MdofError(f"unknown FMU build {fmus!r}: pythonfmu or native")
    files, blobs = [], {}
    for name, comp in s.components.items():
        path = resolve_fmu(comp.fmu, s.base_dir).resolve()
        sha, blob = read_file(path)
        blobs[sha] = blob
        files.append((name, "fmu", sha, path.name))
        for pname, value in comp.parameters.items():
            f = sc.file_parameter(value, s.base_dir)
            if f is not None:
                sha, blob = read_file(f, bounded=True)
                blobs[sha] = blob
                files.append((name, pname, sha, f.name))
    rid = id_ or run_id(str(scenario), overrides)
    return Task(rid, kind, data, files, blobs), s


def _absolute(comp: sc.Component, base: Path | None) -> dict[str, Any]:
    """A resolved component as raw scenario data, its FMU and file parameters absolute."""
    params = {}
    for p, v in comp.parameters.items():
        f = sc.file_parameter(v, base)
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
    data.pop("parameter_sets", None)  # already applied: the components above are resolved
    for cname in ref.components:
        if cname not in s.components:
            raise MdofError(f"reference.components: the point has no component {cname!r}")
        if cname not in data["components"]:
            raise MdofError(f"reference.components: {ref.scenario} has no component {cname!r}")
        data["components"][cname] = _absolute(s.components[cname], s.base_dir)
    return data


def plan_tasks(sweep: Sweep, outputs: bool = False, fmus: str = "pythonfmu"
               ) -> tuple[dict[str, Task], dict[str, str], dict[int, str]]:
    """Resolve every point and reference run (on the ``fmus`` build, see :func:`prepare`).

    Returns
    -------
    tasks : dict
        id -> Task (each distinct run once; references first).
    failed : dict
        id -> error of the runs that failed to resolve (they are recorded, not run).
    refs : dict
        point index -> reference run id.
    """
    release_snapshots()  # one snapshot of the files per sweep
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
            task, s = prepare(p.scenario, p.overrides, fmus=fmus)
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
                    tasks[rid] = prepare(rdata, (), "reference", rid, fmus)[0]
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


_SCHEDULER = re.compile(r"^(tcp|tls|ws|wss)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.\-]+):(\d{1,5})$")


def check_scheduler(address: str) -> None:
    """Refuse a ``--scheduler`` that is not PROTOCOL://HOST:PORT."""
    m = _SCHEDULER.match(address)
    if not m or not 0 < int(m.group(3)) < 65536:
        raise MdofError(f"--scheduler {address!r}: expected tcp://HOST:PORT (or tls://, ws://, "
                        "wss://), a port 1-65535")


_SHARED: dict[int, Any] = {}  # workers -> the client of a LocalCluster kept by shared_pool


@contextmanager
def shared_pool(workers: int) -> Iterator[None]:
    """Keep one LocalCluster of ``workers`` processes for every sweep and batch run inside
    (a report's runs and its study start it once, not once each). 1 or fewer: nothing."""
    if workers <= 1 or workers in _SHARED:
        yield
        return
    with _client(workers, None) as client:
        _SHARED[workers] = client
        try:
            yield
        finally:
            _SHARED.pop(workers, None)


def shared_client(workers: int) -> Any | None:
    """The Dask client :func:`shared_pool` keeps for ``workers`` processes, else None."""
    return _SHARED.get(workers)


@contextmanager
def _client(workers: int | None, scheduler: str | None,
            log: Path | None = None) -> Iterator[Any]:
    """A Dask client: on ``scheduler``, or on a LocalCluster of ``workers`` processes (the
    one :func:`shared_pool` keeps, when it keeps one of that size).

    Quiet from start to teardown (an interrupt included): Dask's log records of this process go
    to ``log`` (None: nowhere), not to the terminal, and the worker processes never see SIGINT
    or SIGTERM (:func:`_signals_blocked`): this process stops them once it has written what was
    computed (docs/sweeps.md).
    """
    from orchestrator.sweep.dasklog import captured

    n = workers or os.cpu_count() or 1
    shared = None if scheduler else _SHARED.get(n)
    with captured(log) if log is not None or shared is None else nullcontext():
        if shared is not None:
            yield shared
            return
        with _new_client(n, scheduler, log) as client:
            interrupt.test_hook("pool")  # tests signal here: the workers up, nothing submitted
            yield client


@contextmanager
def _new_client(n: int, scheduler: str | None, log: Path | None) -> Iterator[Any]:
    """:func:`_client`'s new connection: to ``scheduler`` or a LocalCluster of ``n``, its
    workers' Dask log records appended to ``log`` (None: nowhere)."""
    from dask.distributed import Client, LocalCluster

    from orchestrator.sweep.dasklog import WorkerLog

    scrub_sys_path()  # worker processes inherit sys.path
    if scheduler:
        check_scheduler(scheduler)
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError, ValueError) as exc:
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
    if n > (os.cpu_count() or 1):
        print(f"mdof: warning: {n} workers on {os.cpu_count()} cores: the points share the cores "
              "and each runs slower", file=sys.stderr)
    # one worker process per core, one thread each: pythonfmu FMUs share one interpreter
    try:
        with warnings.catch_warnings(), _signals_blocked():
            warnings.simplefilter("ignore")  # Dask's port and memory notices: in dask.log
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.ERROR)
    except Exception as exc:
        raise MdofError(f"could not start a LocalCluster of {n} workers: {exc}") from None
    try:
        with Client(cluster) as client:
            client.register_plugin(WorkerLog(log))
            yield client
    finally:
        with interrupt.shielded():  # a second signal does not cut the teardown short
            interrupt.test_hook("close")
            cluster.close()


@contextmanager
def _signals_blocked() -> Iterator[None]:
    """SIGINT and SIGTERM blocked in this thread while inside; a signal that comes meanwhile
    is delivered after it.

    A LocalCluster started inside has its event-loop thread created here, so that thread and
    every thread it makes inherit the mask, and so do the worker processes they spawn (a mask
    survives fork and exec, and Python does not unblock it). A Ctrl-C, which the terminal
    sends to the whole process group, thus reaches this process only: without it each worker
    died of its own KeyboardInterrupt, printing a traceback, and the scheduler logged the lost
    workers. The nanny stops the workers at teardown (SIGKILL if one does not close).

    multiprocessing's resource tracker is started first: starting it unblocks both signals in
    the thread that starts it (``resource_tracker.ensure_running``), which would otherwise be
    the event-loop thread.
    """
    from multiprocessing import resource_tracker

    resource_tracker.ensure_running()
    sigs = {signal.SIGINT, signal.SIGTERM}
    old = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _default_out(name: str, resume: bool) -> Path:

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
        progress: bool | None = None, overrides: list[str] | None = None,
        fmus: str = "pythonfmu") -> SweepRun:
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
    fmus : str
        The FMU build that runs: ``pythonfmu`` (the design card's FMUs) or ``native`` (native
        FMUs, each point a description file: docs/native.md). The table's ``fmus`` column and
        ``sweep.json`` name it.

    Returns
    -------
    SweepRun
        ``table`` (pandas DataFrame, a row per point), the folder, counts and timing.
    """
    from tqdm import tqdm

    t0 = time.perf_counter()
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or not 0 <= workers <= 256):
        raise MdofError(f"workers = {workers!r}: expected an integer from 0 to 256 (or None: "
                        "one per core)")
    if scheduler is not None and not isinstance(scheduler, str):
        raise MdofError(f"scheduler = {scheduler!r}: expected 'tcp://HOST:PORT'")
    if scheduler:
        check_scheduler(scheduler)
    if not isinstance(sweep, Sweep):
        if isinstance(sweep, bool) or not isinstance(sweep, str | Path):
            raise MdofError(f"sweep: expected a Sweep, a shipped sweep name or a .toml path, "
                            f"got {type(sweep).__name__} {sweep!r:.60}")
        sweep = load(sweep, sc.check_overrides(overrides))
    elif sc.check_overrides(overrides):
        raise MdofError(f"{sweep.name}: a loaded Sweep takes no overrides: give its name or "
                        "path with them")
    out = Path(out) if out is not None else _default_out(sweep.name, resume)
    with claim(out):  # checked before any point is resolved, held until the tables
        log_path = out / "points.jsonl"
        if log_path.is_file() and not resume:
            raise MdofError(f"{out} already holds a sweep: use --resume or another --out")
        tasks, unresolved, refs = plan_tasks(sweep, outputs, fmus)
        rows = _read_rows(log_path) if resume else {}
        todo = [t for t in tasks.values() if t.id not in rows
                or rows[t.id].get("status") in ("failed", "interrupted")
                or rows[t.id].get("files") != t.file_key
                or (outputs and t.kind == "point" and not (out / "points" / f"{t.id}.parquet").is_file())]
        if log_path.is_file() and not log_path.read_bytes().endswith(b"\n"):
            with open(log_path, "a") as log:  # a line cut by an interruption stays a line of its own
                log.write("\n")
        write_json(out / "sweep.json", {**_provenance(sweep, refs), "fmus": fmus})
        with open(log_path, "a") as log, tqdm(total=len(todo), desc=sweep.name, unit="run",
                                              disable=None if progress is None else not progress,
                                              file=sys.stderr) as bar:
            def record(row: dict[str, Any]) -> None:
                series = row.pop("_outputs", None)
                if series is not None:
                    _write_series(out / "points" / f"{row['id']}.parquet", series)
                rows[row["id"]] = row
                log.write(json_text(row) + "\n")
                log.flush()
                interrupt.test_hook("sweep")  # tests signal here, a row on disk

            ref_ids = set(refs.values())
            for rid, err in unresolved.items():
                record({"id": rid, "kind": "reference" if rid in ref_ids else "point",
                        "status": "failed", "diverged": False, "error": err})
            if todo and workers == 0 and not scheduler:
                for t in todo:
                    row = sweep_worker.run_task(_payload(t), t.blobs)
                    if row["status"] == "interrupted" or interrupt.requested():
                        break  # not recorded: --resume runs it again
                    record({**row, "files": t.file_key})
                    bar.update()
            elif todo:
                with _client(workers, scheduler, out / "dask.log") as client:
                    _submit_all(client, todo, record, bar)
        table = results_table(sweep, rows, refs)
        table.insert(table.columns.get_loc("status"), "fmus", fmus)
        _write_tables(out, table, rows, refs)
        counts = {k: int(v) for k, v in table["status"].value_counts().items()}
        if interrupt.requested():
            done = sum(v for k, v in counts.items() if k != "missing")  # diverged ones too
            raise SweepInterrupted(interrupt.requested(), done, len(sweep.points),
                                   out / "results.csv")
        return SweepRun(table, out, len(todo), counts, time.perf_counter() - t0)


class SweepInterrupted(Interrupted):
    """A signal stopped a sweep after its table was written: ``done`` of ``total`` points
    finished (ok, diverged or failed: a row each; the others are missing), the table in
    ``table``. Jobs built on sweeps (the report, the study) say what it means
    for them; the message is ``mdof sweep``'s."""

    def __init__(self, signum: int, done: int, total: int, table: Path) -> None:
        self.done, self.total, self.table = done, total, table
        super().__init__(signum, f"interrupted by {interrupt.signal_name(signum)}: {done} of "
                                 f"{total} points done, table in {table} (--resume runs the rest)")


def _submit_all(client: Any, todo: list[Task], record: Callable[[dict], None], bar: Any) -> None:
    """Submit every task (files scattered once, by content) and record rows as they finish."""
    from dask.distributed import as_completed

    if interrupt.requested():  # before anything started: every point missing (see --resume)
        return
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
    # results gathered on the client's own thread as they come, not one round trip each
    for fut, res in as_completed(futures, with_results=True, raise_errors=False):
        if interrupt.requested():  # keep what finished; the rest is missing (see --resume)
            client.cancel(list(futures))
            break
        t = futures.pop(fut)
        row = _row_of(t, fut, res)
        fut.release()
        record({**row, "files": t.file_key})
        bar.update()


def _row_of(t: Task, fut: Any, res: Any) -> dict[str, Any]:
    """A finished task's row (``res``: its result, or ``(type, exception, traceback)`` when it
    raised): a task whose worker died or that could not run is a failed row naming why."""
    if fut.status != "error":
        return res
    exc = res[1]
    return {"id": t.id, "kind": t.kind, "status": "failed", "diverged": False,
            "error": f"{type(exc).__name__}: {exc}"}


def _write_series(path: Path, series: dict[str, Any]) -> None:
    """A point's time series as Parquet, each column in its own type (float64, int64,
    uint64, bool, string, binary: :meth:`~orchestrator.cosim.results.Result.frame`)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    series["frame"].to_parquet(path, index=False)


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
        rec["reference_status"] = ref.get("status", "missing") if rid else None
        reds: dict[str, float] = {}
        if r.get("status") == "ok" and ref.get("status") == "ok":
            for k, v in peaks.items():
                n = k[len("peak:"):]
                base = ref.get(k)
                if base and v is not None and any(matches(n, pat) for pat in sweep.reductions):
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

    return {"name": sweep.name, "description": sweep.description, "file": sweep.source,
            "axes": sweep.axes, "reductions": sweep.reductions,
            "reference": None if sweep.reference is None else vars(sweep.reference),
            "points": [{"point": p.index, "id": p.id, "grid": p.grid, "scenario": p.scenario,
                        "values": p.values, "overrides": list(p.overrides),
                        "reference": refs.get(p.index)} for p in sweep.points],
            "versions": package_versions()}
