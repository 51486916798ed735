"""What a run records: every step's values pass through here once.

The stepping loop writes each step's recorded values into a chunk (:attr:`Recorder.chunk`)
and calls :meth:`Recorder.flush` when it is full. A flush updates the summary statistics
(peak, time of the peak, rms) from *every* step, whatever ``output_interval`` keeps, and hands
the rows on the output grid to a sink: :class:`MemorySink` (arrays, the Python API) or the
streaming CSV writer of :mod:`orchestrator.cosim.output` (``mdof run``).

Float64 values (the value vector, every floating-point type) go through :attr:`Recorder.chunk`;
the other types through one chunk per value store (:attr:`Recorder.tchunk`: int64, uint64,
bool, object), each in its own dtype. Statistics: peak, t_peak and rms for the floating-point
columns; the last value, and for integers the minimum and maximum, for the others.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from orchestrator.errors import MdofError
from orchestrator.host.base import DTYPE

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


def typed_empty(n: int, store: str) -> np.ndarray:
    """An array of ``n`` values of a value store (object: filled with None)."""
    return np.full(n, None) if store == "object" else np.zeros(n, dtype=DTYPE[store])


@dataclass(frozen=True)
class Columns:
    """What a run records: float64 columns (``Result.data``), typed ones, and their order."""

    names: list[str]  # the float64 columns
    typed: list[tuple[str, str, str]] = field(default_factory=list)  # (name, FMI type, store)
    order: list[str] = field(default_factory=list)  # every column in record order (results.csv)

    def __post_init__(self) -> None:
        if not self.order:
            self.order.extend([*self.names, *(n for n, _, _ in self.typed)])

    @property
    def types(self) -> dict[str, str]:
        return {n: t for n, t, _ in self.typed}


class MemorySink:
    """Keeps every recorded row in arrays allocated once for the whole run."""

    def __init__(self) -> None:
        self.time = np.empty(0)
        self.data = np.empty((0, 0))
        self.typed: dict[str, np.ndarray] = {}
        self.n = 0

    def open(self, cols: Columns, n_rows: int) -> None:
        n = len(cols.names) + len(cols.typed)
        check_fits(8 * n_rows * (n + 1), f"results of {n_rows} rows x {n} variables",
                   "stream them to disk (mdof run --out) or raise output_interval")
        self.time = np.empty(n_rows)
        self.data = np.empty((n_rows, len(cols.names)))
        self.typed = {name: typed_empty(n_rows, st) for name, _, st in cols.typed}

    def append(self, t: np.ndarray, rows: np.ndarray, trows: dict[str, np.ndarray]) -> None:
        j = self.n + len(t)
        self.time[self.n:j] = t
        self.data[self.n:j] = rows
        for name, col in trows.items():
            self.typed[name][self.n:j] = col
        self.n = j

    def close(self) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """(time, data, typed) of every row kept."""
        return (self.time[:self.n], self.data[:self.n],
                {name: col[:self.n] for name, col in self.typed.items()})


class Recorder:
    """Online statistics over every step, decimation to the output grid, rows to a sink."""

    def __init__(self, cols: Columns, t0: float, h: float, every: int, n_rows: int,
                 sink: Any) -> None:
        self.cols, self.t0, self.h, self.every, self.sink = cols, t0, h, every, sink
        self.names = cols.names
        n = len(cols.names)
        self.chunk = np.empty((CHUNK, n))
        #: typed columns: per store, the chunk and the (name, FMI type) of each of its columns
        self.tcols: dict[str, list[tuple[str, str]]] = {}
        for name, typ, st in cols.typed:
            self.tcols.setdefault(st, []).append((name, typ))
        self.tchunk = {st: np.full((CHUNK, len(c)), None) if st == "object"
                       else np.zeros((CHUNK, len(c)), dtype=DTYPE[st])
                       for st, c in self.tcols.items()}
        self.k0 = 0  # the step of chunk row 0
        self.rows = 0  # rows handed to the sink
        self.peak = np.full(n, -1.0)
        self.k_peak = np.zeros(n, dtype=np.int64)
        self.sumsq = np.zeros(n)
        self.count = np.zeros(n, dtype=np.int64)
        self.tmin: dict[str, np.ndarray] = {}  # integer stores: running minimum and maximum
        self.tmax: dict[str, np.ndarray] = {}
        self.tlast: dict[str, np.ndarray] = {}  # every typed store: the last row
        sink.open(cols, n_rows + 1)  # + 1: a last row off the grid (diverged, interrupted)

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
            for st, tc in self.tchunk.items():
                self._typed_stats(st, tc[:n])
            first = (-self.k0) % self.every
            ks = np.arange(self.k0 + first, self.k0 + n, self.every)
            rows = slice(first, n, self.every)
            if last and (not len(ks) or ks[-1] != self.k0 + n - 1):
                ks = np.append(ks, self.k0 + n - 1)
                rows = np.append(np.arange(first, n, self.every), n - 1)
            if len(ks):
                trows = {name: tc[rows, j] for st, tc in self.tchunk.items()
                         for j, (name, _) in enumerate(self.tcols[st])}
                self.sink.append(self.t0 + ks * self.h, self.chunk[rows], trows)
                self.rows += len(ks)
        self.k0 += n

    def _typed_stats(self, st: str, a: np.ndarray) -> None:
        self.tlast[st] = a[-1].copy()
        if st in ("int", "uint"):
            lo, hi = a.min(axis=0), a.max(axis=0)
            if st in self.tmin:
                np.minimum(self.tmin[st], lo, out=self.tmin[st])
                np.maximum(self.tmax[st], hi, out=self.tmax[st])
            else:
                self.tmin[st], self.tmax[st] = lo, hi

    def stats(self) -> dict[str, dict[str, Any]]:
        """name -> peak |value|, t_peak and rms over every step recorded (finite values) of
        each float column; type, last value (and min, max for integers) of each typed one."""
        out: dict[str, dict[str, Any]] = {}
        for j, name in enumerate(self.names):
            if self.count[j] or self.peak[j] >= 0:
                out[name] = {"peak": float(self.peak[j]) if self.peak[j] >= 0 else float("nan"),
                             "t_peak": float(self.t0 + self.k_peak[j] * self.h),
                             "rms": float(np.sqrt(self.sumsq[j] / self.count[j]))
                             if self.count[j] else float("nan")}
        pos = {name: j for cols in self.tcols.values() for j, (name, _) in enumerate(cols)}
        for name, typ, st in self.cols.typed:
            if st not in self.tlast:
                continue
            j = pos[name]
            v = self.tlast[st][j]
            out[name] = {"type": typ, "last": v.hex() if isinstance(v, bytes) else
                         v.item() if isinstance(v, np.generic) else v}
            if st in self.tmin:
                out[name] |= {"min": self.tmin[st][j].item(), "max": self.tmax[st][j].item()}
        return out
