"""NonlinearFrame at full length (docs/nonlinear.md): the checks too long for the test suite.

1. Substeps: ``uncontrolled-nonlinear-100`` (El Centro 100 %, 10 s tail) with 1, 2, 5, 10
   (default), 20 and 40 Newmark steps per 1 ms communication step; per setting the largest
   history error of x, drift and a over its peak against 40 (4x the default), the residual
   drift difference over the peak drift, the hysteretic energy, and the wall time.
2. Below yield, the whole 25 % record: NonlinearFrame against Frame, uncontrolled and
   ``lqr-3modes-35ms``: the largest error over each output's peak; the hysteretic energy.
3. The three 100 % scenarios: status, residual drift against the linear Frame's, the energy
   balance from the outputs (largest imbalance over the largest input energy).

    python benchmarks/bench_nonlinear.py [--quick]

``--quick``: 8 s runs instead of the whole record (a smoke test of this script).
"""

from __future__ import annotations

import sys
import time

import numpy as np

import orchestrator
from orchestrator.study.beyond_yield import RESIDUAL_WINDOW, energy_balance

FULL = 41.18


def _residual(res, i: int) -> float:
    d = res[f"frame.drift[{i}]"]
    return float(np.mean(d[res.time >= res.time[-1] - RESIDUAL_WINDOW]))


def substeps(stop: float) -> None:
    print(f"\n1. substeps per 1 ms step, uncontrolled-nonlinear-100 to {stop:g} s "
          "(errors over the peak, against 40 substeps)")
    runs = {}
    for n in (40, 1, 2, 5, 10, 20):
        t0 = time.perf_counter()
        runs[n] = orchestrator.run("uncontrolled-nonlinear-100",
                                   [f"experiment.stop={stop}", f"frame.substeps={n}"])
        runs[n].wall = time.perf_counter() - t0
    ref = runs[40]
    cols = [f"frame.{o}[{i}]" for o in ("x", "drift", "a") for i in (1, 2, 3)]
    print("substeps | max history error / peak (x, drift, a) | residual drift error / peak "
          "drift | hysteretic energy (J) | wall (s)")
    for n, r in sorted(runs.items()):
        err = max(np.abs(r[c] - ref[c]).max() / np.abs(ref[c]).max() for c in cols)
        res_err = max(abs(_residual(r, i) - _residual(ref, i))
                      / np.abs(ref[f"frame.drift[{i}]"]).max() for i in (1, 2, 3))
        res_rel = max(abs(_residual(r, i) / _residual(ref, i) - 1) for i in (1, 2, 3))
        print(f"{n:8d} | {100 * err:10.4f} % | {100 * res_err:8.4f} % (of the residual itself: "
              f"{100 * res_rel:.3f} %) | {r['frame.hysteretic_energy'][-1]:10.2f} | "
              f"{r.wall:6.1f}")


def below_yield(stop: float) -> None:
    print(f"\n2. below yield, El Centro 25 % to {stop:g} s: NonlinearFrame against Frame")
    for name in ("uncontrolled", "lqr-3modes-35ms"):
        a = orchestrator.run(name, [f"experiment.stop={stop}"])
        b = orchestrator.run(name, [f"experiment.stop={stop}", "frame.fmu=NonlinearFrame"])
        cols = [f"frame.{o}[{i}]" for o in ("x", "v", "a", "drift", "drift_velocity")
                for i in (1, 2, 3)] + (["tendon.F"] if name != "uncontrolled" else [])
        worst = max((np.abs(b[c] - a[c]).max() / np.abs(a[c]).max(), c) for c in cols)
        print(f"{name}: largest error {100 * worst[0]:.4f} % of the peak ({worst[1]}); "
              f"hysteretic energy {np.abs(b['frame.hysteretic_energy']).max():g} J")


def at_100(stop: float) -> None:
    print(f"\n3. El Centro 100 % to {stop:g} s: residual drift (mean of the last "
          f"{RESIDUAL_WINDOW:g} s) and energy balance")
    for name in ("uncontrolled-nonlinear-100", "lqr-3modes-35ms-nonlinear-100",
                 "ioc-closed-35ms-nonlinear-100"):
        t0 = time.perf_counter()
        nl = orchestrator.run(name, [f"experiment.stop={stop}"])
        wall = time.perf_counter() - t0
        lin = orchestrator.run(name, [f"experiment.stop={stop}", "frame.fmu=Frame"])
        eb = energy_balance(nl)
        res_nl = [1e3 * _residual(nl, i) for i in (1, 2, 3)]
        res_lin = [1e3 * _residual(lin, i) for i in (1, 2, 3)]
        print(f"{name}: {nl.status} in {wall:.1f} s (linear: {lin.status}); residual drift "
              f"{' / '.join(f'{v:.3f}' for v in res_nl)} mm, linear "
              f"{' / '.join(f'{v:.4f}' for v in res_lin)} mm; hysteretic energy "
              f"{nl['frame.hysteretic_energy'][-1]:.1f} J; energy imbalance "
              f"{100 * eb['max_imbalance'] / eb['max_input']:.3f} % of the largest input "
              f"energy ({eb['max_input']:.1f} J)")


def main() -> int:
    stop = 8.0 if "--quick" in sys.argv else FULL
    substeps(stop)
    below_yield(min(stop, 31.18))
    at_100(stop)
    return 0


if __name__ == "__main__":
    sys.exit(main())
