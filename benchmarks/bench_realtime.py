"""The six-FMU loop of bench_master.py paced in real time: lateness per step.

    python benchmarks/bench_realtime.py [--seconds 30] [--factor 1.0]

Runs bench_master.SCENARIO (``uncontrolled`` plus a delayed feedback loop through Sensors,
VelocityFeedback, Butterworth and ActiveTendon) at h = 1 ms, paced at FACTOR simulated seconds
per wall second for SECONDS simulated seconds (``mdof run --realtime``), and prints the
lateness statistics of the run's summary (mean, p99, max, missed deadlines, achieved factor)
with the machine's load average. Target: p99 < 1 ms at factor 1.0 on a quiet machine.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_master import SCENARIO  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=30.0, help="simulated seconds")
    ap.add_argument("--factor", type=float, default=1.0, help="simulated s per wall s")
    a = ap.parse_args()
    import orchestrator

    orchestrator.run(SCENARIO, ["experiment.stop=0.5"])  # warm: build, extract, import
    load0 = os.getloadavg()
    r = orchestrator.run(SCENARIO, [f"experiment.stop={a.seconds}", "experiment.step=0.001"],
                         realtime=a.factor)
    load1 = os.getloadavg()
    rt = r.realtime
    print(json.dumps({**rt, "status": r.status, "steps": r.steps,
                      "load_before": load0, "load_after": load1,
                      "cpus": os.cpu_count()}, indent=2))
    print(f"lateness per step: mean {rt['lateness_mean_ms']:.3f} ms, p99 "
          f"{rt['lateness_p99_ms']:.3f} ms, max {rt['lateness_max_ms']:.3f} ms; "
          f"{rt['missed_deadlines']} of {rt['points']} steps missed their deadline; achieved "
          f"factor {rt['achieved_factor']:.4f}; load average {load1[0]:.2f} "
          f"({os.cpu_count()} CPUs)")


if __name__ == "__main__":
    main()
