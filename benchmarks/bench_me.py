"""Cost of Model Exchange components in the master (orchestrator/host/me.py, CVode).

31.18 s at h = 1 ms (the El Centro length), FMI 2 test FMUs of tests/cfmus:

* ``free``: LinearOde2 alone (no inputs: CVode keeps its steps across communication points);
* ``held``: Feedthrough2 fed by Types2's ramp, a held input that jumps at every point (CVode
  restarts every step, as the frame under a ground record would);
* the same with a CS source only (Types2 alone), to subtract the master's own cost;
* uncontrolled El Centro with the ME Frame (``me:Frame``, native ME, rtol 1e-10) against the CS
  run: cost and agreement (issue 21: within 1e-6 of each peak, at most 60 s).

For each: wall time, cost per step, CVode's internal steps and right-hand side evaluations per
communication step, and the breakdown of one ME step: time inside the right-hand side
callbacks (ctypes callback + fmi2SetTime, fmi2SetContinuousStates, fmi2GetDerivatives, the
finiteness check) and the rest (CVode itself, the stop-time and restart calls, the step's
Python). Run on an idle machine for absolute figures; ratios within one run hold under load.

    python benchmarks/bench_me.py
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests.cfmus: the C test FMUs

STOP, H = 31.18, 1e-3


def _scenario(comps: dict, conns=()) -> dict:
    return {"name": "bench-me", "experiment": {"stop": STOP, "step": H}, "components": comps,
            "connections": [{"from": a, "to": b} for a, b in conns]}


def _timed_rhs(plan) -> list[float]:
    """Wrap each ME instance's right-hand side with a timer (before the solver is made)."""
    spent = [0.0, 0]
    for inst in plan.instances.values():
        if inst.INTERFACE != "modelExchange":
            continue
        rhs = inst._rhs

        def timed(t, xa, da, _rhs=rhs):
            t0 = time.perf_counter()
            try:
                return _rhs(t, xa, da)
            finally:
                spent[0] += time.perf_counter() - t0
                spent[1] += 1
        inst._rhs = timed
        inst.new_solver()
    return spent


def case(label: str, s: dict) -> None:
    from orchestrator.cosim import scenario as sc
    from orchestrator.cosim.master import build_plan, execute

    scen = sc.load(s)
    for timed in (False, True):
        plan = build_plan(scen)
        try:
            spent = _timed_rhs(plan) if timed else None
            r = execute(scen, plan)
        finally:
            for i in plan.instances.values():
                i.free()
        assert r.ok, r.message
        if not timed:
            wall = r.wall_time_s
            me = next(iter(r.model_exchange.values()), None)
    n = r.steps
    line = f"{label:<34} {wall:7.2f} s  {1e6 * wall / n:7.1f} us/step"
    if me:
        line += (f"  CVode {me['steps'] / n:5.2f} steps, {me['rhs_evaluations'] / n:5.1f} rhs"
                 f" per step; rhs callbacks {1e6 * spent[0] / n:6.1f} us/step "
                 f"({1e6 * spent[0] / max(spent[1], 1):4.1f} us each, timed run)")
    print(line, flush=True)


def frame_case() -> None:
    """Uncontrolled El Centro (31.18 s) with the ME Frame (me:Frame, rtol 1e-10) against the CS
    run: wall time, per-step cost, CVode's work, the largest difference relative to each
    output's peak."""
    import numpy as np

    import orchestrator

    runs = {}
    for label, sets in (("CS frame", []), ("ME frame", ["frame.fmu=me:Frame",
                                                        "frame.rtol=1e-10"])):
        orchestrator.run("uncontrolled", [*sets, "experiment.stop=0.1"])  # warm: build, load
        runs[label] = r = orchestrator.run("uncontrolled", sets)
        assert r.ok, r.message
        line = (f"uncontrolled El Centro, {label:<9}      {r.wall_time_s:7.2f} s  "
                f"{1e6 * r.wall_time_s / r.steps:7.1f} us/step")
        me = r.model_exchange.get("frame")
        if me:
            line += (f"  CVode {me['steps'] / r.steps:5.2f} steps, "
                     f"{me['rhs_evaluations'] / r.steps:5.1f} rhs per step, "
                     f"{me['error_test_failures'] / r.steps:4.2f} error test fails per step")
        print(line, flush=True)
    cs, me = runs["CS frame"], runs["ME frame"]
    worst = max(float(np.abs(me[n] - cs[n]).max() / cs.peak(n)) for n in cs.names
                if n.startswith("frame.") and cs.peak(n) > 0)
    print(f"ME vs CS: largest difference {worst:.2e} of the output's peak (target 1e-6); "
          f"ME / CS wall time {me.wall_time_s / cs.wall_time_s:.1f}x")


def main() -> None:
    from tests.cfmus import build_test_fmu

    d = Path(tempfile.mkdtemp(prefix="bench-me-"))
    lin, ft, src = (str(build_test_fmu(n, d)) for n in ("LinearOde2", "Feedthrough2", "Types2"))
    print(f"ME components, {STOP} s at h = {H * 1e3:g} ms ({round(STOP / H)} steps)")
    case("CS source alone (Types2)", _scenario({"src": {"fmu": src}}))
    case("free: LinearOde2, rtol 1e-10", _scenario({"o": {"fmu": lin, "rtol": 1e-10}}))
    case("held: Types2 -> Feedthrough2, rtol 1e-10",
         _scenario({"src": {"fmu": src}, "f": {"fmu": ft, "rtol": 1e-10, "atol": 1e-14}},
                   [("src.y", "f.u")]))
    case("held: same, rtol 1e-6",
         _scenario({"src": {"fmu": src}, "f": {"fmu": ft, "rtol": 1e-6}}, [("src.y", "f.u")]))
    frame_case()


if __name__ == "__main__":
    main()
