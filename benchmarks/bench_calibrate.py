"""The shipped calibration (``calibrated-frame``) on 1 and on 2 workers: runs and wall time.

The calibration of ``orchestrator/parameter_sets/calibrated-frame.toml``: the uncontrolled
scenario (El Centro 25 %, 31.18 s at 1 ms) against Table 5-III's uncontrolled peaks, fitting
the frame's mode-1 damping and one damping ratio shared by modes 2 and 3. On 1 worker every run
goes in this process (FMU instances reused); on 2 the runs of each finite-difference Jacobian
go to a Dask LocalCluster in one batch (its start-up is inside the figure). The optimizer's own
trial points are one run each, so they do not run in parallel. The machine's load average is
printed: other processes distort the figures.

    python benchmarks/bench_calibrate.py [--workers 1,2]
"""

from __future__ import annotations

import argparse
import os
import time

from orchestrator.study.calibration import TARGETS, calibrate
from orchestrator.sweep.batch import Batch

SETS = ["frame.damping=modal"]
FITS = ["frame.modal_damping[1]=0.002:0.2",
        "frame.modal_damping[2],frame.modal_damping[3]=0.001:0.3"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", default="1,2", help="comma-separated worker counts")
    a = ap.parse_args()
    rows = []
    for w in [int(v) for v in a.workers.split(",")]:
        load0 = os.getloadavg()[0]
        t0 = time.perf_counter()
        c = calibrate("uncontrolled", TARGETS / "table-5-iii-uncontrolled.csv", FITS, SETS,
                      workers=w, progress=False)
        wall = time.perf_counter() - t0
        d = c.data
        rows.append((w, d["runs"], d["optimizer"]["evaluations"], d["optimizer"]["jacobians"],
                     wall, wall / d["runs"], load0, os.getloadavg()[0], d["fitted"]))
    print("workers  runs  evaluations  jacobians  wall (s)  s/run  load before/after  fitted")
    for w, runs, ev, jac, wall, per, l0, l1, fitted in rows:
        fv = ", ".join(f"{k.split('.')[-1]}={v:.5g}" for k, v in fitted.items())
        print(f"{w:>7}  {runs:>4}  {ev:>11}  {jac:>9}  {wall:8.1f}  {per:5.2f}  "
              f"{l0:5.1f} / {l1:5.1f}      {fv}")
    if len(rows) == 2:
        print(f"speedup {rows[0][4] / rows[1][4]:.2f}x (1 -> {rows[1][0]} workers)")
    if any(r[0] > 1 for r in rows):
        t0 = time.perf_counter()
        with Batch(max(r[0] for r in rows)) as b:
            t1 = time.perf_counter()
            b.run([("uncontrolled", ["experiment.stop=0.01"])] * b.workers)
            t2 = time.perf_counter()
        print(f"of which cluster start {t1 - t0:.1f} s, first batch (worker imports, FMU "
              f"instances) {t2 - t1:.1f} s, stop {time.perf_counter() - t2:.1f} s")


if __name__ == "__main__":
    main()
