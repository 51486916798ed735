"""``mdof study beyond-yield``: the controllers on the yielding frame (docs/nonlinear.md).

El Centro 1940 NS at 25 / 50 / 100 %, uncontrolled and under the LQR (``lqr-3modes-35ms``)
and IOC (``ioc-closed-35ms``) controllers designed on the linear frame, each on the linear
Frame and on NonlinearFrame, with a zero-input tail of 10 s after the record. Per run: peak
and residual drift per story, ductility demand (peak drift over the yield drift), hysteretic
energy, peak control force and stroke; per controller the peak-drift reductions on both
models; the story shear-drift loops as a figure; a sweep over the yield drift (uncontrolled,
100 %); and the closed loops' stability at the post-yield tangent stiffness of every yield
pattern, composed by ``mdof analyze``'s machinery with the frame's K replaced by the tangent.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import numpy as np

from orchestrator.analysis.stability import load_analysis
from orchestrator.cosim import interrupt
from orchestrator.cosim import scenario as sc
from orchestrator.cosim.master import run
from orchestrator.errors import Interrupted
from orchestrator.files import write_json, write_text
from structure_fmu.nonlinear_frame import POST_YIELD_RATIO, YIELD_DRIFT, shear_fit, shear_stiffness
from structure_fmu.structure import Structure

#: the compared cases: label -> shipped (linear, 25 %) scenario
CASES = {"uncontrolled": "uncontrolled", "lqr": "lqr-3modes-35ms", "ioc": "ioc-closed-35ms"}
CONTROLLED = ("lqr", "ioc")
SCALES = (0.25, 0.5, 1.0)
RECORD_END = 31.18  # s, the El Centro record
TAIL = 10.0  # s of zero input after it
RESIDUAL_WINDOW = 2.0  # s: the residual drift is the mean drift over the run's last 2 s
YIELD_SWEEP = (0.006, 0.008, 0.010, 0.012)  # m


def run_case(case: str, scale: float, nonlinear: bool, stop: float,
             sets: list[str] | None = None) -> Any:
    """One run: ``case`` of :data:`CASES` at ``scale`` of El Centro, on NonlinearFrame or the
    linear Frame, up to ``stop`` (s)."""
    over = [f"ground.scale={scale!r}", f"experiment.stop={stop!r}", *(sets or [])]
    if nonlinear:
        over.insert(0, "frame.fmu=NonlinearFrame")
    return run(CASES[case], over)


def metrics(res: Any, yield_drift: float = YIELD_DRIFT) -> dict[str, Any]:
    """Peak and residual drift (m), ductility demand, hysteretic energy (J), peak control force
    (N) and stroke (m) of one run."""
    t = res.time
    last = t >= t[-1] - RESIDUAL_WINDOW
    out: dict[str, Any] = {"status": res.status}
    for i in (1, 2, 3):
        d = res[f"frame.drift[{i}]"]
        out[f"peak_drift_{i}"] = float(np.abs(d).max())
        out[f"residual_drift_{i}"] = float(np.mean(d[last]))
        out[f"ductility_{i}"] = out[f"peak_drift_{i}"] / yield_drift
    names = set(res.names)
    out["hysteretic_energy"] = (float(res["frame.hysteretic_energy"][-1])
                                if "frame.hysteretic_energy" in names else 0.0)
    out["peak_force"] = float(np.abs(res["tendon.F"]).max()) if "tendon.F" in names else 0.0
    out["peak_stroke"] = (float(np.abs(res["tendon.stroke"]).max())
                          if "tendon.stroke" in names else 0.0)
    return out


def energy_balance(res: Any) -> dict[str, float]:
    """The run's energy balance from its outputs alone (relative coordinates; not the FMU's
    energy output): the input work of F - M ag (held over each step) on the displacement
    increments against kinetic energy + damping work + restoring work (trapezoidal).
    Returns the largest |imbalance| and the largest |input energy| (J)."""
    s = Structure()
    m = np.diag(s.M)
    x = np.column_stack([res[f"frame.x[{i}]"] for i in (1, 2, 3)])
    v = np.column_stack([res[f"frame.v[{i}]"] for i in (1, 2, 3)])
    r = np.column_stack([res[f"frame.R[{i}]"] for i in (1, 2, 3)])
    f = np.zeros_like(x)
    if "tendon.F" in res.names:
        f[:, 0] = res["tendon.F"]
    load = f - np.outer(res["ground.ag"], m)
    dx = np.diff(x, axis=0)
    work = (np.sum(load[:-1] * dx, axis=1) - np.sum((0.5 * (v[1:] + v[:-1]) @ s.C.T) * dx, axis=1)
            - np.sum(0.5 * (r[1:] + r[:-1]) * dx, axis=1))
    e_in = np.cumsum(np.sum(load[:-1] * dx, axis=1))
    imbalance = 0.5 * np.sum(m * v[1:] ** 2, axis=1) - np.cumsum(work)
    return {"max_imbalance": float(np.abs(imbalance).max()),
            "max_input": float(np.abs(e_in).max())}


def tangent_stiffness(pattern: tuple[int, ...], ratio: float = POST_YIELD_RATIO) -> np.ndarray:
    """Table 5-I's tangent stiffness with the stories of ``pattern`` (0/1 each) yielded."""
    s = Structure()
    k = shear_fit(s.K)
    r = np.where(np.array(pattern) == 1, ratio, 1.0)
    return s.K - shear_stiffness(k) + shear_stiffness(r * k)


def tangent_stability(ratio: float = POST_YIELD_RATIO) -> list[dict[str, Any]]:
    """The LQR and IOC loops (35 ms, designed on Table 5-I) with the frame at the tangent
    stiffness of every yield pattern, the controller unchanged: verdict, spectral radius and
    the least-decaying pole."""
    rows = []
    for case in CONTROLLED:
        for pattern in itertools.product((0, 1), repeat=3):
            kt = tangent_stiffness(pattern, ratio)
            sets = [f"frame.K[{i + 1},{j + 1}]={float(kt[i, j])!r}"
                    for i in range(3) for j in range(3)]
            a = load_analysis(sc.load(CASES[case], sets), margins=False, classical=False,
                              rms=False)
            pole = max(a["other_poles"] + a["modes"],  # (an overdamped mode has no rate)
                       key=lambda p: -math.inf if p["rate_per_s"] is None else p["rate_per_s"])
            rows.append({"case": case, "yielded": "".join(map(str, pattern)),
                         "stable": a["stable"], "spectral_radius": a["spectral_radius"],
                         "least_decaying": a["least_decaying"]["origin"],
                         "rate_per_s": a["least_decaying"]["rate_per_s"],
                         "frequency_hz": pole.get("frequency_hz")
                         if pole.get("oscillatory", True) else None})
    return rows


def plot_loops(runs: dict[str, Any], path: Path) -> Path:
    """Story shear against story drift, one panel per story, one curve per run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 4), constrained_layout=True)
    for i, ax in enumerate(axes, start=1):
        for label, res in runs.items():
            ax.plot(1e3 * res[f"frame.drift[{i}]"], 1e-3 * res[f"frame.shear[{i}]"], lw=0.6,
                    label=label)
        ax.set_xlabel(f"drift {i} (mm)")
        ax.set_ylabel(f"story shear {i} (kN)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("NonlinearFrame, El Centro 100 %: story shear-drift loops")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def study(out: Path, scales: tuple[float, ...] = SCALES, stop: float | None = None,
          yield_drifts: tuple[float, ...] = YIELD_SWEEP,
          sets: list[str] | None = None) -> dict[str, Any]:
    """Run the study into ``out`` (beyond_yield.json, beyond_yield.md, loops.png)."""
    out.mkdir(parents=True, exist_ok=True)
    stop = RECORD_END + TAIL if stop is None else float(stop)
    rows: list[dict[str, Any]] = []
    loops: dict[str, Any] = {}
    grid = list(itertools.product(scales, CASES, (False, True)))
    for scale, case, nonlinear in grid:
        res = run_case(case, scale, nonlinear, stop, sets)
        rows.append({"case": case, "scale": scale, "model": "nonlinear" if nonlinear else
                     "linear", **metrics(res)})
        _stopped(out, {"stop": stop, "runs": rows}, len(rows), len(grid) + len(yield_drifts))
        if nonlinear and scale == max(scales):
            loops[case] = res
    for r in rows:  # peak-drift reductions against the same model's uncontrolled run
        base = next(b for b in rows if b["case"] == "uncontrolled" and b["scale"] == r["scale"]
                    and b["model"] == r["model"])
        for i in (1, 2, 3):
            b = base[f"peak_drift_{i}"]
            r[f"reduction_{i}_pct"] = 100 * (1 - r[f"peak_drift_{i}"] / b) if b > 0 else None
    sweep: list[dict[str, Any]] = []
    for dy in yield_drifts:
        res = run_case("uncontrolled", 1.0, True, stop,
                       [*(sets or []), *[f"frame.yield_drift[{i}]={dy!r}" for i in (1, 2, 3)]])
        sweep.append({"yield_drift": dy, **metrics(res, dy)})
        _stopped(out, {"stop": stop, "runs": rows, "yield_sweep": sweep},
                 len(rows) + len(sweep), len(grid) + len(yield_drifts))
    stability = tangent_stability()
    result = {"stop": stop, "runs": rows, "yield_sweep": sweep, "tangent_stability": stability}
    write_json(out / "beyond_yield.json", result)
    write_text(out / "beyond_yield.md", markdown(result) + "\n")
    if loops:
        plot_loops(loops, out / "loops.png")
    return result


def _stopped(out: Path, done: dict[str, Any], n: int, total: int) -> None:
    """After a run: when a signal asked to stop, write what is done (beyond_yield.json,
    ``interrupted``; the last run is the interrupted one) and raise Interrupted."""
    signum = interrupt.requested()
    if not signum:
        return
    with interrupt.shielded():
        write_json(out / "beyond_yield.json",
                   {**done, "interrupted": interrupt.signal_name(signum)})
    raise Interrupted(signum, f"interrupted by {interrupt.signal_name(signum)}: {n} of {total} "
                              f"runs done (the last one cut short), in "
                              f"{out / 'beyond_yield.json'}; the tables and the figure not "
                              "written")


def _three(r: dict[str, Any], key: str, factor: float = 1.0, fmt: str = ".2f") -> str:
    """Stories 1 / 2 / 3 of ``key``."""
    return " / ".join(format(factor * r[f"{key}_{i}"], fmt) for i in (1, 2, 3))


def markdown(result: dict[str, Any]) -> str:
    """The study's tables."""
    mm = 1e3
    lines = [f"Runs to {result['stop']:g} s; residual drift: mean over the last "
             f"{RESIDUAL_WINDOW:g} s.", "",
             "| case | El Centro | model | status | peak drift (mm) | residual drift (mm) | "
             "ductility | reduction (%) | hysteretic energy (J) | peak force (kN) | "
             "peak stroke (mm) |", "|" + "---|" * 11]
    for r in result["runs"]:
        red = "-" if r["case"] == "uncontrolled" else " / ".join(
            "-" if r[f"reduction_{i}_pct"] is None else f"{r[f'reduction_{i}_pct']:.0f}"
            for i in (1, 2, 3))
        lines.append(f"| {r['case']} | {100 * r['scale']:.0f} % | {r['model']} | {r['status']} | "
                     f"{_three(r, 'peak_drift', mm)} | {_three(r, 'residual_drift', mm, '.3f')} | "
                     f"{_three(r, 'ductility')} | {red} | {r['hysteretic_energy']:.1f} | "
                     f"{r['peak_force'] / 1e3:.2f} | {mm * r['peak_stroke']:.2f} |")
    lines += ["", "Yield-drift sweep (uncontrolled, El Centro 100 %, every story):", "",
              "| yield drift (mm) | peak drift (mm) | residual drift (mm) | ductility | "
              "hysteretic energy (J) |", "|---|---|---|---|---|"]
    for r in result["yield_sweep"]:
        lines.append(f"| {1e3 * r['yield_drift']:.0f} | "
                     + " / ".join(f"{mm * r[f'peak_drift_{i}']:.2f}" for i in (1, 2, 3)) + " | "
                     + " / ".join(f"{mm * r[f'residual_drift_{i}']:.3f}" for i in (1, 2, 3))
                     + " | " + " / ".join(f"{r[f'ductility_{i}']:.2f}" for i in (1, 2, 3))
                     + f" | {r['hysteretic_energy']:.1f} |")
    lines += ["", f"Closed-loop stability at the post-yield tangent (b = {POST_YIELD_RATIO}; "
              "yielded: stories 1-2-3, 1 = on the post-yield branch):", "",
              "| case | yielded | verdict | spectral radius | least-decaying pole | rate (1/s) | "
              "frequency (Hz) |", "|---|---|---|---|---|---|---|"]
    for r in result["tangent_stability"]:
        f = r["frequency_hz"]
        lines.append(f"| {r['case']} | {r['yielded']} | {'stable' if r['stable'] else 'UNSTABLE'} "
                     f"| {r['spectral_radius']:.6f} | {r['least_decaying']} | {r['rate_per_s']:+.3f} | "
                     f"{'-' if f is None else format(f, '.3f')} |")
    return "\n".join(lines)
