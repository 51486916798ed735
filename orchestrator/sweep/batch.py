"""Batches of runs on one persistent executor: a Dask cluster or this process.

A sweep (:mod:`orchestrator.sweep.engine`) knows all of its points up front; an iterative
method (a finite-difference Jacobian, a line search) knows only the next few. :class:`Batch`
keeps one executor open across such rounds: each call of :meth:`Batch.run` resolves its runs on
the client exactly as a sweep point (:func:`orchestrator.sweep.engine.prepare`: a bad run fails
before anything starts), sends each FMU and record file to the workers once per batch (by
content), and returns the workers' result rows (:func:`orchestrator.sweep.worker.run_task`: status,
``peak:VAR`` and ``rms:VAR`` of every recorded variable) in the order of the runs.
"""

from __future__ import annotations

import uuid
from collections.abc import Sequence
from contextlib import ExitStack
from typing import Any

from orchestrator.cosim import interrupt
from orchestrator.sweep import worker as sweep_worker
from orchestrator.sweep.engine import Task, _client, _payload, prepare

#: one run: a scenario (shipped name, TOML path or raw data) and its ``--set`` overrides
Run = tuple[str | dict[str, Any], Sequence[str]]


class Batch:
    """Runs lists of scenario runs, on ``workers`` Dask worker processes or in this process.

    Parameters
    ----------
    workers : int
        Worker processes of an embedded Dask LocalCluster; 1 or fewer runs everything in this
        process, one run after the other (no Dask; FMU instances are reused between runs).
    scheduler : str or None
        ``tcp://host:port`` of an existing Dask scheduler instead (``workers`` is then ignored).
    fmus : str
        The FMU build the runs use: ``pythonfmu`` or ``native`` (a run as a description file,
        :func:`orchestrator.sweep.engine.prepare`).

    Use as a context manager; the cluster starts on entry and stops on exit.
    """

    def __init__(self, workers: int = 1, scheduler: str | None = None,
                 fmus: str = "pythonfmu") -> None:
        self.workers = workers
        self.scheduler = scheduler
        self.fmus = fmus
        self.runs = 0  # runs executed so far
        self.client: Any = None
        self._stack = ExitStack()
        self._scattered: dict[str, Any] = {}  # sha256 -> the future of the file's bytes

    @property
    def parallel(self) -> bool:
        """True when the runs go to Dask workers."""
        return bool(self.scheduler) or self.workers > 1

    def __enter__(self) -> Batch:
        if self.parallel:
            self.client = self._stack.enter_context(_client(self.workers, self.scheduler))
        return self

    def __exit__(self, *exc: object) -> None:
        self.client = None
        self._scattered.clear()
        self._stack.close()
        sweep_worker.release()  # the kept FMU instances of in-process runs

    def prepare(self, runs: Sequence[Run]) -> list[Task]:
        """Resolve every run on the client (raises MdofError for one that cannot start)."""
        return [prepare(scn, list(ov), "point", f"run-{self.runs + i}", self.fmus)[0]
                for i, (scn, ov) in enumerate(runs)]

    def run(self, runs: Sequence[Run]) -> list[dict[str, Any]]:
        """Execute ``runs``; returns one result row per run, in their order."""
        tasks = self.prepare(runs)
        self.runs += len(tasks)
        if not self.parallel:
            return [sweep_worker.run_task(_payload(t), t.blobs) for t in tasks]
        new = {sha: b for t in tasks for sha, b in t.blobs.items() if sha not in self._scattered}
        if new:
            fut = self.client.scatter({f"mdof-file-{sha}": b for sha, b in new.items()},
                                      broadcast=True, hash=False)
            self._scattered.update({sha: fut[f"mdof-file-{sha}"] for sha in new})
        futures = [self.client.submit(sweep_worker.run_task, _payload(t),
                                      {sha: self._scattered[sha] for sha in t.blobs},
                                      key=f"mdof-batch-{t.id}-{uuid.uuid4().hex[:8]}", pure=False)
                   for t in tasks]
        rows = []
        for t, fut in zip(tasks, futures, strict=True):
            if interrupt.requested():  # SIGINT / SIGTERM: the rest cancelled, as a run stops
                fut.cancel()
                rows.append({"id": t.id, "kind": t.kind, "status": "interrupted",
                             "diverged": False, "error": "interrupted"})
                continue
            try:
                rows.append(fut.result())
            except Exception as exc:  # the worker died or the task could not run
                rows.append({"id": t.id, "kind": t.kind, "status": "failed", "diverged": False,
                             "error": f"{type(exc).__name__}: {exc}"})
            fut.release()
            interrupt.test_hook("sweep")  # tests signal here, a result in
        return rows
