"""``mdof run`` with no scenario: the report's experiment set, side by side with NCEER-88-0025.

Runs every shipped experiment of the report (El Centro 25 %, banded white noise, the delay and
spillover demonstrations, the Fig. 5-11 parameter study), then writes ``report.md``,
``report.html`` (images inline) and ``report.json`` (the fixed shape below) with the figures
as PNG files beside them.

report.json (SI units except the gains, which are in the report's units)::

    {"fmus": "pythonfmu" or "native", "pythonfmu_native_max_rel_diff": x or null,
     "phases_s": {"<phase>": seconds, ...},
     "modal": {"frequency_hz": [3], "damping_pct": [3]},
     "lqr": {"3": {"gain": [6], "frequency_hz": [3], "damping_pct": [3]}, "1": {...}},
     "runs": {"<scenario>": {"peak_displacement_m": [3], "peak_drift_m": [3],
              "peak_abs_acceleration_mps2": [3], "peak_force_n": x, "diverged": false}, ...}}
"""

from __future__ import annotations

import base64
import json
import math
import re
import shutil
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import scipy.linalg as sla

from fmu_kit.units import G0, INCH, LBF
from orchestrator.analysis.design import design_report
from orchestrator.analysis.frf import acceleration_frfs, find_peaks_in_bands, loop_input_frf
from orchestrator.cosim import scenario as sc
from orchestrator.cosim.interrupt import signal_name
from orchestrator.errors import Interrupted, MdofError
from orchestrator.files import write_json, write_text
from orchestrator.study import measurement
from orchestrator.study.ioc_study import FIG_QR, plot_study, run_study, study_points
from orchestrator.study.robust_section import STABLE, UNSTABLE, robust_section
from orchestrator.study.robust_section import loop_entry as robust_loop
from orchestrator.study.stability_section import analyze_loop as stability_loop
from orchestrator.study.stability_section import loops as stability_loops
from orchestrator.study.stability_section import stability_section
from orchestrator.sweep import engine as sw
from structure_fmu.report_numbers import TABLE_5_I, TABLE_5_II, TABLE_5_III
from structure_fmu.structure import WEIGHT_LB, Structure

#: El Centro runs: (scenario, label)
EL_CENTRO = [
    ("uncontrolled", "uncontrolled"),
    ("lqr-3modes-35ms", "LQR 3 modes, 35 ms compensated"),
    ("lqr-1mode-filter-88ms", "LQR mode 1, filter, 88 ms compensated"),
    ("lqr-1mode-filter-permode", "LQR mode 1, filter, compensated per mode"),
    ("ioc-open-35ms", "IOC open-loop"),
    ("ioc-open-closed-35ms", "IOC open-closed-loop"),
    ("ioc-closed-35ms", "IOC closed-loop"),
]
#: demonstrations with a verdict: (scenario, overrides, label, what the report found)
DEMOS = [
    ("lqr-1mode-floor1-only", (), "Observation spillover: mode 1 from floor 1 only, 35 ms",
     "unstable (Section 5.3)"),
    ("lqr-3modes-35ms-uncompensated", (), "Delay: LQR 3 modes, 35 ms, no compensation",
     "compensation needed (Section 4)"),
    ("ioc-closed-35ms", ("controller.delay=0.0", "guard.bound=1e6",
                         'guard.bounds={ "frame.x[*]" = 0.05 }'),
     "Delay: IOC closed-loop, 35 ms, no compensation", "compensation needed (Section 5.3)"),
]
WHITE_NOISE = [
    ("uncontrolled-whitenoise", (), "uncontrolled"),
    ("lqr-3modes-35ms-whitenoise", (), "LQR 3 modes"),
    ("lqr-1mode-filter-88ms-whitenoise", (), "LQR mode 1, filter"),
    ("ioc-open-closed-35ms", ("ground.record=whitenoise", "ground.scale=1.0",
                              "ground.wn_f_low=0.5", "ground.wn_f_high=20.0",
                              "ground.wn_rms=0.3", "ground.wn_duration=60.0",
                              "ground.wn_seed=1", "experiment.stop=60.0"), "IOC open-closed"),
]
RECORD = ([f"frame.{q}[{i}]" for q in ("x", "drift", "a") for i in (1, 2, 3)]
          + ["ground.ag", "tendon.F"])
@dataclass
class Run:
    """What the report needs of one run (picklable, small)."""

    name: str
    label: str
    time: np.ndarray
    data: dict[str, np.ndarray]
    diverged: bool
    message: str | None
    wall: float

    def peak(self, var: str) -> float:
        return float(np.max(np.abs(self.data[var]))) if var in self.data else math.nan

    def __getitem__(self, var: str) -> np.ndarray:
        return self.data[var]


def run_all(jobs: list[tuple[str, tuple[str, ...], str]], workers: int, out: Path,
            fmus: str = "pythonfmu") -> list[Run]:
    """Run the jobs as one sweep (:mod:`orchestrator.sweep.engine`: ``workers`` Dask worker
    processes, or this process for 1); their files, time series included, go to ``out``."""
    points = []
    for i, (name, overrides, _) in enumerate(jobs):
        comps = sc.load(name, list(overrides)).components
        record = [v for v in RECORD if v.split(".")[0] in comps]
        points.append(sw.Point(i, "report", name, {},
                               (*overrides, f"record.variables={json.dumps(record)}")))
    shutil.rmtree(out, ignore_errors=True)  # the runs of an earlier report
    try:
        res = sw.run(sw.Sweep("report", "the report's experiment set", points, [], None),
                     out=out, workers=workers if workers > 1 else 0, outputs=True,
                     progress=False, fmus=fmus)
    except sw.SweepInterrupted as exc:  # no --resume here: say what is kept
        raise Interrupted(exc.signum, f"interrupted by {signal_name(exc.signum)}: the report "
                                      f"was not written; {exc.done} of {exc.total} runs done, "
                                      f"their files in {out}") from None
    runs = []
    for (name, _, label), p, (_, row) in zip(jobs, points, res.table.iterrows(), strict=True):
        if row["status"] == "failed":
            raise MdofError(f"{name}: {row['error']}")
        df = pd.read_parquet(out / "points" / f"{p.id}.parquet")
        diverged = row["status"] == "diverged"
        runs.append(Run(name, label, df["time"].to_numpy(),
                        {c: df[c].to_numpy() for c in df.columns if c != "time"}, diverged,
                        row["error"] if diverged else None, float(row["run_time_s"])))
    return runs


# -- tables -------------------------------------------------------------------------------------
def _diff(ours: float, theirs: float) -> str:
    return f"{100 * (ours / theirs - 1):+.1f} %" if theirs else "—"


def modal_table() -> tuple[str, dict[str, list[float]]]:

    m = Structure().modal
    ours = {"frequency_hz": [float(f) for f in m.frequency_hz],
            "damping_pct": [100 * float(z) for z in m.damping]}
    lines = ["| mode | f report (Hz) | f model (Hz) | diff | zeta report (%) | zeta model (%) | diff |",
             "|---|---|---|---|---|---|---|"]
    for i in range(3):
        f0, f1 = TABLE_5_I["frequency_hz"][i], ours["frequency_hz"][i]
        z0, z1 = TABLE_5_I["damping_pct"][i], ours["damping_pct"][i]
        lines.append(f"| {i + 1} | {f0:.2f} | {f1:.3f} | {_diff(f1, f0)} | {z0:.2f} | {z1:.2f} "
                     f"| {_diff(z1, z0)} |")
    return "\n".join(lines), ours


def lqr_tables() -> tuple[str, dict[str, dict[str, list[float]]]]:

    out: dict[str, dict[str, list[float]]] = {}
    parts = []
    for modes in (3, 1):
        d = design_report(modes)
        ref = TABLE_5_II[modes]
        out[str(modes)] = {"gain": d["gain"], "frequency_hz": d["frequency_hz"],
                           "damping_pct": d["damping_pct"]}
        lines = [f"**{'Three controlled modes' if modes == 3 else 'One controlled mode'}**", "",
                 "| quantity | report | model | diff |", "|---|---|---|---|"]
        labels = ["x1", "x2", "x3", "v1", "v2", "v3"]
        for i in range(6):
            lines.append(f"| G {labels[i]} ({'in/in' if i < 3 else 'in-s/in'}) | "
                         f"{ref['gain'][i]:.4f} | {d['gain'][i]:.4f} | "
                         f"{_diff(d['gain'][i], ref['gain'][i])} |")
        for i in range(3):
            lines.append(f"| f{i + 1} (Hz) | {ref['frequency_hz'][i]:.2f} | "
                         f"{d['frequency_hz'][i]:.3f} | "
                         f"{_diff(d['frequency_hz'][i], ref['frequency_hz'][i])} |")
        for i in range(3):
            lines.append(f"| zeta{i + 1} (%) | {ref['damping_pct'][i]:.2f} | "
                         f"{d['damping_pct'][i]:.2f} | "
                         f"{_diff(d['damping_pct'][i], ref['damping_pct'][i])} |")
        parts.append("\n".join(lines))
    return "\n\n".join(parts), out


RESPONSES = {"x": ("rel. displacement", "in"), "drift": ("story drift", "in"),
             "a": ("abs. acceleration", "g")}
IOC_KEY = {"ioc-open-35ms": "open", "ioc-open-closed-35ms": "open-closed",
           "ioc-closed-35ms": "closed"}


def _scale(q: str) -> float:

    return G0 if q == "a" else INCH


def reductions(r: Run, base: Run) -> dict[str, list[float]]:
    """100 (1 - peak / uncontrolled peak) per response and floor (Table 5-III's Red.)."""
    return {q: [100 * (1 - r.peak(f"frame.{q}[{i}]") / base.peak(f"frame.{q}[{i}]"))
                for i in (1, 2, 3)] for q in RESPONSES}


def force_pct(r: Run) -> float:

    return 100 * r.peak("tendon.F") / (WEIGHT_LB * LBF)


def peaks_table(runs: list[Run]) -> str:
    """Table 5-III layout for every El Centro run: model (report) peaks and reductions."""

    base = runs[0]
    head = "| run | floor | " + " | ".join(
        f"{n} ({u}) | red. %" for n, u in RESPONSES.values()) + " |"
    lines = [head, "|" + "---|" * (2 + 2 * len(RESPONSES))]
    for r in runs:
        ref = TABLE_5_III["uncontrolled" if r is base else IOC_KEY.get(r.name, "")] \
            if (r is base or r.name in IOC_KEY) else None
        red = reductions(r, base)
        for i in (1, 2, 3):
            cells = []
            for q in RESPONSES:
                v = r.peak(f"frame.{q}[{i}]") / _scale(q)
                cells.append(f"{v:.4f}" + (f" ({ref[q][i - 1]:.4f})" if ref else ""))
                if r is base:
                    cells.append("—")
                else:
                    rr = ref["red"][q][i - 1] if ref else None
                    cells.append(f"{red[q][i - 1]:.1f}" + (f" ({rr:.1f})" if rr is not None else ""))
            label = r.label + (" (DIVERGED)" if r.diverged else "") if i == 1 else ""
            lines.append(f"| {label} | {i} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def efficiency_table(runs: list[Run]) -> str:
    """Per run: efficiency per response and overall (mean reduction), peak force (% of W)."""

    base = runs[0]
    lines = ["| run | " + " | ".join(f"Effi. {n} %" for n, _ in RESPONSES.values())
             + " | efficiency % | peak force % W |", "|---|---|---|---|---|---|"]
    for r in runs[1:]:
        ref = TABLE_5_III.get(IOC_KEY.get(r.name, ""))
        red = reductions(r, base)
        effs = {q: float(np.mean(red[q])) for q in RESPONSES}
        overall = float(np.mean(list(effs.values())))
        cells = [f"{effs[q]:.1f}" + (f" ({ref['eff'][q]:.1f})" if ref else "") for q in RESPONSES]
        rep_overall = f" ({np.mean(list(ref['eff'].values())):.1f})" if ref else ""
        rep_force = f" ({ref['force_pct']:.2f})" if ref else ""
        lines.append(f"| {r.label} | " + " | ".join(cells)
                     + f" | {overall:.1f}{rep_overall} | {force_pct(r):.2f}{rep_force} |")
    return "\n".join(lines)


# -- figures ------------------------------------------------------------------------------------
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def fig_histories(runs: list[Run], q: str, figs: tuple[int, int, int], what: str,
                  path: Path) -> str:
    """Rows: uncontrolled then each controller; columns: floors 1-3 (one report figure each)."""
    plt = _plt()
    scale, unit = ((1e3, "rel. displacement (mm)") if q == "x"
                   else (1.0, "abs. acceleration (m/s$^2$)"))
    fig, axes = plt.subplots(len(runs), 3, figsize=(14, 1.9 * len(runs) + 0.8), sharex=True,
                             sharey="col", squeeze=False)
    for col, i in enumerate((1, 2, 3)):
        for row, r in enumerate(runs):
            ax = axes[row, col]
            if row:
                ax.plot(runs[0].time, scale * runs[0].data[f"frame.{q}[{i}]"], color="0.75",
                        lw=0.6, label="uncontrolled")
            ax.plot(r.time, scale * r.data[f"frame.{q}[{i}]"], lw=0.6, color=f"C{row}",
                    label=r.label)
            ax.grid(alpha=0.3)
            ax.legend(loc="upper right", fontsize=7)
            if col == 0:
                ax.set_ylabel(f"{unit}")
        axes[0, col].set_title(f"Fig. 5-{figs[col]}: floor {i}")
        axes[-1, col].set_xlabel("time (s)")
    fig.suptitle(f"Figs. 5-{figs[0]} to 5-{figs[2]}: {what} under El Centro 25 % "
                 "(model, this package)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path.name


def fig_frfs(runs: list[Run], figs: tuple[int, int, int], path: Path) -> tuple[str, str]:
    """Acceleration FRFs |a_i / ag| from banded white noise, uncontrolled against controlled."""

    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(14, 4), sharey=True)
    bands = [(1.0, 4.0), (5.0, 9.0), (9.5, 14.0)]
    rows = []
    for k, r in enumerate(runs):
        frfs = acceleration_frfs(r, nperseg=min(8192, len(r.time) // 4))
        for col, frf in enumerate(frfs.values()):
            keep = frf.f <= 16
            axes[col].semilogy(frf.f[keep], frf.magnitude[keep], lw=0.9, color=f"C{k}",
                               label=r.label)
            if col == 2:
                pk = find_peaks_in_bands(frf, bands)
                rows.append((r.label, pk))
    for col in range(3):
        axes[col].set_title(f"Fig. 5-{figs[col]}: floor {col + 1}")
        axes[col].set_xlabel("frequency (Hz)")
        axes[col].grid(alpha=0.3, which="both")
    axes[0].set_ylabel("|absolute acceleration / ground acceleration| (-)")
    axes[0].legend(fontsize=8)
    fig.suptitle(f"Figs. 5-{figs[0]} to 5-{figs[2]}: acceleration frequency responses from "
                 "banded white noise (0.5-20 Hz, 0.3 m/s$^2$ rms, 60 s)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    lines = ["| run (floor 3 FRF) | peak 1: Hz, gain | peak 2: Hz, gain | peak 3: Hz, gain |",
             "|---|---|---|---|"]
    for label, pk in rows:
        lines.append(f"| {label} | " + " | ".join(f"{f:.2f}, {m:.2f}" for f, m in pk) + " |")
    return path.name, "\n".join(lines)


def fig_forces(runs: list[Run], number: int, what: str, path: Path) -> str:
    plt = _plt()

    fig, axes = plt.subplots(len(runs), 1, figsize=(11, 2.0 * len(runs) + 0.6), sharex=True,
                             sharey=True, squeeze=False)
    for ax, (k, r) in zip(axes[:, 0], enumerate(runs), strict=True):
        ax.plot(r.time, r.data["tendon.F"] / 1e3, lw=0.6, color=f"C{k + 1}", label=r.label)
        ax.set_ylabel("force (kN)")
        peak = r.peak("tendon.F")
        ax.set_title(f"{r.label}: peak {peak / 1e3:.2f} kN = {peak / LBF:.0f} lb "
                     f"({force_pct(r):.2f} % of the weight)", fontsize=9)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle(f"Fig. 5-{number}: tendon force on floor 1, {what}, El Centro 25 %")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path.name


def fig_actuator_frfs(path: Path) -> str:
    """|F / cmd| and |tension / cmd| of the coupled frame and tendons (``lqr-3modes-35ms``, the
    loop cut at the command) for the kinematic, default hydraulic and calibrated actuators."""
    plt = _plt()
    cut = "controller.u -> tendon.stroke_cmd"
    f = np.linspace(0.2, 15.0, 741)  # 0.02 Hz
    models = {"kinematic": [], "hydraulic (defaults)": ["tendon.actuator=hydraulic"],
              "hydraulic (calibrated)": measurement.tendon_overrides()}
    fig, axes = plt.subplots(1, 2, figsize=(13, 4), sharey=True)
    for label, sets in models.items():
        h = loop_input_frf("lqr-3modes-35ms", sets, cut, ["tendon.F", "tendon.tension"], f)
        for ax, (var, what) in zip(axes, (("tendon.F", "applied force 4 kc cos(alpha) x_p"),
                                          ("tendon.tension", "tendon tension (load cell)")),
                                   strict=True):
            ax.semilogy(f, np.abs(h[var]) / 1e6, label=label)
            ax.set_title(what)
    k0 = Structure().K.copy()
    k0[0, 0] -= 4 * Structure().kc * np.cos(Structure().alpha) ** 2
    f0 = float(np.sqrt(sla.eigh(k0, Structure().M, eigvals_only=True)[0]) / (2 * np.pi))
    for ax in axes:
        ax.axvline(f0, color="0.6", ls=":", label=f"frame without tendons {f0:.3f} Hz")
        ax.set_xlabel("frequency (Hz)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("|output / command| (N/um)")
    axes[1].legend(fontsize=8)
    fig.suptitle("Frequency response from the actuator command (exact, sampled loop at 1 ms)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path.name


def fig_demo(r: Run, expected: str, note: str, path: Path) -> tuple[str, str]:
    """Floor displacements of a stability demonstration with its verdict written on it."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(11, 3.4))
    for i in (1, 2, 3):
        ax.plot(r.time, 1e3 * r.data[f"frame.x[{i}]"], lw=0.6, label=f"floor {i}")
    verdict = (f"DIVERGED: {r.message.removeprefix('diverged: ')}" if r.diverged
               else f"STABLE over {r.time[-1]:.1f} s (peak |x3| = {1e3 * r.peak('frame.x[3]'):.1f} mm)")
    ax.text(0.01, 0.95, f"verdict: {verdict}\nreport: {expected}" + (f"; {note}" if note else ""),
            transform=ax.transAxes,
            va="top", fontsize=9, bbox={"facecolor": "white", "alpha": 0.85})
    ax.set_xlabel("time (s)")
    ax.set_ylabel("floor displacement (mm)")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title(r.label)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path.name, verdict


def _figures(out: Path, by: dict[str, Run], demos: list[Run], wn: list[Run]
             ) -> tuple[dict[str, str], str, str, str, str, list[str]]:
    """The report's figures of the runs (``by``: the El Centro runs by name; the stability
    demonstrations; the white-noise runs): (file names by key, the two FRF figures and their
    tables, the demonstrations' rows)."""
    classical = [by["uncontrolled"], by["lqr-3modes-35ms"], by["lqr-1mode-filter-88ms"]]
    ioc = [by["uncontrolled"], by["ioc-open-35ms"], by["ioc-open-closed-35ms"],
           by["ioc-closed-35ms"]]
    figs = {
        "acc_classical": fig_histories(classical, "a", (8, 9, 10), "floor absolute accelerations, "
                                       "classical closed-loop algorithms", out / "fig5_08-10.png"),
        "disp_classical": fig_histories(classical, "x", (19, 20, 21), "floor relative "
                                        "displacements, classical algorithms",
                                        out / "fig5_19-21.png"),
        "disp_ioc": fig_histories(ioc, "x", (12, 13, 14), "floor relative displacements, "
                                  "instantaneous optimal algorithms", out / "fig5_12-14.png"),
        "force_ioc": fig_forces(ioc[1:], 18, "instantaneous optimal algorithms",
                                out / "fig5_18.png"),
        "force_classical": fig_forces(classical[1:], 22, "classical algorithms",
                                      out / "fig5_22.png"),
    }
    frf_c, frf_c_tab = fig_frfs(wn[:3], (5, 6, 7), out / "fig5_05-07.png")
    frf_i, frf_i_tab = fig_frfs([wn[0], wn[3]], (15, 16, 17), out / "fig5_15-17.png")
    demo_md = []
    for k, (r, (_, _, _, expected)) in enumerate(zip(demos, DEMOS, strict=True)):
        name, verdict = fig_demo(r, expected, "", out / f"demo_{k + 1}.png")
        demo_md.append(f"| {r.label} | `{r.name}` | {verdict} | {expected} |")
        figs[f"demo_{k + 1}"] = name
    return figs, frf_c, frf_c_tab, frf_i, frf_i_tab, demo_md


# -- output -------------------------------------------------------------------------------------
def _html(md: str, folder: Path) -> str:
    """The report's markdown subset (headings, paragraphs, tables, images) as HTML."""
    out, table = [], []

    def flush():
        if table:
            rows = [r for r in table if not re.fullmatch(r"\|[-|\s]+\|", r)]
            cells = [[c.strip() for c in r.strip().strip("|").split("|")] for r in rows]
            html = "<table><tr>" + "".join(f"<th>{c}</th>" for c in cells[0]) + "</tr>"
            for row in cells[1:]:
                html += "<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in row) + "</tr>"
            out.append(html + "</table>")
            table.clear()

    for line in md.splitlines():
        if line.startswith("|"):
            table.append(line)
            continue
        flush()
        m = re.fullmatch(r"!\[(.*)\]\((.*)\)", line.strip())
        if m:
            data = base64.b64encode((folder / m.group(2)).read_bytes()).decode()
            out.append(f'<figure><img alt="{m.group(1)}" src="data:image/png;base64,{data}">'
                       f"<figcaption>{m.group(1)}</figcaption></figure>")
        elif line.startswith("#"):
            n = len(line) - len(line.lstrip("#"))
            out.append(f"<h{n}>{_inline(line[n:].strip())}</h{n}>")
        elif line.strip():
            out.append(f"<p>{_inline(line)}</p>")
    flush()
    style = ("body{font-family:sans-serif;max-width:1200px;margin:auto}table{border-collapse:"
             "collapse;font-size:13px}td,th{border:1px solid #bbb;padding:2px 6px}"
             "img{max-width:100%}")
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>NCEER-88-0025 "
            f"reproduced</title><style>{style}</style></head><body>{''.join(out)}</body></html>")


def _inline(text: str) -> str:
    text = text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    text = re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", text)
    return re.sub(r"`(.+?)`", r"<code>\1</code>", text)


def run_json(r: Run) -> dict[str, Any]:
    def peaks(q: str) -> list[float]:
        return [r.peak(f"frame.{q}[{i}]") for i in (1, 2, 3)]

    f = r.peak("tendon.F")
    return {"peak_displacement_m": peaks("x"), "peak_drift_m": peaks("drift"),
            "peak_abs_acceleration_mps2": peaks("a"),
            "peak_force_n": 0.0 if math.isnan(f) else f, "diverged": r.diverged}


#: the report's self-check: one controlled scenario, 5 s of the record, on both builds
CHECK_SCENARIO, CHECK_STOP, CHECK_TOL = "ioc-closed-35ms", 5.0, 1e-12


def self_check_pair(scenario: str = CHECK_SCENARIO, stop: float = CHECK_STOP
                 ) -> tuple[sc.Scenario, sc.Scenario]:
    """The two scenarios of the self-check, ``scenario`` for ``stop`` s on the pythonfmu and
    on the native FMUs, made ready now (native FMUs and description files written, the
    pythonfmu FMUs built if stale); :func:`max_rel_diff` runs them (beside the report's runs)."""
    from orchestrator.cosim.master import fmu_set
    from orchestrator.cosim.resolve import as_native

    s = sc.load(scenario, [f"experiment.stop={stop!r}"])
    ns = as_native(s)
    fmu_set(s)  # resolved now, not in a worker
    return s, ns


def max_rel_diff(a_scenario: sc.Scenario, b_scenario: sc.Scenario) -> float:
    """Run both scenarios; their largest difference relative to each recorded signal's peak
    (inf when they record different columns or rows)."""
    from orchestrator.cosim.master import run as run_scenario

    a = run_scenario(a_scenario, progress=False).frame()
    b = run_scenario(b_scenario, progress=False).frame()
    if list(a.columns) != list(b.columns) or len(a) != len(b):
        return math.inf
    worst = 0.0
    for c in a.columns:
        x, y = a[c].to_numpy(float), b[c].to_numpy(float)
        peak = float(np.abs(x).max()) if len(x) else 0.0
        d = float(np.abs(x - y).max()) if len(x) else 0.0
        worst = max(worst, d / peak if peak > 0 else (0.0 if d == 0 else math.inf))
    return worst


def _captured(fn: Any, *args: Any) -> tuple[bool, Any]:
    """(True, fn(*args)), or (False, its MdofError): returned, not raised, so that Dask does
    not print the refusal and its traceback on the terminal (the report prints it once)."""
    try:
        return True, fn(*args)
    except MdofError as exc:
        return False, exc


class _Beside:
    """Work beside the report's runs: tasks of the shared worker pool at a lower priority than
    the runs and the study (so they fill the pool's idle time and the end), or, without a
    pool, one thread of this process."""

    def __init__(self, workers: int) -> None:
        self.client = sw.shared_client(workers)
        self.thread = None if self.client is not None else ThreadPoolExecutor(1)
        self.futures: list[Any] = []

    def submit(self, fn: Any, *args: Any) -> Any:
        fut = (self.client.submit(_captured, fn, *args, pure=False, priority=-1)
               if self.client is not None else self.thread.submit(_captured, fn, *args))
        self.futures.append(fut)
        return fut

    @staticmethod
    def result(fut: Any) -> Any:
        """The task's value; its MdofError raised here."""
        ok, value = fut.result()
        if not ok:
            raise value
        return value

    def __enter__(self) -> _Beside:
        return self

    def __exit__(self, *exc: Any) -> None:
        """Cancel what has not run (after a failure or an interrupt; nothing is left after
        success)."""
        if self.client is not None:
            self.client.cancel([f for f in self.futures if not f.done()])
        else:
            self.thread.shutdown(wait=True, cancel_futures=True)


def build_report(out: Path, workers: int = 2, progress: bool = True,
                 stop: float | None = None, fmus: str = "pythonfmu") -> dict[str, Any]:
    """Run the experiment set and write report.md, report.html, report.json and PNGs
    (:func:`_build_report`); the runs and the study share one pool of ``workers``."""
    from orchestrator.cosim.output import claim

    t0 = time.perf_counter()
    with claim(out), sw.shared_pool(workers):  # out checked before the first run, held to the end
        return _build_report(Path(out), workers, progress, stop, fmus, t0)


def _build_report(out: Path, workers: int, progress: bool, stop: float | None,
                  fmus: str, t0: float) -> dict[str, Any]:
    """Run the experiment set and write report.md, report.html, report.json and PNGs.

    ``fmus``: the FMU build every run and the study use (``pythonfmu`` or ``native``: each
    run a description file on the native FMUs, docs/native.md). With native FMUs the report
    checks itself: :func:`self_check_pair` on one controlled scenario must stay within
    ``CHECK_TOL`` of each peak (report.json ``pythonfmu_native_max_rel_diff``), else
    MdofError.

    ``stop`` shortens every run (and the study) to that many seconds: a quick check of the
    machinery, not the report's numbers.
    """

    def say(msg: str) -> None:
        if progress:
            print(f"[{time.perf_counter() - t0:6.1f} s] {msg}", file=sys.stderr, flush=True)

    jobs = ([(n, (), lbl) for n, lbl in EL_CENTRO] + [(n, o, lbl) for n, o, lbl, _ in DEMOS]
            + [(n, o, lbl) for n, o, lbl in WHITE_NOISE]
            + measurement.jobs()  # the shipped calibrated frame, not re-calibrated here
            + measurement.csi_jobs())  # the shipped calibrated actuator, likewise
    short = () if stop is None else (f"experiment.stop={stop!r}",)
    jobs = [(n, (*o, *short), lbl) for n, o, lbl in jobs]
    phases: dict[str, float] = {"worker pool start": round(time.perf_counter() - t0, 3)}
    mark = [time.perf_counter()]
    say(f"worker pool start: {phases['worker pool start']:.1f} s")

    def phase(name: str) -> None:
        now = time.perf_counter()
        phases[name] = round(now - mark[0], 3)
        mark[0] = now
        say(f"{name}: {phases[name]:.1f} s")

    agree = None
    check = self_check_pair() if fmus == "native" else None
    if fmus == "native":  # every run's native FMUs made here, before the tasks start
        from orchestrator.cosim.resolve import as_native

        for n, o, _ in jobs:
            as_native(sc.load(n, list(o)))
        phase("native FMUs and description files")
    with _Beside(workers) as beside:
        stab = {k: beside.submit(stability_loop, *k) for k in stability_loops()}
        rob = {n: beside.submit(robust_loop, n) for n in STABLE + UNSTABLE}
        checked = beside.submit(max_rel_diff, *check) if check else None
        say(f"running {len(jobs)} scenarios on {workers} processes ({fmus} FMUs); beside them "
            f"the stability and robustness sections ({len(stab) + len(rob)} tasks)"
            + (f" and the self-check: {CHECK_SCENARIO} for {CHECK_STOP:g} s on the "
               "pythonfmu and the native FMUs" if check else ""))
        runs = run_all(jobs, workers, out / "runs", fmus)
        phase(f"{len(jobs)} runs")
        ec = runs[:len(EL_CENTRO)]
        demos = runs[len(EL_CENTRO):len(EL_CENTRO) + len(DEMOS)]
        wn = runs[len(EL_CENTRO) + len(DEMOS):len(EL_CENTRO) + len(DEMOS) + len(WHITE_NOISE)]
        n_cal = len(EL_CENTRO) + len(DEMOS) + len(WHITE_NOISE)
        n_csi = n_cal + len(measurement.jobs())
        calibrated = {r.name: r for r in runs[n_cal:n_csi]}
        csi = {("uncontrolled" if r.name == measurement.AS_RUN else r.name): r for r in runs[n_csi:]}
        say("Fig. 5-11 parameter study")
        points = (study_points(qr=FIG_QR[:5], beta=[0.0, 0.5, 1.0]) if stop is None
                  else study_points(qr=[5e4], beta=[0.5], sets=short))
        study = run_study(points, jobs=workers, progress=False, fmus=fmus)
        phase(f"Fig. 5-11 study ({len(points)} points)")
        study.to_csv(out / "fig5_11.csv", index=False)
        plot_study(study, out / "fig5_11.png")
        say("tables and figures")

        modal_md, modal = modal_table()
        lqr_md, lqr = lqr_tables()
        by = {r.name: r for r in ec}
        figs, frf_c, frf_c_tab, frf_i, frf_i_tab, demo_md = _figures(out, by, demos, wn)
        delayed = design_report(3, delay=0.035)
        against = measurement.compare(by, calibrated, csi)
        csi_md = measurement.csi_markdown(against, measurement.lqr_damping())
        figs["actuator_frf"] = fig_actuator_frfs(out / "actuator_frf.png")
        phase("tables and figures")
        stability_md = stability_section(out, {k: beside.result(f) for k, f in stab.items()})
        robust_md = robust_section(out, {n: beside.result(f) for n, f in rob.items()})
        if checked is not None:
            agree = beside.result(checked)
            say(f"pythonfmu vs native: largest difference {agree:.2e} of each peak "
                f"(limit {CHECK_TOL:g})")
            if not agree <= CHECK_TOL:
                raise MdofError(f"the native FMUs differ from the pythonfmu FMUs by "
                                f"{agree:.3g} of a peak in {CHECK_SCENARIO} (limit "
                                f"{CHECK_TOL:g}): report not written")
        phase("stability and robustness sections and self-check (what was left of them)")
    md = [
        "# NCEER-88-0025 reproduced: active tendon control of a 3-story frame",
        "",
        "Generated by `mdof run` (mdof-active-control). Every run is a co-simulation of the "
        "package's FMI 2.0 FMUs under the report's exact 35 ms / 88 ms loop delays; all values "
        "are the model's, next to the report's in parentheses or in their own column. SI "
        "internally; tables in the report's units (in, lb, s, g).",
        "",
        "## Table 5-I: modal properties of the model structure",
        "", modal_md, "",
        "## Table 5-II: classical optimal control (Q = [[K,0],[0,0]], R = 20 kc)",
        "", lqr_md, "",
        f"Under the exact sampled loop with a 35 ms delay (3 modes): compensated damping "
        f"{', '.join(f'{d:.2f}' for d in delayed['achieved_damping_pct'])} % (stable: "
        f"{delayed['stable']}); uncompensated "
        f"{', '.join(f'{d:.2f}' for d in delayed['uncompensated_damping_pct'])} % (stable: "
        f"{delayed['uncompensated_stable']}).",
        "",
        "## Table 5-III: peak responses under El Centro 25 %",
        "Peaks model (report); reductions in % against the model's own uncontrolled run. The "
        "report's values exist for the uncontrolled and the three instantaneous algorithms.",
        "", peaks_table(ec), "",
        "Efficiencies (mean reductions) and peak tendon force in % of the 6250 lb weight:",
        "", efficiency_table(ec), "",
        "## Model against measurement",
        "", measurement.markdown(against), "",
        csi_md, "",
        f"![Actuator FRFs from the command: applied force and tendon tension, kinematic and "
        f"hydraulic]({figs['actuator_frf']})", "",
        "## Figures",
        f"![Figs. 5-8 to 5-10: floor accelerations, classical algorithms]({figs['acc_classical']})",
        f"![Figs. 5-19 to 5-21: floor relative displacements, classical algorithms]"
        f"({figs['disp_classical']})",
        f"![Figs. 5-12 to 5-14: floor relative displacements, instantaneous algorithms]"
        f"({figs['disp_ioc']})",
        f"![Fig. 5-18: control forces, instantaneous algorithms]({figs['force_ioc']})",
        f"![Fig. 5-22: control forces, classical algorithms]({figs['force_classical']})",
        f"![Figs. 5-5 to 5-7: acceleration FRFs, classical algorithms]({frf_c})",
        "", frf_c_tab, "",
        f"![Figs. 5-15 to 5-17: acceleration FRFs, instantaneous open-closed-loop]({frf_i})",
        "", frf_i_tab, "",
        "![Fig. 5-11: efficiency against Q/R and beta](fig5_11.png)",
        "",
        stability_md,
        robust_md,
        "## Stability demonstrations",
        "| demonstration | scenario | verdict (this model) | report |", "|---|---|---|---|",
        *demo_md, "",
        *[f"![{DEMOS[k][2]}]({figs[f'demo_{k + 1}']})" for k in range(len(DEMOS))],
        "",
        f"Wall time {time.perf_counter() - t0:.0f} s for {len(jobs)} runs and "
        f"{len(points)} study points on the {fmus} FMUs"
        + ("." if agree is None else f"; the native FMUs agree with the pythonfmu FMUs within "
           f"{agree:.1e} of each peak ({CHECK_SCENARIO}, {CHECK_STOP:g} s)."),
    ]
    text = "\n".join(md) + "\n"
    write_text(out / "report.md", text)
    write_text(out / "report.html", _html(text, out))
    phase("report files")
    data = {"fmus": fmus, "pythonfmu_native_max_rel_diff": agree, "phases_s": phases,
            "modal": modal, "lqr": lqr, "model_against_measurement": against,
            "runs": {r.name: run_json(r) for r in ec + [d for d in demos
                                                         if d.name not in by]}}
    write_json(out / "report.json", data)
    say(f"wrote {out / 'report.md'}, report.html, report.json")
    return data
