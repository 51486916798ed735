"""Real-time pacing of the stepping loop (``mdof run SCENARIO --realtime [FACTOR]``).

The schedule is absolute: communication point k (t_k = start + k h) is due at wall time
``w0 + (t_k - start) / factor``, w0 the wall time of point 0, ``factor`` simulated seconds per
wall second. A point reached before it is due waits (sleep, then a short spin for the last
:data:`SPIN` seconds); a point reached after it is due runs at once. Nothing runs ahead of its
time to make up for a late point: after a late point the following ones run back to back only
as long as they are overdue, then the loop is on schedule again. Lateness of point k = the wall
time its work started minus its due time (>= 0); it misses its deadline when its work (the
exchange and the steps from t_k) ends after point k + 1 is due. Policy and figures:
``docs/master.md``.
"""

from __future__ import annotations

import math
import time

import numpy as np

from orchestrator.errors import MdofError

#: the last part of a wait that is spun instead of slept (s): sleep wakes up late by up to a
#: few hundred microseconds on a loaded machine
SPIN = 0.0005
#: with SCHED_FIFO granted (--realtime-priority) the spin is at most this share of the period:
#: an RT thread's sleep has no timer slack and preempts every normal thread, and spinning SPIN
#: kept it busy through every wait once the period is SPIN or less (factor >= 2 at 1 ms steps),
#: so that the kernel's RT throttling (sched_rt_runtime_us, 95 % by default) stopped it for
#: 50 ms each second, and on 2 CPUs it left one to everything else (docs/master.md)
SPIN_SHARE_FIFO = 0.25
#: the longest single sleep of a wait (s): a signal (SIGINT, SIGTERM) is honoured within it
NAP = 0.02
#: the factors a run can be paced at: from a millionth of real time (a 10 s run lasts 116
#: days) to a million times real time (1 ms steps due every nanosecond: unpaced in effect)
FACTOR_MIN, FACTOR_MAX = 1e-6, 1e6


def check_factor(factor: object, what: str = "realtime") -> float:
    """``factor`` as a float; MdofError unless a number in [FACTOR_MIN, FACTOR_MAX]."""
    if isinstance(factor, bool) or not isinstance(factor, int | float) \
            or not math.isfinite(factor) or not FACTOR_MIN <= factor <= FACTOR_MAX:
        raise MdofError(f"{what} = {factor!r}: the factor (simulated s per wall s) must be a "
                        f"number from {FACTOR_MIN:g} to {FACTOR_MAX:g}")
    return float(factor)


class Pacer:
    """Waits for each communication point's due time and records lateness.

    Parameters
    ----------
    h : float
        The communication step (s).
    factor : float
        Simulated seconds per wall second (> 0; 1.0: real time).
    n_points : int
        Communication points of the run (steps + 1).
    stop : list, optional
        A wait returns early once this is non-empty (the interrupt flag,
        :func:`orchestrator.cosim.interrupt.flag`): it sleeps at most :data:`NAP` at a time.
    """

    def __init__(self, h: float, factor: float, n_points: int,
                 stop: list | None = None) -> None:
        if not factor > 0:
            raise ValueError(f"realtime factor must be > 0, got {factor}")
        self.period = h / factor  # wall seconds per step
        self.factor = factor
        self.late = np.zeros(n_points)
        self.ends = np.zeros(n_points)
        self.n = 0
        self.w0 = 0.0
        self.stop = stop if stop is not None else []
        #: the compiled engine's stepping thread in the paced loop: minor and major page
        #: faults, involuntary context switches, CPU time (s; None: the Python loop)
        self.thread: tuple[int, int, int, float] | None = None

    def wait(self, k: int) -> None:
        """Return when point ``k`` is due (at once if it is overdue, or once ``stop`` is
        non-empty); record its lateness (0 when it returned early)."""
        now = time.perf_counter()
        if k == 0:
            self.w0 = now
        else:
            self.ends[k - 1] = now
        due = self.w0 + k * self.period
        stop = self.stop
        while (rest := due - now) > SPIN and not stop:
            time.sleep(min(rest - SPIN, NAP))
            now = time.perf_counter()
        while not stop and (now := time.perf_counter()) < due:
            pass
        self.late[k] = max(now - due, 0.0)
        self.n = k + 1

    def finish(self) -> None:
        """The end of the last point's work."""
        if self.n:
            self.ends[self.n - 1] = time.perf_counter()

    def current(self) -> float:
        """Lateness of the last point (s), for a progress display."""
        return float(self.late[self.n - 1]) if self.n else 0.0

    def summary(self) -> dict[str, float | int | None]:
        """Lateness per point (mean, p50, p99, max, in ms), deadlines missed, achieved factor, and
        the stepping thread's page faults and preemptions (:attr:`thread`)."""
        n = self.n
        late = self.late[:n]
        due_next = self.w0 + (np.arange(n) + 1) * self.period
        missed = int(np.count_nonzero(self.ends[:n] > due_next)) if n else 0
        wall = float(self.ends[n - 1] - self.w0) if n else 0.0
        simulated = (n - 1) * self.period * self.factor if n else 0.0
        return {"factor": self.factor, "points": n,
                "lateness_mean_ms": float(late.mean() * 1e3) if n else 0.0,
                "lateness_p50_ms": float(np.percentile(late, 50) * 1e3) if n else 0.0,
                "lateness_p99_ms": float(np.percentile(late, 99) * 1e3) if n else 0.0,
                "lateness_max_ms": float(late.max() * 1e3) if n else 0.0,
                "missed_deadlines": missed,
                "achieved_factor": simulated / wall if wall > 0 else None,
                **self.thread_summary(wall)}

    def thread_summary(self, wall: float) -> dict[str, float | int | None]:
        """The stepping thread in the paced loop (:attr:`thread`): page faults, preemptions,
        and its busy share of the wall time (CPU time / wall; about 1 when it spins through
        every wait)."""
        if self.thread is None:
            return {"minor_faults": None, "major_faults": None, "preemptions": None,
                    "busy_share": None}
        minflt, majflt, nivcsw, cpu = self.thread
        return {"minor_faults": minflt, "major_faults": majflt, "preemptions": nivcsw,
                "busy_share": cpu / wall if wall > 0 else None}
