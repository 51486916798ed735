"""How fast a signal ends a paced wait (``mdof run --realtime``), in two figures.

1. The Python pacer alone: a wait of 10 s, the interrupt flag set from a timer thread after
   0.1 s (+ i x 1.7 ms); the time from the flag to the wait's return, over N waits (ms: mean, max).
2. The command: ``mdof run uncontrolled --realtime 1e-5`` (each step waits 100 s), SIGTERM once
   it is in the wait; the time from the signal to the process's exit, which includes writing
   results.csv, summary.json, run.json and the plot (s).

    python benchmarks/bench_interrupt_latency.py [N]
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from orchestrator.cosim.realtime import Pacer


def pacer_latency(n: int) -> list[float]:
    out = []
    for _ in range(n):  # the flag at 100 ms + 0..n x 1.7 ms: every phase of the 20 ms nap
        flag: list[int] = []
        p = Pacer(10.0, 1.0, 2, flag)
        p.wait(0)
        at: list[float] = []
        threading.Timer(0.1 + 0.0017 * _, lambda a=at, f=flag: (a.append(time.perf_counter()),
                                                   f.append(15))).start()
        p.wait(1)
        out.append(time.perf_counter() - at[0])
    return out


def cli_latency() -> float:
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "out"
        p = subprocess.Popen([sys.executable, "-m", "orchestrator", "run", "uncontrolled",
                              "--realtime", "1e-5", "--out", str(out), "--no-progress"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        while not (out / ".results.csv.part").exists():
            time.sleep(0.05)
        time.sleep(1.0)
        t0 = time.perf_counter()
        p.send_signal(signal.SIGTERM)
        p.wait(timeout=120)
        took = time.perf_counter() - t0
        assert (out / "summary.json").is_file()
        return took


if __name__ == "__main__":
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 20
    lat = pacer_latency(n)
    print(f"pacer: flag -> return over {n} waits: mean {1e3 * sum(lat) / n:.2f} ms, "
          f"max {1e3 * max(lat):.2f} ms (NAP 20 ms)")
    print(f"mdof run --realtime 1e-5: SIGTERM -> exit (results written) {cli_latency():.2f} s")
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
