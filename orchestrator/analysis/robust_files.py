"""The files of ``mdof robust --out DIR``: ``robust.json`` (every sample, the summary, the
worst case; strict JSON through orchestrator.files), ``samples.parquet`` and ``p_unstable.png``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from orchestrator.analysis.robust import COLUMNS
from orchestrator.files import write_json


def samples_frame(out: dict[str, Any]) -> Any:
    """One row per sample: level, sample index, coordinates, verdict and modes, error."""
    import pandas as pd

    ev = out["evaluator"]
    levels = out["result"]["levels"]
    n = out["result"]["samples_per_level"]
    li = out["level_index"]
    data: dict[str, Any] = {"level": [levels[i] for i in li],
                            "sample": np.arange(len(li)) % n}
    for j, lab in enumerate(ev.unc.labels):
        data[lab] = out["x"][:, j]
    for j, c in enumerate(COLUMNS):
        data[c] = out["rows"][:, j]
    df = pd.DataFrame(data)
    df["stable"] = [None if not np.isfinite(v) else bool(v) for v in out["rows"][:, 0]]
    df["error"] = out["errors"]
    return df


def sample_records(df: Any) -> list[dict[str, Any]]:
    """The samples as plain records for ``robust.json``."""
    return df.to_dict(orient="records")  # numpy values and NaN: files.json_text cleans them


def plot_levels(result: dict[str, Any], path: Path) -> Path:
    """P(unstable) (P(stable) for a loop unstable at nominal) against the level, with the
    exact 95 % interval."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stable = bool(result["nominal"]["stable"])
    key = "p_unstable" if stable else "p_stable"
    pts = [(e["level"], e[key]) for e in result["summary"] if key in e]
    fig, ax = plt.subplots(figsize=(6, 4))
    if pts:
        lv = np.array([p[0] for p in pts])
        pv = np.array([p[1]["p"] for p in pts])
        lo = np.array([p[1]["ci95"][0] for p in pts])
        hi = np.array([p[1]["ci95"][1] for p in pts])
        ax.fill_between(lv, lo, hi, alpha=0.25, label="exact 95 % interval")
        ax.plot(lv, pv, "o-", label=key.replace("_", "(") + ")")
    ax.set_xlabel("uncertainty level (multiple of every spec's spread)")
    ax.set_ylabel("P(unstable)" if stable else "P(stable)")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(f"{result['scenario']}: " + "; ".join(s["spec"] for s in result["specs"]),
                 fontsize=8)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def write_outputs(out: dict[str, Any], folder: str | Path) -> Path:
    """``robust.json``, ``samples.parquet`` and ``p_unstable.png`` into ``folder``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    df = samples_frame(out)
    df.to_parquet(folder / "samples.parquet", index=False)
    doc = {**out["result"], "samples": sample_records(df)}
    write_json(folder / "robust.json", doc, indent=1)
    plot_levels(out["result"], folder / "p_unstable.png")
    return folder
