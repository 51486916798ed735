"""Run results: the recorded time series, summary metrics and the files ``mdof run`` writes."""

from __future__ import annotations

import datetime as _dt
import platform
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import pandas as pd

    from orchestrator.cosim.scenario import Scenario

PACKAGES = ("mdof-active-control", "fmpy", "pythonfmu", "numpy", "scipy", "pandas", "matplotlib",
            "openseespy")


def default_out(name: str) -> Path:
    """``results/<name>-<UTC timestamp>`` under the current directory."""
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%S")
    return Path("results") / f"{name}-{stamp}"


def package_versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for p in PACKAGES:
        try:
            out[p] = version(p)
        except PackageNotFoundError:
            out[p] = "not installed"
    return out


@dataclass
class Result:
    """What a run produced; kept whole even when the run stopped early."""

    scenario: Scenario
    time: np.ndarray
    data: np.ndarray  # (n_samples, n_variables), SI
    names: list[str]
    steps: int = 0
    wall_time_s: float = 0.0
    diverged: bool = False
    error: str | None = None  # a failed FMU call (not divergence)
    message: str | None = None  # why the run stopped early, if it did
    fmus: dict[str, dict[str, str]] = field(default_factory=dict)
    terminated: str | None = None  # "terminated by <component> at t = ...": a clean stop
    interrupted: bool = False  # SIGINT/SIGTERM stopped the run between two steps
    warnings: dict[str, dict[str, int]] = field(default_factory=dict)  # per component
    #: recorded variables other than float64, exact in their own dtype (int64, uint64, bool,
    #: object: str, or bytes for Binary); ``data`` and ``names`` hold the float64 ones
    typed: dict[str, np.ndarray] = field(default_factory=dict)
    types: dict[str, str] = field(default_factory=dict)  # FMI type of each ``typed`` column
    columns: list[str] = field(default_factory=list)  # every column, in record order
    notes: list[str] = field(default_factory=list)  # what the master did (unit conversions)
    realtime: dict[str, Any] | None = None  # a paced run's lateness statistics
    engine: str = "python"  # the stepping engine that ran: "c" or "python"
    profile: dict[str, Any] | None = None  # execute(profile=True): where the time went
    #: per variable over every step: peak, t_peak, rms (floats); type, last, min, max (typed)
    stats: dict[str, dict[str, Any]] | None = None
    rows: int | None = None  # rows written to results.csv (streamed runs: more than kept)
    t_last: float | None = None  # the last time reached (recorded)
    #: per model exchange component: solver settings, its counters, events per kind
    model_exchange: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.columns:
            self.columns = [*self.names, *self.typed]

    @property
    def ok(self) -> bool:
        """The run finished, or an FMU ended it cleanly (:attr:`terminated`), or a signal
        stopped it (:attr:`interrupted`)."""
        return not self.diverged and self.error is None

    @property
    def status(self) -> str:
        """"finished", "terminated by <component> at t = <t> s", "diverged", "error" or
        "interrupted"."""
        if self.diverged:
            return "diverged"
        if self.error is not None:
            return "error"
        if self.interrupted:
            return "interrupted"
        return self.terminated.split(":", 1)[0] if self.terminated else "finished"

    def __getitem__(self, name: str) -> np.ndarray:
        if name in self.typed:
            return self.typed[name]
        try:
            return self.data[:, self.names.index(name)]
        except ValueError:
            raise KeyError(f"{name!r} was not recorded") from None

    def frame(self) -> pd.DataFrame:
        """The results as a pandas DataFrame: a ``time`` column and one per variable, each in
        its own dtype (float64; int64 or uint64 for integers and enumerations; bool; object
        for String and, as bytes, Binary)."""
        import pandas as pd

        if not self.typed:
            df = pd.DataFrame(self.data, columns=self.names)
        else:
            df = pd.DataFrame({n: self[n] for n in self.columns})
        df.insert(0, "time", self.time)
        return df

    def peak(self, name: str) -> float:
        """Peak absolute value of a recorded variable (over every step of the run)."""
        if self.stats is not None and "peak" in self.stats.get(name, {}):
            return self.stats[name]["peak"]
        return float(np.max(np.abs(self[name]))) if len(self.time) else float("nan")

    def _variables(self) -> dict[str, dict[str, Any]]:
        if self.stats is not None:
            return self.stats
        variables: dict[str, dict[str, Any]] = {}
        for i, n in enumerate(self.names):
            col = self.data[:, i]
            if col.size:
                k = int(np.nanargmax(np.abs(col))) if np.isfinite(col).any() else 0
                variables[n] = {"peak": float(np.abs(col[k])), "t_peak": float(self.time[k]),
                                "rms": float(np.sqrt(np.mean(col**2)))}
        for n, col in self.typed.items():
            if col.size:
                last = col[-1]
                variables[n] = {"type": self.types[n], "last": (
                    last.hex() if isinstance(last, bytes) else
                    last.item() if isinstance(last, np.generic) else last)}
                if col.dtype.kind in "iu":
                    variables[n] |= {"min": col.min().item(), "max": col.max().item()}
        return variables

    def summary(self) -> dict[str, Any]:
        """summary.json: status, rows, last time; per-variable statistics (every step); FMU
        warnings; steps; timing."""
        t_last = self.t_last if self.t_last is not None else (
            float(self.time[-1]) if len(self.time) else None)
        simulated = t_last - self.scenario.start if t_last is not None else 0.0
        return {"status": self.status, "rows": len(self.time) if self.rows is None else self.rows,
                "t_last": t_last, "variables": self._variables(), "diverged": self.diverged,
                "error": self.error, "message": self.message, "warnings": self.warnings,
                "notes": self.notes, "engine": self.engine, "steps": self.steps,
                "wall_time_s": self.wall_time_s,
                "realtime_factor": simulated / self.wall_time_s if self.wall_time_s else None,
                **({"realtime": self.realtime} if self.realtime is not None else {}),
                **({"model_exchange": self.model_exchange} if self.model_exchange else {})}

    def run_info(self) -> dict[str, Any]:
        """run.json: the resolved scenario, each FMU's GUID and hash, package versions."""
        return {"scenario": self.scenario.to_dict(), "fmus": self.fmus, "notes": self.notes,
                "engine": self.engine, "versions": package_versions()}

    def write(self, out: str | Path) -> Path:
        """Write results.csv, summary.json, run.json and displacements.png into ``out`` (the
        rows kept in memory; ``mdof run`` streams them instead and calls write_meta)."""
        from orchestrator.cosim.output import CsvSink, claim
        from orchestrator.cosim.recorder import Columns

        with claim(out) as held:
            sink = CsvSink(held.out)
            sink.open(Columns(list(self.names),
                              [(n, self.types[n], _store(col)) for n, col in self.typed.items()],
                              list(self.columns)), len(self.time))
            sink.append(self.time, self.data, self.typed)
            sink.close()
            self.write_meta(held.out)
        return Path(out)

    def write_meta(self, out: Path) -> None:
        """summary.json, run.json (each atomically) and displacements.png into ``out``."""
        from orchestrator.files import write_json

        write_json(out / "summary.json", self.summary())
        write_json(out / "run.json", self.run_info())
        self.plot_displacements(out / "displacements.png")

    def plot_displacements(self, path: Path) -> None:
        """PNG of the floor displacements (``*.x[i]``) against time, in mm."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        cols = [n for n in self.names if n.split(".", 1)[-1].startswith("x[")]
        fig, axes = plt.subplots(max(len(cols), 1), 1, figsize=(9, 2.2 * max(len(cols), 1)),
                                 sharex=True, squeeze=False)
        for ax, n in zip(axes[:, 0], cols, strict=False):
            ax.plot(self.time, 1e3 * self[n], lw=0.8)
            ax.set_ylabel(f"{n} (mm)")
            ax.grid(alpha=0.3)
        if not cols:
            axes[0, 0].text(0.5, 0.5, "no floor displacement recorded", ha="center")
        axes[-1, 0].set_xlabel("time (s)")
        title = f"{self.scenario.name}: floor displacements relative to the ground"
        if self.diverged:
            title += " (DIVERGED)"
        fig.suptitle(title)
        fig.tight_layout()
        tmp = path.with_name(f".{path.name}.part.png")
        fig.savefig(tmp, dpi=110)
        tmp.replace(path)
        plt.close(fig)


def _store(col: np.ndarray) -> str:
    """The value store of a typed column from its dtype."""
    return {"i": "int", "u": "uint", "b": "bool"}.get(col.dtype.kind, "object")
