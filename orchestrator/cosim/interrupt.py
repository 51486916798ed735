"""SIGINT / SIGTERM as a flag the stepping loop and the sweep engine check between steps.

The handler only records the signal: a KeyboardInterrupt raised inside a pythonfmu
``doStep`` would come back as an FMU error. A second signal while the first is still being
honoured raises :class:`~orchestrator.errors.Interrupted` at once, except once the stepping
loop has stopped for the first (:func:`hold`) and inside :func:`shielded` (a command writing
what it computed: summary.json, the last rows).

``MDOF_TEST_HOOK=init|step|write`` (tests only) makes a run pause at that point, announcing
``mdof-test-hook: POINT`` on stderr, until a signal arrives (at most 60 s).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

from orchestrator.errors import Interrupted

_received: list[int] = []
_shield: list[bool] = []


def _handler(signum, _frame) -> None:
    if _received and not _shield:
        raise Interrupted(signum)
    if not _received:
        _received.append(signum)


def hold() -> None:
    """Once a signal was honoured (the stepping loop stopped for it), further signals are only
    recorded until :func:`handled` ends: what was computed is written in full."""
    if _received and not _shield:
        _shield.append(True)


@contextmanager
def shielded() -> Iterator[None]:
    """Inside, a second signal is recorded only: what was computed is written in full."""
    _shield.append(True)
    try:
        yield
    finally:
        _shield.pop()


def requested() -> int | None:
    """The signal number that asked us to stop, or None."""
    return _received[0] if _received else None


def flag() -> list[int]:
    """The list the handler appends the signal to: ``if flag:`` is the cheapest check."""
    return _received


def signal_name(signum: int) -> str:
    return signal.Signals(signum).name


def hooked(point: str) -> bool:
    """Whether ``MDOF_TEST_HOOK`` asks for a pause at ``point``."""
    return os.environ.get("MDOF_TEST_HOOK") == point


def check() -> None:
    """Raise Interrupted if a signal asked us to stop."""
    if _received:
        raise Interrupted(_received[0])


@contextmanager
def handled() -> Iterator[None]:
    """SIGINT and SIGTERM set the flag while inside (main thread only; else no change)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.signal(s, _handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        _received.clear()
        _shield.clear()


def test_hook(point: str) -> None:
    """Pause here while ``MDOF_TEST_HOOK`` names ``point`` (see the module docstring)."""
    if os.environ.get("MDOF_TEST_HOOK") != point:
        return
    sys.stderr.write(f"mdof-test-hook: {point}\n")
    sys.stderr.flush()
    t0 = time.monotonic()
    while not _received and time.monotonic() - t0 < 60:
        time.sleep(0.01)
