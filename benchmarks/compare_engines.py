"""Full-length check: every shipped scenario under every build, C engine against Python loop.

    python benchmarks/compare_engines.py [--builds pythonfmu,native,fmi3,native-fmi3]
                                         [--scenarios NAME,...]

Each run goes the way ``mdof run`` goes (rows streamed to results.csv, then summary.json), once
with ``engine="c"`` and once with ``engine="python"``; it prints per scenario and build whether
results.csv is byte-identical, whether summary.json is equal but for the timing fields, that
the C engine ran (no silent fallback), and both wall times. Exit 1 on any difference. The CI
versions (shortened) are in tests/test_engine.py.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

TIMING = ("wall_time_s", "realtime_factor", "engine")


def run(s, out: Path, engine: str) -> tuple[bytes, dict, float]:
    from orchestrator.cosim import master
    from orchestrator.cosim.output import CsvSink

    out.mkdir(parents=True)
    t0 = time.perf_counter()
    res = master.run(s, sink=CsvSink(out), engine=engine)
    wall = time.perf_counter() - t0
    res.write_meta(out)
    return ((out / "results.csv").read_bytes(), json.loads((out / "summary.json").read_text()),
            wall)


def main() -> int:
    from orchestrator.cosim.resolve import as_fmi3, as_native
    from orchestrator.cosim.scenario import list_scenarios, load

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--builds", default="pythonfmu,native,fmi3,native-fmi3")
    ap.add_argument("--scenarios", default=",".join(list_scenarios()))
    a = ap.parse_args()
    build = {"pythonfmu": lambda s: s, "native": as_native, "fmi3": as_fmi3,
             "native-fmi3": lambda s: as_native(s, fmi3_build=True)}
    bad = 0
    with tempfile.TemporaryDirectory(prefix="mdof_cmp_") as tmp:
        for name in a.scenarios.split(","):
            for b in a.builds.split(","):
                s = build[b](load(name))
                d = Path(tmp) / f"{name}-{b}"
                csv_c, sum_c, w_c = run(s, d / "c", "c")
                csv_py, sum_py, w_py = run(s, d / "python", "python")
                ran_c = sum_c["engine"] == "c"
                for k in TIMING:
                    sum_c.pop(k), sum_py.pop(k)
                ok = ran_c and csv_c == csv_py and sum_c == sum_py
                bad += not ok
                print(f"{'same' if ok else 'DIFFERENT'}  {name:34s} {b:12s} "
                      f"{sum_c['status'][:24]:24s} rows {sum_c['rows']:6d}  C {w_c:6.2f} s  "
                      f"Python {w_py:6.2f} s" + ("" if ran_c else "  (C did not run)"),
                      flush=True)
    print(f"{bad} difference(s)")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
