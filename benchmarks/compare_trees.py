"""The master benchmark's run (bench_master.SCENARIO) in two source trees, interleaved.

    python benchmarks/compare_trees.py /path/to/other/checkout [--runs 5]

Each run is a fresh subprocess whose imports come from one tree (its ``src/`` and its root on
``PYTHONPATH``, ahead of the installed package); the trees alternate, so a change of machine
load hits both alike. Prints every run's stepping wall time (the master's own timer, after a
warm-up run) and process CPU time (less sensitive to other load), and the medians' ratios.
Both trees must be importable with this interpreter.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]
CODE = """
import json, sys
sys.path.insert(0, {bench!r})
import orchestrator
from bench_master import SCENARIO
assert orchestrator.__file__.startswith({root!r}), orchestrator.__file__
import time
orchestrator.run(SCENARIO, ["experiment.stop=0.5"])
c0 = time.process_time()
r = orchestrator.run(SCENARIO)
cpu = time.process_time() - c0
print(json.dumps({{"wall": r.wall_time_s, "cpu": cpu, "steps": r.steps, "x3": r.peak("frame.x[3]")}}))
"""


def one(root: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": f"{root / 'src'}:{root}", "MDOF_FMU_DIR": str(root / "fmus")}
    out = subprocess.run([sys.executable, "-c", CODE.format(bench=str(HERE / "benchmarks"),
                                                             root=str(root))],
                         env=env, capture_output=True, text=True, timeout=600, cwd=root)
    if out.returncode:
        raise SystemExit(f"{root}: {out.stderr.strip().splitlines()[-1]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("other", type=Path, help="the other checkout (e.g. a git worktree)")
    ap.add_argument("--runs", type=int, default=5)
    a = ap.parse_args()
    trees = {"this": HERE, "other": a.other.resolve()}
    got: dict[str, dict[str, list[float]]] = {k: {"wall": [], "cpu": []} for k in trees}
    for i in range(a.runs):
        for name, root in trees.items():
            r = one(root)
            for m in ("wall", "cpu"):
                got[name][m].append(r[m])
            print(f"run {i + 1} {name:<5} wall {r['wall']:.3f} s  cpu {r['cpu']:.3f} s  "
                  f"{r['steps']} steps  x3 peak {r['x3']:.9g}", flush=True)
    for m in ("wall", "cpu"):
        med = {k: statistics.median(v[m]) for k, v in got.items()}
        print(f"median {m}: this {med['this']:.3f} s, other {med['other']:.3f} s; "
              f"this / other = {med['this'] / med['other']:.3f}")


if __name__ == "__main__":
    main()
