"""``mdof study ioc``: Fig. 5-11 of NCEER-88-0025 (IOC efficiency vs Q/R and beta) as a sweep.

The per-point computation is :func:`efficiency_metrics`, a plain function (a scenario and
``--set`` overrides -> peaks, reductions, efficiencies and peak force) that a sweep engine can
call; :func:`run_study` runs the Fig. 5-11 grid through the sweep engine (the shipped
``ioc-fig5-11`` sweep holds the same points; :mod:`orchestrator.sweep.engine`, Dask) and
:func:`table_5_iii` runs the three ``ioc-*-35ms`` scenarios for the Table 5-III comparison.

Definitions (Table 5-III's notes): reduction = 100 (1 - peak controlled / peak uncontrolled)
per floor and response (relative displacement ``frame.x``, story drift ``frame.drift``,
absolute acceleration ``frame.a``); a response's efficiency is the mean of its three floors'
reductions ("Effi."), the efficiency the mean of all nine; peak force = max |tendon.F| in % of
the 6250 lb weight. The uncontrolled reference is the ``uncontrolled`` scenario run with the
point's experiment, ground, frame and structure overrides.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from orchestrator.errors import MdofError

ALGORITHMS = {"open": "ioc-open-35ms", "open-closed": "ioc-open-closed-35ms",
              "closed": "ioc-closed-35ms"}
RESPONSES = {"x": "relative displacement", "drift": "story drift", "a": "absolute acceleration"}
FLOORS = (1, 2, 3)
#: Fig. 5-11 (a): Q/R in lb^2 s^2/in^2 (the report's 5e4 and 5e5 are on the grid); (b): beta.
FIG_QR = [float(v) for v in np.logspace(np.log10(5e3), np.log10(5e6), 7)]
FIG_BETA = [0.0, 0.25, 0.5, 0.75, 1.0]
#: overrides that change the uncontrolled reference too
BASELINE_PREFIXES = ("experiment.", "ground.", "frame.", "structure.")
#: divergence guard of the study's runs: a floor 1 m off the ground is not an elastic frame
GUARD = ["guard.bound=1e6"]


def weight_n() -> float:
    """The model's weight, 6250 lb (Fig. 5-1), in N."""
    from fmu_kit.units import LBF
    from structure_fmu.structure import WEIGHT_LB

    return WEIGHT_LB * LBF


def q_over_r_si(q_over_r_report: float) -> float:
    """Q/R in lb^2 s^2/in^2 (docs/instantaneous.md: the report prints the inverse) -> SI."""
    from fmu_kit.units import LB2_S2_PER_IN2

    return float(q_over_r_report) * LB2_S2_PER_IN2


def response_peaks(res: Any) -> dict[str, float]:
    """Peak |frame.q[i]| (SI) of a Result for the responses of Table 5-III."""
    return {f"{q}[{i}]": res.peak(f"frame.{q}[{i}]") for q in RESPONSES for i in FLOORS}


def baseline_overrides(overrides: Sequence[str]) -> tuple[str, ...]:
    """The overrides of a point that also apply to its uncontrolled reference."""
    return tuple(o for o in overrides if o.strip().startswith(BASELINE_PREFIXES))


def _run(scenario: str, overrides: Sequence[str], fmus: str) -> Any:
    """``scenario`` with ``overrides`` run on the ``fmus`` build (native: its description
    files, docs/native.md)."""
    from orchestrator.cosim.master import run
    from orchestrator.cosim.resolve import as_native
    from orchestrator.cosim.scenario import load

    s = load(scenario, list(overrides))
    return run(as_native(s) if fmus == "native" else s)


@lru_cache(maxsize=16)
def baseline_peaks(scenario: str = "uncontrolled", overrides: tuple[str, ...] = (),
                   fmus: str = "pythonfmu") -> dict:
    """Peaks of the uncontrolled reference run on the ``fmus`` build (cached per process)."""
    res = _run(scenario, overrides, fmus)
    if not res.ok:
        raise MdofError(f"{scenario}: the uncontrolled reference did not run: {res.message}")
    return response_peaks(res)


def metrics(peaks: dict[str, float], base: dict[str, float]) -> dict[str, float]:
    """Reductions (%) per response and floor, efficiencies per response and overall."""
    out: dict[str, float] = {}
    for q in RESPONSES:
        reds = [100.0 * (1.0 - peaks[f"{q}[{i}]"] / base[f"{q}[{i}]"]) for i in FLOORS]
        for i, r in zip(FLOORS, reds, strict=True):
            out[f"red_pct:{q}[{i}]"] = r
        out[f"eff_pct:{q}"] = float(np.mean(reds))
    out["efficiency_pct"] = float(np.mean([out[f"eff_pct:{q}"] for q in RESPONSES]))
    return out


def efficiency_metrics(scenario: str, overrides: Sequence[str] = (),
                       baseline: str | dict[str, float] = "uncontrolled",
                       fmus: str = "pythonfmu") -> dict[str, Any]:
    """Run one point and measure it against the uncontrolled reference.

    Parameters
    ----------
    scenario : str
        A shipped scenario name or a TOML path (e.g. ``ioc-closed-35ms``).
    overrides : sequence of str
        ``--set`` assignments (docs/scenarios.md).
    baseline : str or dict
        The uncontrolled scenario (run with the point's :func:`baseline_overrides`), or its
        peaks already computed (:func:`baseline_peaks`).
    fmus : str
        The FMU build that runs: ``pythonfmu`` or ``native``.

    Returns
    -------
    dict
        ``status`` (ok, diverged, failed), ``message``, ``peak:frame.q[i]`` (SI),
        ``red_pct:q[i]``, ``eff_pct:q``, ``efficiency_pct`` (NaN unless ok) and
        ``force_pct`` (peak tendon force in % of the weight).
    """
    res = _run(scenario, overrides, fmus)
    base = (baseline if isinstance(baseline, dict)
            else baseline_peaks(baseline, baseline_overrides(overrides), fmus))
    peaks = response_peaks(res)
    row: dict[str, Any] = {"status": "ok" if res.ok else ("diverged" if res.diverged else "failed"),
                           "message": res.message or ""}
    row.update({f"peak:frame.{k}": v for k, v in peaks.items()})
    m = metrics(peaks, base)
    row.update(m if res.ok else dict.fromkeys(m, math.nan))
    try:
        row["force_pct"] = 100.0 * res.peak("tendon.F") / weight_n()
    except KeyError:
        row["force_pct"] = math.nan
    return row


def study_points(qr: Sequence[float] = FIG_QR, beta: Sequence[float] = FIG_BETA,
                 algorithms: Sequence[str] = tuple(ALGORITHMS), sets: Sequence[str] = ()
                 ) -> list[dict[str, Any]]:
    """The Fig. 5-11 grid: (a) Q/R at beta = 0, (b) beta at Q/R = 5e4 lb^2 s^2/in^2."""
    pts = []
    for alg in algorithms:
        for v in qr:
            pts.append({"panel": "a", "algorithm": alg, "Q_over_R_report": v, "beta": 0.0})
        for b in beta:
            pts.append({"panel": "b", "algorithm": alg, "Q_over_R_report": 5e4, "beta": b})
    for p in pts:
        p["scenario"] = ALGORITHMS[p["algorithm"]]
        p["overrides"] = (*GUARD, *sets,
                          f"controller.Q_over_R={q_over_r_si(p['Q_over_R_report'])!r}",
                          f"controller.beta={float(p['beta'])!r}")
    return pts


def run_study(points: list[dict[str, Any]], jobs: int = 1, sets: Sequence[str] = (),
              progress: bool | None = None, scheduler: str | None = None,
              out: str | Path | None = None, fmus: str = "pythonfmu") -> Any:
    """Run the points (:func:`study_points`) through the sweep engine (:mod:`orchestrator.sweep.engine`).

    ``jobs`` worker processes of a Dask LocalCluster (1: in this process), or an existing
    cluster at ``scheduler``; each point is measured against the uncontrolled run with its
    experiment, ground and frame (the same reference as :func:`efficiency_metrics`). The
    sweep's own files (``results.csv``/``.parquet``, ``points.jsonl``) go to ``out`` (default:
    a temporary folder, removed afterwards). Returns a pandas DataFrame, one row per point;
    identical (scenario, overrides) are run once. ``fmus``: the FMU build that runs
    (``pythonfmu`` or ``native``, :func:`orchestrator.sweep.engine.run`); the ``fmus`` column
    names it.
    """
    import tempfile

    import pandas as pd

    from orchestrator.sweep import engine as sw

    sweep = sw.Sweep("study-ioc", "Fig. 5-11", [
        sw.Point(i, p["panel"], p["scenario"], {}, tuple(p["overrides"]))
        for i, p in enumerate(points)], [], sw.Reference("uncontrolled", ("ground", "frame")))
    with tempfile.TemporaryDirectory(prefix="mdof_study_") as tmp:
        try:
            res = sw.run(sweep, out=out or tmp, workers=0 if jobs <= 1 and not scheduler else jobs,
                         scheduler=scheduler, progress=progress, fmus=fmus)
        except sw.SweepInterrupted as exc:  # no --resume here: say what is kept
            from orchestrator.cosim.interrupt import signal_name
            from orchestrator.errors import Interrupted

            kept = f" (their table in {exc.table})" if out else ""
            raise Interrupted(exc.signum, f"interrupted by {signal_name(exc.signum)}: "
                                          f"{exc.done} of {exc.total} study points done{kept}; "
                                          "the study was not written") from None
    rows = []
    for p, (_, r) in zip(points, res.table.iterrows(), strict=True):
        row = {k: v for k, v in p.items() if k != "overrides"}
        row["Q_over_R_SI"] = q_over_r_si(p["Q_over_R_report"])
        row["fmus"] = fmus
        row["status"] = r["status"]
        row["message"] = r["error"] if isinstance(r["error"], str) else ""
        for q in RESPONSES:
            for i in FLOORS:
                row[f"peak:frame.{q}[{i}]"] = r.get(f"peak:frame.{q}[{i}]", math.nan)
                row[f"red_pct:{q}[{i}]"] = r.get(f"red_pct:frame.{q}[{i}]", math.nan)
            row[f"eff_pct:{q}"] = r.get(f"eff_pct:frame.{q}", math.nan)
        row["efficiency_pct"] = r["efficiency_pct"]
        row["force_pct"] = 100.0 * r.get("peak:tendon.F", math.nan) / weight_n()
        rows.append(row)
    return pd.DataFrame.from_records(rows)


EFF_LIM = (-60.0, 80.0)  # % : the plot's efficiency range; values beyond are clipped, labelled
FORCE_MAX = 20.0  # % of the weight


def plot_study(df: Any, path: Path) -> None:
    """Fig. 5-11: efficiency (and peak force) against Q/R at beta = 0 and against beta."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex="col")
    for col, (panel, xname, xlabel) in enumerate(
            [("a", "Q_over_R_report", "Q/R (lb$^2$ s$^2$/in$^2$), beta = 0"),
             ("b", "beta", "beta (Q/R = 5e4 lb$^2$ s$^2$/in$^2$)")]):
        d = df[df.panel == panel]
        for alg in ALGORITHMS:
            da = d[d.algorithm == alg].sort_values(xname)
            if da.empty:
                continue
            axes[0, col].plot(da[xname], da["efficiency_pct"].clip(*EFF_LIM), "o-", label=alg)
            axes[1, col].plot(da[xname], da["force_pct"].where(da.status == "ok")
                              .clip(upper=FORCE_MAX), "o-", label=alg)
            for ax, ycol, top in ((axes[0, col], "efficiency_pct", EFF_LIM),
                                  (axes[1, col], "force_pct", (0.0, FORCE_MAX))):
                off = da[(da.status == "ok") & ((da[ycol] < top[0]) | (da[ycol] > top[1]))]
                for _, row in off.iterrows():  # off-scale points: clipped, value written
                    ax.annotate(f"{row[ycol]:.0f}", (row[xname], float(np.clip(row[ycol], *top))),
                                textcoords="offset points", xytext=(4, -10), fontsize=7)
            bad = da[da.status != "ok"]
            if len(bad):
                first = not any(h.get_label() == "diverged" for h in axes[0, col].lines)
                axes[0, col].plot(bad[xname], np.zeros(len(bad)), "x", color="red", ms=9,
                                  label="diverged" if first else None)
        axes[1, col].set_xlabel(xlabel)
        if panel == "a":
            for ax in axes[:, col]:
                ax.set_xscale("log")
    axes[0, 0].set_ylabel("efficiency: mean peak reduction (%)")
    axes[1, 0].set_ylabel("peak tendon force (% of 6250 lb)")
    axes[0, 0].set_title("(a) efficiency vs Q/R, beta = 0")
    axes[0, 1].set_title("(b) efficiency vs beta")
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Fig. 5-11: instantaneous optimal control, El Centro 25 %, 35 ms compensated")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# -- Table 5-III -------------------------------------------------------------------------------
def table_5_iii(sets: Sequence[str] = (), fmus: str = "pythonfmu") -> dict[str, dict[str, Any]]:
    """The uncontrolled run and the three ``ioc-*-35ms`` scenarios, as :func:`efficiency_metrics`,
    on the ``fmus`` build."""
    base = baseline_peaks("uncontrolled", baseline_overrides(sets), fmus)
    out: dict[str, dict[str, Any]] = {"uncontrolled": {f"peak:frame.{k}": v
                                                       for k, v in base.items()}}
    for alg, scn in ALGORITHMS.items():
        out[alg] = efficiency_metrics(scn, sets, base, fmus)
    return out


def _report_units(q: str, v: float) -> float:
    from fmu_kit.units import G0, INCH

    return v / (G0 if q == "a" else INCH)


def table_markdown(tab: dict[str, dict[str, Any]]) -> str:
    """Table 5-III, this model next to the report: ``model (report, difference)``.

    Peaks in in and g; the uncontrolled peaks' differences in % of the report's, reductions'
    and efficiencies' in points.
    """
    from structure_fmu.report_numbers import TABLE_5_III

    unit = {"x": "in", "drift": "in", "a": "g"}
    head = ("| algorithm | floor | " + " | ".join(
        f"{RESPONSES[q]} ({unit[q]}) | red. %" for q in RESPONSES) + " |")
    lines = [head, "|" + "---|" * (2 + 2 * len(RESPONSES))]
    for alg in ("uncontrolled", *ALGORITHMS):
        rep, row = TABLE_5_III[alg], tab[alg]
        for i in FLOORS:
            cells = [alg if i == 1 else "", str(i)]
            for q in RESPONSES:
                v = _report_units(q, row[f"peak:frame.{q}[{i}]"])
                r = rep[q][i - 1]
                if alg == "uncontrolled":
                    cells += [f"{v:.4f} ({r:.4f}, {100 * (v / r - 1):+.1f} %)", ""]
                else:
                    red, rr = row[f"red_pct:{q}[{i}]"], rep["red"][q][i - 1]
                    cells += [f"{v:.4f} ({r:.4f})", f"{red:.1f} ({rr:.1f}, {red - rr:+.1f})"]
            lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "| algorithm | " + " | ".join(f"Effi. {RESPONSES[q]} %" for q in RESPONSES)
              + " | efficiency % | peak force % of weight |", "|" + "---|" * 6]
    for alg in ALGORITHMS:
        rep, row = TABLE_5_III[alg], tab[alg]
        cells = [alg]
        for q in RESPONSES:
            e, r = row[f"eff_pct:{q}"], rep["eff"][q]
            cells.append(f"{e:.1f} ({r:.1f}, {e - r:+.1f})")
        er = float(np.mean(list(rep["eff"].values())))
        cells.append(f"{row['efficiency_pct']:.1f} ({er:.1f}, {row['efficiency_pct'] - er:+.1f})")
        f, fr = row["force_pct"], rep["force_pct"]
        cells.append(f"{f:.2f} ({fr:.2f}, {f - fr:+.2f})")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
