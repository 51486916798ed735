"""Run results: the recorded time series, summary metrics and the files ``mdof run`` writes."""

from __future__ import annotations

import datetime as _dt
import json
import platform
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import pandas as pd

    from orchestrator.cosim.scenario import Scenario

PACKAGES = ("mdof-active-control", "fmpy", "pythonfmu", "numpy", "scipy", "pandas", "matplotlib")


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
    status: str = "ok"  # ok, diverged, error or interrupted
    stats: dict[str, dict[str, float]] | None = None  # peak, t_peak, rms over every step
    rows: int | None = None  # rows written to results.csv (streamed runs: more than kept)
    t_last: float | None = None  # the last time reached (recorded)

    @property
    def ok(self) -> bool:
        return not self.diverged and self.error is None

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.data[:, self.names.index(name)]
        except ValueError:
            raise KeyError(f"{name!r} was not recorded") from None

    def frame(self) -> pd.DataFrame:
        """The results as a pandas DataFrame: a ``time`` column and one per variable."""
        import pandas as pd

        df = pd.DataFrame(self.data, columns=self.names)
        df.insert(0, "time", self.time)
        return df

    def peak(self, name: str) -> float:
        """Peak absolute value of a recorded variable (over every step of the run)."""
        if self.stats is not None and name in self.stats:
            return self.stats[name]["peak"]
        return float(np.max(np.abs(self[name]))) if len(self.time) else float("nan")

    def _variables(self) -> dict[str, dict[str, float]]:
        if self.stats is not None:
            return self.stats
        variables = {}
        for i, n in enumerate(self.names):
            col = self.data[:, i]
            if col.size:
                k = int(np.nanargmax(np.abs(col))) if np.isfinite(col).any() else 0
                variables[n] = {"peak": float(np.abs(col[k])), "t_peak": float(self.time[k]),
                                "rms": float(np.sqrt(np.mean(col**2)))}
        return variables

    def summary(self) -> dict[str, Any]:
        """summary.json: status, rows, last time; per-variable peak, t_peak, rms (every
        step); steps; timing."""
        t_last = self.t_last if self.t_last is not None else (
            float(self.time[-1]) if len(self.time) else None)
        simulated = t_last - self.scenario.start if t_last is not None else 0.0
        return {"status": self.status, "rows": len(self.time) if self.rows is None else self.rows,
                "t_last": t_last, "variables": self._variables(), "diverged": self.diverged,
                "error": self.error, "message": self.message, "steps": self.steps,
                "wall_time_s": self.wall_time_s,
                "realtime_factor": simulated / self.wall_time_s if self.wall_time_s else None}

    def run_info(self) -> dict[str, Any]:
        """run.json: the resolved scenario, each FMU's GUID and hash, package versions."""
        return {"scenario": self.scenario.to_dict(), "fmus": self.fmus,
                "versions": package_versions()}

    def write(self, out: str | Path) -> Path:
        """Write results.csv, summary.json, run.json and displacements.png into ``out`` (the
        rows kept in memory; ``mdof run`` streams them instead and calls write_meta)."""
        from orchestrator.cosim.output import CsvSink, claim

        with claim(out) as held:
            sink = CsvSink(held.out)
            sink.open(self.names, len(self.time))
            sink.append(self.time, self.data)
            sink.close()
            self.write_meta(held.out)
        return Path(out)

    def write_meta(self, out: Path) -> None:
        """summary.json, run.json (each atomically) and displacements.png into ``out``."""
        from orchestrator.cosim.output import write_text

        write_text(out / "summary.json", json.dumps(self.summary(), indent=2))
        write_text(out / "run.json", json.dumps(self.run_info(), indent=2, default=str))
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
