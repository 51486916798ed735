"""SIGINT / SIGTERM as a flag the stepping loop and the sweep engine check between steps.

The handler only records the signal: a KeyboardInterrupt raised inside a pythonfmu
``doStep`` would come back as an FMU error. A second signal while the first is still being
honoured raises :class:`~orchestrator.errors.Interrupted` at once, except once the stepping
loop has stopped for the first (:func:`hold`) and inside :func:`shielded` (a command writing
what it computed: summary.json, the last rows).

``MDOF_TEST_HOOK=init|step|write|sweep|robust`` (tests only; ``sweep``: after a sweep's row
is written, ``robust``: after a chunk of ``mdof robust``'s samples) makes a run pause at that
point, announcing ``mdof-test-hook: POINT`` on stderr, until a signal arrives (at most 60 s).
"""

from __future__ import annotations

import ctypes
import signal
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from orchestrator import environment
from orchestrator.errors import Interrupted

_received: list[int] = []
_in_c: list[Any] = []  # the engine library while its C handler is installed (in_c)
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
    return environment.get("MDOF_TEST_HOOK") == point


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
    """Pause here while ``MDOF_TEST_HOOK`` names ``point`` (see the module docstring); while
    the compiled engine's handler is installed (:func:`in_c`), until it received a signal."""
    if environment.get("MDOF_TEST_HOOK") != point:
        return
    sys.stderr.write(f"mdof-test-hook: {point}\n")
    sys.stderr.flush()
    t0 = time.monotonic()
    while not requested_in_c() and time.monotonic() - t0 < 60:
        time.sleep(0.01)


def requested_in_c() -> int | None:
    """:func:`requested`, or while the compiled engine's handler is installed, its signal."""
    if _received:
        return _received[0]
    return (_in_c[0].mdof_signal_received(None) or None) if _in_c else None


def catching() -> bool:
    """Whether SIGINT goes to this module's handler now (inside :func:`handled`)."""
    return (threading.current_thread() is threading.main_thread()
            and signal.getsignal(signal.SIGINT) is _handler)


@contextmanager
def in_c(lib: Any) -> Iterator[None]:
    """While the compiled engine runs: when :func:`catching`, SIGINT and SIGTERM go to its C
    handler (``mdof_signals_install``), which only counts them, so that Python code called
    from C (pythonfmu) never sees a KeyboardInterrupt; after it, the old handlers are back and
    the first signal is recorded here as if this module's handler had received it (a second
    one raises :class:`~orchestrator.errors.Interrupted`, as the handler does)."""
    if not catching():
        yield
        return
    if lib.mdof_signals_install(_received[0] if _received else 0) != 0:
        yield
        return
    _in_c.append(lib)
    try:
        yield
    finally:
        _in_c.clear()
        lib.mdof_signals_restore()
        count = ctypes.c_int(0)
        signum = lib.mdof_signal_received(ctypes.byref(count))
        if signum and not _received:
            _received.append(signum)
            if count.value > 1:
                raise Interrupted(signum)
