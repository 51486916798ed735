"""The six-FMU loop of bench_master.py paced in real time, through ``mdof run``: lateness.

    python benchmarks/bench_realtime.py [--seconds 30] [--factor 1.0] [--engine c]
                                        [--builds native,pythonfmu] [--beside-tests]
                                        [--priority]
    python benchmarks/bench_realtime.py --matrix [--factors 1,2,5] [--durations 2,30]

``--matrix``: native FMUs, --realtime-priority against none, at each factor and duration, in
one go on one machine (the runs alternate), one line each: lateness p50 / p99 / max, missed
deadlines, the stepping thread's minor page faults, preemptions and busy share (its CPU time
over the wall time of the paced loop) in the paced part.

Runs bench_master.SCENARIO (``uncontrolled`` plus a delayed feedback loop through Sensors,
VelocityFeedback, Butterworth and ActiveTendon) at h = 1 ms with ``mdof run --realtime FACTOR
--out DIR`` (so results.csv is written as the run goes), for SECONDS simulated seconds, with
native FMUs and with pythonfmu FMUs, and prints the lateness statistics of each run's
summary.json (mean, p99, max, missed deadlines, achieved factor) with the load average.
Targets (native FMUs, factor 1.0, 30 s, quiet machine): max lateness <= 2 ms, p99 <= 100 us,
missed deadlines <= 0.1 %. ``--beside-tests`` runs part of the test suite at the same time
(figures without targets).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_master import SCENARIO  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _toml(d: dict) -> str:
    """SCENARIO as TOML (its few shapes only)."""
    q = json.dumps
    lines = [f"name = {q(d['name'])}", f"extends = {q(d['extends'])}"]
    for name, comp in d["components"].items():
        lines += [f"[components.{name}]", f"fmu = {q(comp['fmu'])}"]
        if comp.get("parameters"):
            lines.append(f"[components.{name}.parameters]")
            lines += [f"{q(k)} = {v!r}" for k, v in comp["parameters"].items()]
    for c in d["connections"]:
        lines += ["[[connections]]", f"from = {q(c['from'])}", f"to = {q(c['to'])}"]
        if "delay" in c:
            lines.append(f"delay = {c['delay']!r}")
    return "\n".join(lines) + "\n"


def paced(toml: Path, out: Path, seconds: float, factor: float, native: bool, engine: str,
          priority: bool) -> dict:
    cmd = [sys.executable, "-m", "orchestrator", "run", str(toml), "--set",
           f"experiment.stop={seconds}", "--set", "experiment.step=0.001", "--realtime",
           str(factor), "--engine", engine, "--out", str(out), "--no-progress"]
    cmd += ["--native"] if native else []
    cmd += ["--realtime-priority"] if priority else []
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)}: exit {r.returncode}\n{r.stderr}")
    s = json.loads((out / "summary.json").read_text())
    rows = sum(1 for _ in open(out / "results.csv")) - 1
    return {**s["realtime"], "status": s["status"], "steps": s["steps"], "rows": rows,
            "engine": s["engine"], "stderr": r.stderr.strip()}


def matrix(toml: Path, tmp: Path, factors: list[float], durations: list[float],
           engine: str) -> None:
    """Flag against no flag at every factor and duration (native FMUs), alternating."""
    print(f"{'run':>5} {'factor':>6} {'flag':>5} {'p50 ms':>8} {'p99 ms':>8} {'max ms':>8} "
          f"{'missed':>11} {'minflt':>6} {'preempt':>7} {'busy':>5} {'load':>5}")
    for seconds in durations:
        for factor in factors:
            for prio in (False, True):
                rt = paced(toml, tmp / f"m{seconds}-{factor}-{prio}", seconds, factor, True,
                           engine, prio)
                print(f"{seconds:4g}s {factor:6g} {'yes' if prio else 'no':>5} "
                      f"{rt['lateness_p50_ms']:8.3f} {rt['lateness_p99_ms']:8.3f} "
                      f"{rt['lateness_max_ms']:8.3f} "
                      f"{rt['missed_deadlines']:5d}/{rt['points']:<5d} "
                      f"{rt['minor_faults']:6d} {rt['preemptions']:7d} {rt['busy_share']:5.2f} "
                      f"{os.getloadavg()[0]:5.2f}", flush=True)


def steal() -> float:
    """CPU time stolen from this machine by its hypervisor so far (s, every CPU)."""
    with open("/proc/stat") as f:
        fields = f.readline().split()
    return int(fields[8]) / os.sysconf("SC_CLK_TCK") if len(fields) > 8 else 0.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=30.0, help="simulated seconds")
    ap.add_argument("--factor", type=float, default=1.0, help="simulated s per wall s")
    ap.add_argument("--engine", default="c", choices=("c", "python"))
    ap.add_argument("--builds", default="native,pythonfmu")
    ap.add_argument("--beside-tests", action="store_true",
                    help="run tests/test_master.py and tests/test_sweep.py at the same time")
    ap.add_argument("--priority", action="store_true", help="mdof run --realtime-priority")
    ap.add_argument("--matrix", action="store_true",
                    help="native, flag against no flag at --factors x --durations")
    ap.add_argument("--factors", default="1,2,5")
    ap.add_argument("--durations", default="2,30", help="simulated seconds")
    a = ap.parse_args()
    tests = None
    with tempfile.TemporaryDirectory(prefix="mdof_rt_") as tmp:
        toml = Path(tmp) / "bench.toml"
        toml.write_text(_toml(SCENARIO))
        for native in (True, False):  # warm: build, export, compile
            paced(toml, Path(tmp) / f"warm{native}", 0.05, 1.0, native, a.engine, False)
        if a.matrix:
            matrix(toml, Path(tmp), [float(f) for f in a.factors.split(",")],
                   [float(d) for d in a.durations.split(",")], a.engine)
            return
        if a.beside_tests:
            tests = subprocess.Popen([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                                      "tests/test_master.py", "tests/test_sweep.py"], cwd=ROOT,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        for build in a.builds.split(","):
            load0, steal0 = os.getloadavg(), steal()
            rt = paced(toml, Path(tmp) / build, a.seconds, a.factor, build == "native",
                       a.engine, a.priority)
            load1, stolen = os.getloadavg(), steal() - steal0
            miss = 100.0 * rt["missed_deadlines"] / max(rt["points"], 1)
            print(json.dumps({"build": build, **rt, "load_before": load0, "load_after": load1,
                              "stolen_s": stolen,
                              "cpus": os.cpu_count(), "beside_tests": a.beside_tests}))
            target = ""
            if build == "native" and a.factor == 1.0 and not a.beside_tests:
                ok = (rt["lateness_max_ms"] <= 2.0 and rt["lateness_p99_ms"] <= 0.1
                      and miss <= 0.1)
                target = (f"; targets max <= 2 ms, p99 <= 0.1 ms, missed <= 0.1 %: "
                          f"{'met' if ok else 'MISSED'}")
            print(f"{build:9s} ({rt['engine']} engine): lateness mean "
                  f"{rt['lateness_mean_ms']:.4f} ms, p99 {rt['lateness_p99_ms']:.4f} ms, max "
                  f"{rt['lateness_max_ms']:.3f} ms; {rt['missed_deadlines']} of {rt['points']} "
                  f"missed ({miss:.3f} %); achieved factor {rt['achieved_factor']:.4f}; "
                  f"{rt['rows']} rows written; waited {rt.get('writer_waits', 0)} times for "
                  f"the writer; load average {load1[0]:.2f} ({os.cpu_count()} CPUs), "
                  f"{stolen:.2f} s stolen by the hypervisor{target}")
    if tests is not None:
        tests.kill()
        tests.wait()


if __name__ == "__main__":
    main()
