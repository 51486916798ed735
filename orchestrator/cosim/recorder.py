"""What a run records: every step's values pass through here once.

The stepping loop writes each step's recorded values into a chunk (:attr:`Recorder.chunk`)
and calls :meth:`Recorder.flush` when it is full. A flush updates the summary statistics
(peak, time of the peak, rms) from *every* step, whatever ``output_interval`` keeps, and hands
the rows on the output grid to a sink: :class:`MemorySink` (arrays, the Python API) or the
streaming CSV writer of :mod:`orchestrator.cosim.output` (``mdof run``).
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from orchestrator.errors import MdofError

CHUNK = 1024  # steps per flush


def available_memory() -> int:
    """Bytes of memory available now (MemAvailable on Linux; else the physical memory)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 1 << 34


def check_fits(nbytes: int, what: str, hint: str) -> None:
    """Refuse before allocating ``nbytes`` when that is more than half the available memory."""
    avail = available_memory()
    if nbytes > avail // 2:
        raise MdofError(f"{what} need {nbytes / 1e9:.3g} GB, more than half the available memory "
                        f"({avail / 1e9:.3g} GB); {hint}")


class MemorySink:
    """Keeps every recorded row in arrays allocated once for the whole run."""

    def __init__(self) -> None:
        self.time = np.empty(0)
        self.data = np.empty((0, 0))
        self.n = 0

    def open(self, names: list[str], n_rows: int) -> None:
        check_fits(8 * n_rows * (len(names) + 1), f"results of {n_rows} rows x {len(names)} "
                   "variables", "stream them to disk (mdof run --out) or raise output_interval")
        self.time = np.empty(n_rows)
        self.data = np.empty((n_rows, len(names)))

    def append(self, t: np.ndarray, rows: np.ndarray) -> None:
        j = self.n + len(t)
        self.time[self.n:j] = t
        self.data[self.n:j] = rows
        self.n = j

    def close(self) -> tuple[np.ndarray, np.ndarray]:
        """(time, data) of every row kept."""
        return self.time[:self.n], self.data[:self.n]


class Recorder:
    """Online statistics over every step, decimation to the output grid, rows to a sink."""

    def __init__(self, names: list[str], t0: float, h: float, every: int, n_rows: int,
                 sink: Any) -> None:
        self.names, self.t0, self.h, self.every, self.sink = names, t0, h, every, sink
        n = len(names)
        self.chunk = np.empty((CHUNK, n))
        self.k0 = 0  # the step of chunk row 0
        self.rows = 0  # rows handed to the sink
        self.peak = np.full(n, -1.0)
        self.k_peak = np.zeros(n, dtype=np.int64)
        self.sumsq = np.zeros(n)
        self.count = np.zeros(n, dtype=np.int64)
        sink.open(names, n_rows + 1)  # + 1: a last row off the grid (diverged, interrupted)

    def flush(self, n: int, last: bool = False) -> None:
        """Take chunk rows 0..n-1 (steps k0..k0+n-1); ``last``: the run ended at the last one,
        which is kept even when it is off the output grid."""
        if n:
            a = self.chunk[:n]
            absa = np.abs(a)
            finite = np.isfinite(absa)
            if not finite.all():
                absa = np.where(finite, absa, -1.0)
                a = np.where(finite, a, 0.0)
            i = absa.argmax(axis=0)
            best = absa[i, np.arange(a.shape[1])]
            better = best > self.peak
            self.peak[better] = best[better]
            self.k_peak[better] = self.k0 + i[better]
            self.sumsq += np.einsum("ij,ij->j", a, a)
            self.count += finite.sum(axis=0)
            first = (-self.k0) % self.every
            ks = np.arange(self.k0 + first, self.k0 + n, self.every)
            sel = self.chunk[first:n:self.every]
            if last and (not len(ks) or ks[-1] != self.k0 + n - 1):
                ks = np.append(ks, self.k0 + n - 1)
                sel = np.vstack([sel, self.chunk[n - 1:n]])
            if len(ks):
                self.sink.append(self.t0 + ks * self.h, sel)
                self.rows += len(ks)
        self.k0 += n

    def stats(self) -> dict[str, dict[str, float]]:
        """name -> peak |value|, t_peak and rms over every step recorded (finite values)."""
        out = {}
        for j, name in enumerate(self.names):
            if self.count[j] or self.peak[j] >= 0:
                out[name] = {"peak": float(self.peak[j]) if self.peak[j] >= 0 else float("nan"),
                             "t_peak": float(self.t0 + self.k_peak[j] * self.h),
                             "rms": float(np.sqrt(self.sumsq[j] / self.count[j]))
                             if self.count[j] else float("nan")}
        return out
