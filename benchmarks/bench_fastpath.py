"""The fast path (issue 20): design points as data on native FMUs, figures for each target.

Parts (``--parts``, comma-separated; each prints its figures and the load average, since other
processes on the machine distort them):

* ``point``: preparation of one design point on the native FMUs (``sweep.engine.prepare``: the
  scenario, ``as_native``'s design step and description files, the files' hashes), mean over
  ``--points`` distinct points of ioc-closed-35ms (Q/R x ground scale), against the same on the
  pythonfmu FMUs; then a sweep of those points with 10-step runs in this process: wall time
  per point beyond its stepping (preparation plus scheduling; target <= 20 ms);
* ``build``: the first ``mdof build --native`` from an empty compile cache (``MDOF_CACHE_DIR``
  in a temporary folder; target <= 20 s), and the compiler calls it made;
* ``study``: ``mdof study ioc`` on its default grid (36 points, full record; target <= 10 s);
* ``calibrate``: the shipped fit (target <= 10 s);
* ``sweep``: a ``--sweep-points`` sweep (default 1000) on ioc-closed-35ms over
  controller.Q_over_R x ground.scale, 5 s runs, 2 workers (target <= 60 s);
* ``report``: ``mdof run`` (target <= 30 s), with the report's own phase times.

    python benchmarks/bench_fastpath.py --parts point,build
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _load() -> str:
    return f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"


def _points(n: int) -> list[list[str]]:
    qr = np.geomspace(5e3, 5e6, max(2, int(np.sqrt(n))))
    scale = np.linspace(0.1, 0.4, max(2, -(-n // len(qr))))
    return [[f"controller.Q_over_R={float(q)!r}", f"ground.scale={float(s)!r}"]
            for q in qr for s in scale][:n]


def part_point(n: int) -> None:
    from orchestrator.sweep import engine as sw

    pts = _points(n)
    sw.prepare("ioc-closed-35ms", ["experiment.stop=5.0"], fmus="native")  # step FMUs built
    for fmus in ("native", "pythonfmu"):
        t0, c0 = time.perf_counter(), time.process_time()
        for p in pts:
            sw.prepare("ioc-closed-35ms", ["experiment.stop=5.0", *p], fmus=fmus)
        dt = (time.perf_counter() - t0) / len(pts)
        dc = (time.process_time() - c0) / len(pts)
        print(f"prepare one point ({fmus}): {1e3 * dt:.1f} ms wall, {1e3 * dc:.1f} ms CPU (mean "
              f"of {len(pts)})")
    sweep = sw.Sweep("bench-points", "", [sw.Point(i, "g", "ioc-closed-35ms", {},
                                                   ("experiment.stop=0.01", *p))
                                          for i, p in enumerate(_points(n + 7)[7:])], [], None)
    with tempfile.TemporaryDirectory() as tmp:
        t0, c0 = time.perf_counter(), time.process_time()
        res = sw.run(sweep, out=Path(tmp) / "s", workers=0, progress=False, fmus="native")
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    run = float(res.table["run_time_s"].sum())
    n = len(sweep.points)
    print(f"sweep of {n} new points of 10 steps in this process: {wall:.2f} s wall, {cpu:.2f} s "
          f"CPU, stepping {run:.2f} s: {1e3 * (wall - run) / n:.1f} ms wall, "
          f"{1e3 * (cpu - run) / n:.1f} ms CPU a point beyond its stepping (target 20 ms); "
          f"{_load()}")


def part_build() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "cc.log"
        env = {**os.environ, "MDOF_CACHE_DIR": str(Path(tmp) / "cache"),
               "MDOF_COMPILE_LOG": str(log)}
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "orchestrator", "build", "--native", "--dest",
                        str(Path(tmp) / "native")], check=True, env=env)
        wall = time.perf_counter() - t0
        calls = len(log.read_text().splitlines()) if log.is_file() else 0
    print(f"first mdof build --native (empty compile cache): {wall:.1f} s, {calls} compiler "
          f"calls (target 20 s); {_load()}")


def _cli(args: list[str], label: str, target: float | None, env: dict | None = None) -> float:
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "orchestrator", *args], capture_output=True,
                       text=True, env=env)
    wall = time.perf_counter() - t0
    tail = (p.stdout.strip().splitlines() or [""])[-1]
    aim = "no target" if target is None else f"target {target:g} s"
    print(f"{label}: {wall:.1f} s ({aim}), exit {p.returncode}; {_load()}\n"
          f"  {tail}")
    if p.returncode:
        print(p.stderr[-1500:])
    return wall


def _empty_cache(tmp: Path) -> tuple[dict, Path]:
    """An environment with an empty compile cache and no native FMU (the pythonfmu FMUs
    copied), and the compile log it writes."""
    from orchestrator.paths import fmu_dir

    fmus = tmp / "fmus"
    fmus.mkdir(parents=True)
    for f in fmu_dir().glob("*.fmu"):
        shutil.copy2(f, fmus / f.name)
    log = tmp / "cc.log"
    return {**os.environ, "MDOF_CACHE_DIR": str(tmp / "cache"), "MDOF_FMU_DIR": str(fmus),
            "MDOF_COMPILE_LOG": str(log)}, log


def part_study(out: Path) -> None:
    _cli(["study", "ioc", "--out", str(out / "study")], "mdof study ioc (36 points)", 10)


def part_calibrate(out: Path) -> None:
    _cli(["calibrate", "uncontrolled", "--targets", "table-5-iii-uncontrolled", "--set",
          "frame.damping=modal", "--fit", "frame.modal_damping[1]=0.002:0.2", "--fit",
          "frame.modal_damping[2],frame.modal_damping[3]=0.001:0.3", "--no-progress",
          "--out", str(out / "cal")], "mdof calibrate (the shipped fit)", 10)
    cal = json.loads((out / "cal" / "calibration.json").read_text())
    print(f"  {cal.get('runs')} runs on the {cal.get('fmus')} FMUs")


def part_sweep(out: Path, n: int) -> None:
    """From an empty compile cache: the n-point sweep, then a 10-point one from another, with
    the compiler calls each made."""
    calls = {}
    for m in (n, 10):
        q = np.geomspace(5e3, 5e6, min(40, m))
        s = np.linspace(0.05, 0.5, max(1, m // len(q)))
        toml = out / f"bench-{m}.toml"
        toml.write_text(f'name = "bench-{m}"\nscenario = "ioc-closed-35ms"\n'
                        'set = ["experiment.stop=5.0"]\nreference = false\n[axes]\n'
                        f'"controller.Q_over_R" = {json.dumps([float(v) for v in q])}\n'
                        f'"ground.scale" = {json.dumps([float(v) for v in s])}\n')
        env, log = _empty_cache(out / f"empty-{m}")
        _cli(["sweep", str(toml), "--workers", "2", "--no-progress", "--out",
              str(out / f"sweep-{m}")], f"mdof sweep, {len(q) * len(s)} points of 5 s, 2 "
             "workers, from an empty compile cache", 60 if m == n else None, env)
        calls[m] = len(log.read_text().splitlines()) if log.is_file() else 0
    print(f"  compiler calls from an empty cache: {calls[n]} for {n} points, {calls[10]} for "
          "10 points")


def part_report(out: Path) -> None:
    _cli(["run", "--out", str(out / "report"), "--no-progress"], "mdof run (the report)", 30)
    j = json.loads((out / "report" / "report.json").read_text())
    print(f"  build {j['fmus']}, self-check {j['pythonfmu_native_max_rel_diff']}, phases "
          f"{j['phases_s']}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--parts", default="point,build", help="point, build, study, calibrate, "
                    "sweep, report (comma-separated)")
    ap.add_argument("--points", type=int, default=40)
    ap.add_argument("--sweep-points", type=int, default=1000)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="mdof_bench_") as tmp:
        out = Path(tmp)
        for part in a.parts.split(","):
            if part == "point":
                part_point(a.points)
            elif part == "build":
                part_build()
            elif part == "study":
                part_study(out)
            elif part == "calibrate":
                part_calibrate(out)
            elif part == "sweep":
                part_sweep(out, a.sweep_points)
            elif part == "report":
                part_report(out)
            else:
                raise SystemExit(f"unknown part {part!r}")


if __name__ == "__main__":
    main()
