"""A run's output folder: checked before the run, held by one writer, written atomically.

* :func:`claim` checks the destination (:func:`make_folder`: not a file, not under a file,
  writable, a name the file system takes) and takes ``.mdof.lock`` (the pid of the holder; a
  lock whose process is gone is stale and taken over). A second writer on a folder a live
  run holds is refused.
* :class:`CsvSink` streams ``results.csv`` while the run goes (a temporary name, renamed when
  complete), so memory stays bounded whatever the length of the run; it keeps the rows in
  memory for the Python API while they fit in :data:`KEEP_VALUES` values, else an evenly
  strided subset (for the plot).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np

from orchestrator.cosim import interrupt
from orchestrator.cosim.recorder import Columns, typed_empty
from orchestrator.errors import MdofError
from orchestrator.files import why as _why

LOCK = ".mdof.lock"
KEEP_VALUES = 5_000_000  # values kept in memory beside the streamed file (40 MB)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class Claim:
    """A held output folder; :meth:`release` removes the lock."""

    def __init__(self, out: Path, created: list[Path]) -> None:
        self.out = out
        self.lock = out / LOCK
        self.created = created

    def release(self) -> None:
        """Remove the lock, and the folders this claim created if nothing was written there."""
        try:
            if self.lock.read_text().strip() == str(os.getpid()):
                self.lock.unlink()
            for d in self.created:  # deepest first
                if any(d.iterdir()):
                    break
                d.rmdir()
        except OSError:
            pass

    def __enter__(self) -> Claim:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def make_folder(out: str | Path, option: str = "--out") -> list[Path]:
    """Check the destination ``out`` (not a file, not under a file, writable, a name the file
    system takes) and create it; returns the folders created, deepest first. ``option`` names
    it in the MdofError of a refusal."""
    out = Path(out)
    try:
        return _make_folder(out, option)
    except OSError as exc:  # e.g. a name too long even to look up
        raise MdofError(f"{option} {out}: cannot write there: {_why(exc)}") from None


def _make_folder(out: Path, option: str) -> list[Path]:
    if out.exists() and not out.is_dir():
        raise MdofError(f"{option} {out}: is a file, not a folder")
    existing = next((p for p in out.parents if p.exists()), None)
    if existing is not None and not existing.is_dir():
        raise MdofError(f"{option} {out}: {existing} is a file, not a folder")
    created = [p for p in (out, *out.parents) if not p.exists()]
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise MdofError(f"{option} {out}: cannot create the folder: {_why(exc)}") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise MdofError(f"{option} {out}: the folder is not writable")
    return created


def claim(out: str | Path) -> Claim:
    """Check ``out`` (:func:`make_folder`) and take its lock (see the module docstring);
    MdofError if refused."""
    out = Path(out)
    created = make_folder(out)
    try:
        return _lock(out, created)
    except MdofError:
        Claim(out, created).release()
        raise


def _lock(out: Path, created: list[Path]) -> Claim:
    lock = out / LOCK
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                pid = int(lock.read_text().strip() or 0)
            except (OSError, ValueError):
                pid = 0
            if pid and pid != os.getpid() and _alive(pid):
                raise MdofError(f"--out {out}: another run (pid {pid}) is writing there; wait "
                                f"for it or choose another folder") from None
            lock.unlink(missing_ok=True)  # stale: its process is gone
            continue
        except OSError as exc:
            raise MdofError(f"--out {out}: cannot write there: {_why(exc)}") from None
        with os.fdopen(fd, "w") as f:
            f.write(f"{os.getpid()}\n")
        return Claim(out, created)
    raise MdofError(f"--out {out}: cannot take the lock {lock}")


def _quote(text: str) -> str:
    """A CSV field: quoted (quotes doubled) when it holds a comma, quote or line break."""
    if any(ch in text for ch in ',"\n\r'):
        return '"' + text.replace('"', '""') + '"'
    return text


def _text(col: np.ndarray, typ: str) -> list[str]:
    """A typed column as CSV fields: integers exact, booleans true/false, Binary as hex,
    strings as they are (quoted when needed)."""
    if typ == "Boolean":
        return ["true" if x else "false" for x in col]
    if typ == "Binary":
        return ["" if x is None else x.hex() for x in col]
    if typ == "String":
        return [_quote("" if x is None else str(x)) for x in col]
    if col.dtype.kind in "iu":
        return [str(x) for x in col.tolist()]
    return [f"{x:.17g}" for x in col]


#: bytes per value in results.csv, separator included, for the pre-flight estimate: a float
#: as %.17g (about 23 characters with sign and exponent), an integer, a Boolean, other text
_BYTES = {"float": 24, "int": 12, "uint": 12, "bool": 6, "object": 16}


def estimate_bytes(cols: Columns, n_rows: int) -> int:
    """About the size of a results.csv of ``n_rows`` rows of ``cols`` (plus the time)."""
    per_row = _BYTES["float"] * (1 + len(cols.names)) + sum(_BYTES[st] for _, _, st in cols.typed)
    return n_rows * per_row


def check_disk(out: Path, cols: Columns, n_rows: int) -> None:
    """Refuse a run whose results.csv would not fit into the free space of ``out``."""
    need = estimate_bytes(cols, n_rows)
    try:
        free = shutil.disk_usage(out).free
    except OSError:
        return
    if need > free:
        raise MdofError(f"results.csv would take about {need / 1e9:.3g} GB ({n_rows} rows x "
                        f"{1 + len(cols.order)} columns), more than the {free / 1e9:.3g} GB "
                        f"free in {out}; raise experiment.output_interval, shorten the run "
                        "(experiment.stop) or record fewer variables (record)")


class CsvSink:
    """Streams the rows of a run to ``out/results.csv`` (see the module docstring)."""

    def __init__(self, out: Path) -> None:
        self.path = out / "results.csv"
        self.part = out / ".results.csv.part"
        self.f = None
        self.n = 0
        self.stride = 1
        self.kept_t: list[np.ndarray] = []
        self.kept: list[np.ndarray] = []
        self.kept_typed: dict[str, list[np.ndarray]] = {}
        self.cols = Columns([])
        self.ncol = 0

    def _fail(self, exc: OSError) -> MdofError:
        if self.f is not None:  # what was written reaches the .part file now, not at exit
            try:
                self.f.close()
            except OSError:
                pass
            self.f = None
        return MdofError(f"writing {self.path} failed after {self.n} rows: {_why(exc)}; the "
                         f"rows written so far are in {self.part}")

    def open(self, cols: Columns, n_rows: int) -> None:
        check_disk(self.path.parent, cols, n_rows)
        self.cols = cols
        self.ncol = len(cols.names)
        self.kept_typed = {name: [] for name, _, _ in cols.typed}
        self.stride = max(1, -(-n_rows * (len(cols.order) + 1) // KEEP_VALUES))
        try:
            self.f = open(self.part, "w")
            self.f.write(",".join(["time", *cols.order]) + "\n")
        except OSError as exc:
            raise self._fail(exc) from None

    def _write(self, t: np.ndarray, rows: np.ndarray, trows: dict[str, np.ndarray]) -> None:
        if not trows:  # float64 only: numpy formats the block
            np.savetxt(self.f, np.column_stack([t, rows]), delimiter=",", fmt="%.17g")
            return
        types = self.cols.types
        index = {name: j for j, name in enumerate(self.cols.names)}
        fields = [[f"{x:.17g}" for x in t]]
        for name in self.cols.order:
            if name in trows:
                fields.append(_text(trows[name], types[name]))
            else:
                fields.append([f"{x:.17g}" for x in rows[:, index[name]]])
        self.f.write("".join(",".join(r) + "\n" for r in zip(*fields, strict=True)))

    def append(self, t: np.ndarray, rows: np.ndarray,
               trows: dict[str, np.ndarray] | None = None) -> None:
        trows = trows or {}
        try:
            if self.n == 0 and len(t) > 1:  # the test hook pauses in the middle of a write
                self._write(t[:1], rows[:1], {k: v[:1] for k, v in trows.items()})
                interrupt.test_hook("write")
                self._write(t[1:], rows[1:], {k: v[1:] for k, v in trows.items()})
            else:
                self._write(t, rows, trows)
        except OSError as exc:
            raise self._fail(exc) from None
        first = (-self.n) % self.stride
        self.kept_t.append(t[first::self.stride].copy())
        self.kept.append(rows[first::self.stride].copy())
        for name, col in trows.items():
            self.kept_typed[name].append(col[first::self.stride].copy())
        self.n += len(t)

    def close(self) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """Complete the file (rename it into place); returns the rows kept in memory
        (time, float64 data, typed columns)."""
        if self.f is not None:
            try:
                self.f.close()
                os.replace(self.part, self.path)
            except OSError as exc:
                raise self._fail(exc) from None
            self.f = None
        if not self.kept:
            return (np.empty(0), np.empty((0, self.ncol)),
                    {name: typed_empty(0, st) for name, _, st in self.cols.typed})
        return (np.concatenate(self.kept_t), np.vstack(self.kept),
                {name: np.concatenate(v) for name, v in self.kept_typed.items()})
