"""``mdof robust --simulate M``: samples run as co-simulations on the sweep engine.

The first M samples of the largest level become the points of a sweep (the nominal scenario,
its ``--set`` and the sample's parameters as ``--set`` on the components' own parameters, so a
parameter set reaching the controllers leaves them at the nominal design), run by
:func:`orchestrator.sweep.engine.run` on its Dask workers. From each run: the peaks of the
story drifts, floor accelerations and tendon force, P(peak > threshold) for ``--exceed``, and
the simulated behaviour: growing when the run diverged (its guard) or the envelope of the floor
displacements over the last third of the run exceeds that over the middle third, decaying
otherwise, with the rate ln(ratio) / (T / 3). A sample whose predicted verdict and simulated
behaviour disagree is reported (``near_boundary`` when its predicted slowest rate is within
:data:`AMBIGUOUS_RATE` of zero, where a run of a few seconds cannot tell).
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from orchestrator.analysis.robust import COLUMNS, probability
from orchestrator.cosim import scenario as sc
from orchestrator.errors import MdofError

#: predicted rates (1/s) closer to zero than this are not checked against a simulation
AMBIGUOUS_RATE = 0.5
#: the peaks summarized (patterns of variable names)
PEAKS = ("frame.drift[", "frame.a[", "tendon.F")


def parse_exceed(texts: list[str]) -> dict[str, float]:
    """``VAR=THRESHOLD`` of ``--exceed`` (a positive threshold in SI units)."""
    out: dict[str, float] = {}
    for t in texts:
        var, eq, val = t.partition("=")
        try:
            v = float(val)
        except ValueError:
            v = math.nan
        if not eq or not var.strip() or not math.isfinite(v) or v <= 0:
            raise MdofError(f"--exceed {t!r}: expected VAR=THRESHOLD, a threshold > 0 (e.g. "
                            "frame.drift[1]=0.005)")
        out[var.strip()] = v
    return out


def check_exceed(ev: Any, exceed: dict[str, float]) -> None:
    """Refuse, before any work, an ``--exceed`` variable that is not a recorded output of the
    scenario (the runs would have no peak of it)."""
    known = {f"{n}.{o}" for n, p in ev.parts.items() for o in p.outputs}
    for var in exceed:
        if var not in known:
            raise MdofError(f"--exceed {var}: not an output of {ev.s.name} (e.g. "
                            f"{', '.join(sorted(v for v in known if v.startswith('frame.d')))})")
        if ev.s.record is not None and var not in ev.s.record:
            raise MdofError(f"--exceed {var}: not recorded by {ev.s.name} (its record: "
                            f"{', '.join(ev.s.record[:6])}{' ...' if len(ev.s.record) > 6 else ''}"
                            "); add it to the scenario's [record] variables")


def growth(frame: Any) -> float | None:
    """ln(envelope of the last third / envelope of the middle third) / (T / 3) of the floor
    displacements (1/s); None when the run is too short or at rest."""
    cols = [c for c in frame.columns if c.startswith("frame.x[")]
    if not cols or len(frame) < 9:
        return None
    t = frame["time"].to_numpy()
    x = np.abs(frame[cols].to_numpy()).max(axis=1)
    span = t[-1] - t[0]
    mid = (t >= t[0] + span / 3) & (t < t[0] + 2 * span / 3)
    last = t >= t[0] + 2 * span / 3
    a, b = x[mid].max(initial=0.0), x[last].max(initial=0.0)
    if a <= 0 or b <= 0:
        return None
    return float(math.log(b / a) / (span / 3))


def simulate(out: dict[str, Any], m: int, exceed: dict[str, float], workers: int | None,
             folder: str | None, note: Callable[[str], None]) -> dict[str, Any]:
    """Run ``m`` samples of the largest level as co-simulations; see the module's docstring."""
    import pandas as pd

    from orchestrator.sweep.engine import run as run_sweep
    from orchestrator.sweep.file import Point, Sweep

    res, ev = out["result"], out["evaluator"]
    check_exceed(ev, exceed)
    top = np.flatnonzero(out["level_index"] == len(res["levels"]) - 1)
    idx = [int(i) for i in top if np.isfinite(out["rows"][i, 1])][:m]
    if not idx:
        raise MdofError("--simulate: no sample of the largest level could be evaluated")
    ref = out["scenario_ref"]
    points = [Point(k, "robust", ref, {"sample": int(i % res["samples_per_level"])},
                    tuple(res["sets"]) + tuple(ev.unc.overrides(out["x"][i])))
              for k, i in enumerate(idx)]
    sweep = Sweep(f"robust-{sc.load(ref, list(res['sets'])).name}", "mdof robust --simulate",
                  points, ["sample"], reference=None)
    base = Path(folder) / "simulate" if folder else Path(tempfile.mkdtemp(prefix="mdof_robust_"))
    note(f"robust: simulating {len(points)} samples on the sweep engine into {base}")
    sr = run_sweep(sweep, out=base, workers=workers, outputs=True, progress=False)
    table = sr.table
    runs = []
    for k, i in enumerate(idx):
        row = table.iloc[k]
        pred_rate = out["rows"][i, COLUMNS.index("rate_per_s")]
        pred_stable = bool(out["rows"][i, 0])
        series = base / "points" / f"{row['id']}.parquet"
        rate = growth(pd.read_parquet(series)) if series.is_file() else None
        diverged = bool(row.get("diverged")) or row.get("status") == "diverged"
        grows = diverged or (rate is not None and rate > 0)
        peaks = {c[len("peak:"):]: float(row[c]) for c in table.columns
                 if c.startswith("peak:") and row[c] == row[c]
                 and (c[5:] in exceed or any(c[5:].startswith(p) for p in PEAKS))}
        runs.append({"sample": int(i % res["samples_per_level"]), "status": row["status"],
                     "error": None if row["status"] in ("ok", "diverged") else
                     str(row.get("error") or row["status"]),
                     "diverged": diverged, "predicted_stable": pred_stable,
                     "predicted_rate_per_s": float(pred_rate), "simulated_rate_per_s": rate,
                     "simulated_grows": bool(grows), "peaks": peaks})
    ok = [r for r in runs if r["status"] in ("ok", "diverged")]
    failed = [r for r in runs if r["error"] is not None]
    dis = [{**r, "near_boundary": abs(r["predicted_rate_per_s"]) <= AMBIGUOUS_RATE}
           for r in ok if r["predicted_stable"] == r["simulated_grows"]]
    peak_stats: dict[str, Any] = {}
    for var in sorted({v for r in ok for v in r["peaks"]}):
        vals = np.array([r["peaks"][var] for r in ok if var in r["peaks"] and not r["diverged"]])
        if vals.size:
            peak_stats[var] = {"n": int(vals.size), "p50": float(np.median(vals)),
                               "p95": float(np.percentile(vals, 95)), "max": float(vals.max())}
    ex: dict[str, Any] = {}
    for var, thr in exceed.items():  # over every run: one that diverged or failed exceeds
        k = sum(1 for r in runs if r["status"] != "ok" or r["peaks"].get(var, math.inf) > thr)
        ex[var] = {"threshold": thr, **probability(k, len(runs)),
                   "diverged": sum(r["diverged"] for r in runs), "failed": len(failed)}
    if failed:
        note(f"robust: {len(failed)} of {len(runs)} runs failed, not compared with the "
             f"prediction: {failed[0]['error']}")
    note(f"robust: {len(ok)} of {len(runs)} runs compared with the prediction; {len(dis)} "
         f"disagree ({sum(1 for d in dis if not d['near_boundary'])} away from the boundary)")
    return {"runs": len(runs), "ok": len(ok), "failed": len(failed), "folder": str(base),
            "samples": runs, "peaks": peak_stats, "exceed": ex, "disagreements": dis,
            "wall_time_s": sr.wall_time_s}
