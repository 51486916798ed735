"""``mdof robust`` figures: 10,000 samples of lqr-3modes-35ms with K varied (verdicts and
modes, no margins, no worst case) on 2 Dask workers (issue target: <= 60 s), and the
predicted-against-simulated check of lqr-3modes-35ms-uncompensated with the delay varied over
0-40 ms on the grid (50 free-vibration runs).

Measured once (2026-12-18, a shared 2-core machine at load average 19-21, i.e. about ten
runnable processes per core):

* speed: 10,000 samples in 241.6 s wall on 2 workers (cluster start 16 s of it); the CPU
  time summed over the workers is 4.59 ms a sample (2.3-2.9 ms in a single process), so on
  two idle cores the run is about 10,000 x 4.59 ms / 2 = 23 s plus the cluster start: within
  the 60 s target by this estimate, not by a wall-clock measurement on an idle machine.
  P(unstable) = 0.0340 [0.0305, 0.0377], 362 redraws (non-positive-definite K).
* simulate: 50 free-vibration runs (3 s), 49 with a predicted rate beyond +-0.5 1/s: all 49
  agree with the predicted verdict, no disagreement in all 50; the envelope rate of the
  simulation is within 0.167 1/s of the predicted slowest rate.

Run: ``python benchmarks/bench_robust.py [speed|simulate|all]``. Prints the figures; the
machine's load average is printed with them (timings are noisy on a shared machine).
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

from orchestrator.analysis import robust_run, robust_sim


def _load() -> str:
    return "load average " + " ".join(f"{v:.1f}" for v in os.getloadavg())


def speed(samples: int = 10_000, workers: int = 2) -> None:
    cfg = robust_run.Config("lqr-3modes-35ms", ["frame.K=normal:0.05"], samples=samples,
                            seed=0, margins=0, starts=0, workers=workers)
    t0 = time.perf_counter()
    out = robust_run.run(cfg, note=lambda m: print(m, file=sys.stderr))
    wall = time.perf_counter() - t0
    r = out["result"]
    e = r["summary"][0]
    print(f"speed: {samples} samples of lqr-3modes-35ms, frame.K=normal:0.05, {workers} "
          f"workers: {wall:.1f} s total ({r['wall_time_s']['evaluation']:.1f} s evaluating, "
          f"cluster start included; CPU {1e3 * r['wall_time_s']['evaluation_cpu'] / samples:.2f} "
          f"ms a sample, summed over the workers), P(unstable) = {e['p_unstable']['p']:.4f} "
          f"{e['p_unstable']['ci95']}, {e['redrawn']} redrawn; {_load()}")


def simulate(samples: int = 50, workers: int | None = 2) -> None:
    sets = ["ground.scale=0", "frame.x0[1]=0.001", "experiment.stop=3"]
    cfg = robust_run.Config("lqr-3modes-35ms-uncompensated",
                            ["delay.tendon.stroke_cmd=grid:0.000:0.040"], sets=sets,
                            samples=samples, seed=0, margins=0, starts=0, workers=0)
    t0 = time.perf_counter()
    out = robust_run.run(cfg, note=lambda m: print(m, file=sys.stderr))
    sim = robust_sim.simulate(out, samples, {}, workers, None, lambda m: print(m, file=sys.stderr))
    checked = [s for s in sim["samples"] if abs(s["predicted_rate_per_s"]) > 0.5]
    agree = sum(1 for s in checked if s["predicted_stable"] != s["simulated_grows"])
    rates = np.array([(s["predicted_rate_per_s"], s["simulated_rate_per_s"]) for s in checked
                      if s["simulated_rate_per_s"] is not None])
    dev = np.abs(rates[:, 1] - rates[:, 0]).max() if len(rates) else float("nan")
    print(f"simulate: {sim['runs']} free-vibration runs, {len(checked)} with |rate| > 0.5 1/s: "
          f"{agree} agree with the predicted verdict, {len(sim['disagreements'])} disagreements "
          f"in all; largest |simulated - predicted rate| {dev:.3f} 1/s; "
          f"{time.perf_counter() - t0:.1f} s; {_load()}")


if __name__ == "__main__":
    what = sys.argv[1] if len(sys.argv) > 1 else "all"
    if what in ("speed", "all"):
        speed()
    if what in ("simulate", "all"):
        simulate()
