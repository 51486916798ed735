"""Sweep engine: a 40-point grid on 2 workers against 1 worker, and the per-point cluster overhead.

One run measures, on the same 40 points (ioc-closed-35ms, 8 Q/R x 5 ground scales, STOP s of
El Centro each, no reference runs):

1. a plain in-process loop of ``orchestrator.cosim.master.run`` (fresh FMU instances per point);
2. the sweep engine in this process (``workers=0``: FMU instances reused through fmi2Reset);
3. a LocalCluster with 1 worker process and 4. with 2, started and with the worker processes'
   imports done before the clock starts (both one-time costs of a sweep are printed apart).

Speedup = time(1 worker) / time(2 workers) (target >= 1.8 on 2 cores). Per-point cluster
overhead = (time(1 worker) - time(in-process loop)) / 40. The machine load average is printed
next to the figures: other processes on the machine distort them.

    python benchmarks/bench_sweep.py [--stop 4.0] [--repeat 1]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

SWEEP = """
name = "bench-40"
scenario = "ioc-closed-35ms"
set = ["experiment.stop={stop}"]
reference = false
[axes]
"controller.Q_over_R" = {{ start = 1.5e8, stop = 1.5e9, num = 8, log = true }}
"ground.scale" = [0.15, 0.2, 0.25, 0.3, 0.35]
"""


def _warm() -> None:
    import orchestrator.sweep.worker  # noqa: F401  (numpy, scipy, fmpy, the cores)


def _cluster(n: int):
    """A LocalCluster of n workers, its start-up time and the workers' import time."""
    import logging

    from dask.distributed import Client, LocalCluster

    t0 = time.perf_counter()
    c = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                     silence_logs=logging.ERROR)
    t1 = time.perf_counter()
    with Client(c) as client:
        client.run(_warm)
    return c, t1 - t0, time.perf_counter() - t1


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stop", type=float, default=4.0, help="simulated seconds per point")
    ap.add_argument("--repeat", type=int, default=1, help="repeat the cluster measurements")
    a = ap.parse_args()

    from orchestrator.cosim import master
    from orchestrator.sweep import engine as sw

    tmp = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    f = tmp / "bench-40.toml"
    f.write_text(SWEEP.format(stop=a.stop))
    s = sw.load(f)
    assert len(s.points) == 40
    master.run(s.points[0].scenario, list(s.points[0].overrides))  # warm: build, extract
    load0 = os.getloadavg()

    t0 = time.perf_counter()
    for p in s.points:
        master.run(p.scenario, list(p.overrides))
    t_loop = time.perf_counter() - t0

    t0 = time.perf_counter()
    r0 = sw.run(s, out=tmp / "w0", workers=0, progress=False)
    t_engine = time.perf_counter() - t0
    assert r0.counts == {"ok": 40}, r0.counts

    times: dict[int, list[float]] = {1: [], 2: []}
    busy: dict[int, tuple[float, float]] = {}  # (sum of task wall time, sum of task CPU time)
    startup: dict[int, tuple[float, float]] = {}
    for rep in range(a.repeat):
        for n in (1, 2):
            cluster, *startup[n] = _cluster(n)
            try:
                t0 = time.perf_counter()
                r = sw.run(s, out=tmp / f"w{n}-{rep}", scheduler=cluster.scheduler_address,
                           progress=False)
                times[n].append(time.perf_counter() - t0)
                if times[n][-1] == min(times[n]):
                    busy[n] = (float(r.table["wall_time_s"].sum()), float(r.table["cpu_time_s"].sum()))
                assert r.counts == {"ok": 40}, r.counts
                assert r.table["peak:frame.x[3]"].tolist() == r0.table["peak:frame.x[3]"].tolist()
            finally:
                cluster.close()
    load1 = os.getloadavg()
    t1, t2 = min(times[1]), min(times[2])
    run_s = float(r0.table["run_time_s"].sum())
    print(f"40 points of ioc-closed-35ms, {a.stop:g} s simulated each "
          f"({int(a.stop / 0.001)} steps, 6 FMUs); {os.cpu_count()} cores; "
          f"load average {load0[0]:.2f} before, {load1[0]:.2f} after")
    print(f"  plain in-process loop (master.run)     {t_loop:7.2f} s   {t_loop / 40 * 1e3:7.1f} ms/point")
    print(f"  sweep engine in process (reuse)        {t_engine:7.2f} s   {t_engine / 40 * 1e3:7.1f} ms/point"
          f"   (stepping alone {run_s:.2f} s)")
    for n, tn in ((1, t1), (2, t2)):
        print(f"  LocalCluster, {n} worker{'s' if n > 1 else ' '}                {tn:7.2f} s   "
              f"{tn / 40 * 1e3:7.1f} ms/point   (not counted: cluster start-up "
              f"{startup[n][0]:.2f} s, worker imports {startup[n][1]:.2f} s)")
    print(f"  speedup 2 workers / 1 worker           {t1 / t2:7.2f} x   (target >= 1.8)")
    print(f"  cluster overhead per point vs loop     {(t1 - t_loop) / 40 * 1e3:7.1f} ms"
          f"   (vs the in-process engine {(t1 - t_engine) / 40 * 1e3:.1f} ms)")
    for n in (1, 2):
        wall, cpu = busy[n]
        print(f"  {n} worker(s): busy workers on average {wall / min(times[n]):.2f}; CPU share of "
              f"the tasks {cpu / wall:.2f} (1.00 = a core each; less: other processes took it)")
    if a.repeat > 1:
        print(f"  (best of {a.repeat}: 1 worker {', '.join(f'{x:.2f}' for x in times[1])} s; "
              f"2 workers {', '.join(f'{x:.2f}' for x in times[2])} s)")


if __name__ == "__main__":
    main()
