"""The worker side of a sweep: materialize the files a task carries, run it, summarize it.

A worker process keeps the FMU instances of its last few FMU sets (``MAX_PLANS``): a point
whose components name the same FMU files (by content) as an earlier one reuses them through
``fmi2Reset`` (:func:`orchestrator.cosim.master.reset_plan`); a new FMU set is instantiated. A
point never raises: a failure becomes the row's ``status = "failed"`` with its error.
"""

from __future__ import annotations

import atexit
import copy
import hashlib
import os
import shutil
import socket
import tempfile
import time
from collections import OrderedDict
from pathlib import Path
from typing import Any

from orchestrator.cosim import master
from orchestrator.cosim import scenario as sc
from orchestrator.errors import MdofError

MAX_PLANS = 4
_PLANS: OrderedDict[tuple, master.Plan] = OrderedDict()
_DIR: Path | None = None


def _files_dir() -> Path:
    global _DIR
    if _DIR is None:
        _DIR = Path(tempfile.mkdtemp(prefix="mdof_sweep_"))
        atexit.register(shutil.rmtree, _DIR, True)
    return _DIR


def materialize(sha: str, name: str, blob: bytes) -> Path:
    """The worker-local copy of a file, ``<tmp>/<sha256>/<name>``, written once."""
    path = _files_dir() / sha / name
    if not (path.is_file() and path.stat().st_size == len(blob)):  # a copy cut short: again
        if hashlib.sha256(blob).hexdigest() != sha:
            raise MdofError(f"{name}: the file received does not match its sha256 {sha[:12]}")
        path.parent.mkdir(parents=True, exist_ok=True)
        part = path.with_name(f".{name}.{os.getpid()}.part")
        part.write_bytes(blob)
        os.replace(part, path)
    return path


def release() -> int:
    """Free every kept FMU instance of this process; returns how many plans were freed."""
    n = len(_PLANS)
    while _PLANS:
        _free(_PLANS.popitem(last=False)[1])
    return n


def _free(plan: master.Plan) -> None:
    for inst in plan.instances.values():
        inst.free()


def execute(s: sc.Scenario, key: tuple | None = None) -> tuple[Any, bool]:
    """Run ``s``, reusing kept instances of the same FMU set; returns (Result, reused).

    ``key`` is :func:`orchestrator.cosim.master.fmu_set` of ``s`` when the caller knows it.
    """
    key = key or master.fmu_set(s)
    plan = _PLANS.pop(key, None)
    reused = plan is not None
    plan = master.reset_plan(s, plan) if reused else master.build_plan(s)  # both free on error
    try:
        res = master.execute(s, plan, progress=False)
    except BaseException:
        _free(plan)
        raise
    if res.error or any(i.failed for i in plan.instances.values()):
        _free(plan)  # a failed FMU call may leave an instance unusable
    else:
        _PLANS[key] = plan
        while len(_PLANS) > MAX_PLANS:
            _free(_PLANS.popitem(last=False)[1])
    return res, reused


def run_task(task: dict[str, Any], blobs: dict[str, bytes]) -> dict[str, Any]:
    """Run one sweep task (see :class:`orchestrator.sweep.Task`); returns its result row."""
    t0, c0 = time.perf_counter(), time.process_time()
    row: dict[str, Any] = {"id": task["id"], "kind": task["kind"], "status": "failed",
                           "diverged": False, "error": None, "reused": False,
                           "worker": f"{socket.gethostname()}:{os.getpid()}"}
    try:
        data = copy.deepcopy(task["data"])  # the task's data stay what defines the run
        for comp, key, sha, name in task["files"]:
            path = str(materialize(sha, name, blobs[sha]))
            c = data["components"][comp]
            if key == "fmu":
                c["fmu"] = path
            else:
                c.setdefault("parameters", {})[key] = path
        s = sc.load(data)
        key = tuple((comp, sha) for comp, what, sha, _ in task["files"] if what == "fmu")
        res, row["reused"] = execute(s, key)
        # a run an FMU ended cleanly (terminated by ...) is ok, as for mdof run
        row["status"] = {"diverged": "diverged", "error": "failed",
                         "interrupted": "interrupted"}.get(res.status, "ok")
        row.update(diverged=res.diverged, error=res.message, steps=res.steps,
                   run_time_s=res.wall_time_s)
        for name, v in res.summary()["variables"].items():
            if "peak" in v:  # floating-point variables (others have no peak)
                row[f"peak:{name}"] = v["peak"]
                row[f"rms:{name}"] = v["rms"]
        if task.get("outputs"):  # every column in its own dtype (Result.frame)
            row["_outputs"] = {"frame": res.frame()}
    except MdofError as exc:
        row["error"] = str(exc)
    except Exception as exc:  # never let one point stop the others
        row["error"] = f"{type(exc).__name__}: {exc}"
    row["wall_time_s"] = time.perf_counter() - t0
    row["cpu_time_s"] = time.process_time() - c0  # < wall time: the core was shared
    return row
