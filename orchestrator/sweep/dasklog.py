"""Dask's log records, in the client process and in every worker process, go to a file (or
nowhere), never to the terminal: after an interrupt the teardown races (a worker's heartbeat
meets the closed scheduler: ``distributed.worker - ERROR - Failed to communicate with
scheduler during heartbeat`` and a ``Stream is closed`` traceback), and the worker processes
write to the terminal's stderr. docs/sweeps.md."""

from __future__ import annotations

import logging
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from distributed import WorkerPlugin

LOGGERS = ("distributed", "dask", "tornado", "asyncio")


@contextmanager
def captured(path: str | Path | None) -> Iterator[None]:
    """Inside, this process's Dask log records go to ``path`` (appended; None: nowhere)."""
    handler, saved = _install(path)
    try:
        yield
    finally:
        for lg, handlers, prop in saved:
            lg.handlers[:] = handlers
            lg.propagate = prop
        handler.close()


def _install(path: str | Path | None) -> tuple[logging.Handler, list[tuple[Any, list, bool]]]:
    """Dask's loggers write to ``path`` only (None: nowhere); the handler and what to
    restore."""
    handler = logging.FileHandler(path) if path is not None else logging.NullHandler()
    handler.setFormatter(logging.Formatter("%(asctime)s %(process)d %(name)s %(levelname)s "
                                           "%(message)s"))
    loggers = [logging.getLogger(n) for n in LOGGERS]
    saved = [(lg, lg.handlers[:], lg.propagate) for lg in loggers]
    for lg in loggers:
        lg.handlers[:] = [handler]
        lg.propagate = False
    return handler, saved


class WorkerLog(WorkerPlugin):
    """Registered on a client: each worker process, those started later too, writes its Dask
    log records as :func:`captured` does, to the end of the process (never restored: a worker
    closing logs its failed heartbeats after its plugins are gone)."""

    name = "mdof-worker-log"

    def __init__(self, path: str | Path | None) -> None:
        self.path = None if path is None else str(path)

    def setup(self, worker: Any) -> None:
        _install(self.path)
