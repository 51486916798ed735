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


def _quote(text: str) -> str:
    """A CSV field: quoted (quotes doubled) when it holds a comma, quote or line break."""
    if any(ch in text for ch in ',"\n\r'):
        return '"' + text.replace('"', '""') + '"'
    return text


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
    warnings: dict[str, dict[str, int]] = field(default_factory=dict)  # per component
    #: recorded variables other than float64, exact in their own dtype (int64, uint64, bool,
    #: object: str, or bytes for Binary); ``data`` and ``names`` hold the float64 ones
    typed: dict[str, np.ndarray] = field(default_factory=dict)
    types: dict[str, str] = field(default_factory=dict)  # FMI type of each ``typed`` column
    columns: list[str] = field(default_factory=list)  # every column, in record order
    notes: list[str] = field(default_factory=list)  # what the master did (unit conversions)
    realtime: dict[str, Any] | None = None  # a paced run's lateness statistics

    def __post_init__(self) -> None:
        if not self.columns:
            self.columns = [*self.names, *self.typed]

    @property
    def ok(self) -> bool:
        """The run finished, or an FMU ended it cleanly (:attr:`terminated`)."""
        return not self.diverged and self.error is None

    @property
    def status(self) -> str:
        """"finished", "terminated by <component> at t = <t> s", "diverged" or "error"."""
        if self.diverged:
            return "diverged"
        if self.error is not None:
            return "error"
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

    def _csv_columns(self) -> list[list[str]]:
        """Each column as text: floats %.17g, integers exact, booleans true/false, Binary as
        hex, strings as they are (quoted when needed)."""
        out = [[f"{x:.17g}" for x in self.time]]
        for n in self.columns:
            col, typ = self[n], self.types.get(n, "Float64")
            if typ == "Boolean":
                out.append(["true" if x else "false" for x in col])
            elif typ == "Binary":
                out.append(["" if x is None else x.hex() for x in col])
            elif typ == "String":
                out.append([_quote("" if x is None else str(x)) for x in col])
            elif col.dtype.kind in "iu":
                out.append([str(x) for x in col.tolist()])
            else:
                out.append([f"{x:.17g}" for x in col])
        return out

    def peak(self, name: str) -> float:
        """Peak absolute value of a recorded variable."""
        return float(np.max(np.abs(self[name]))) if len(self.time) else float("nan")

    def summary(self) -> dict[str, Any]:
        """summary.json: per-variable peak, t_peak, rms; status; steps; timing."""
        variables = {}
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
        simulated = float(self.time[-1] - self.time[0]) if len(self.time) else 0.0
        return {"variables": variables, "status": self.status, "diverged": self.diverged,
                "error": self.error, "message": self.message,
                "warnings": self.warnings, "notes": self.notes, "steps": self.steps,
                "wall_time_s": self.wall_time_s,
                "realtime_factor": simulated / self.wall_time_s if self.wall_time_s else None,
                **({"realtime": self.realtime} if self.realtime is not None else {})}

    def run_info(self) -> dict[str, Any]:
        """run.json: the resolved scenario, each FMU's GUID and hash, package versions."""
        return {"scenario": self.scenario.to_dict(), "fmus": self.fmus, "notes": self.notes,
                "versions": package_versions()}

    def write(self, out: str | Path) -> Path:
        """Write results.csv, summary.json, run.json and displacements.png into ``out``."""
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        if not self.typed:
            header = ",".join(["time", *self.names])
            np.savetxt(out / "results.csv", np.column_stack([self.time, self.data]),
                       delimiter=",", header=header, comments="", fmt="%.17g")
        else:
            cols = self._csv_columns()
            lines = [",".join(["time", *self.columns])]
            lines += [",".join(row) for row in zip(*cols, strict=True)]
            (out / "results.csv").write_text("\n".join(lines) + "\n")
        (out / "summary.json").write_text(json.dumps(self.summary(), indent=2))
        (out / "run.json").write_text(json.dumps(self.run_info(), indent=2, default=str))
        self.plot_displacements(out / "displacements.png")
        return out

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
        fig.savefig(path, dpi=110)
        plt.close(fig)
