"""The compiled stepping engine against the Python loop: the same files, byte for byte.

Each comparison runs a scenario with ``engine="c"`` and ``engine="python"`` the way ``mdof run``
does (rows streamed to results.csv, then summary.json), and asserts that results.csv is
byte-identical, that summary.json is equal but for the timing fields, and that the C run's
summary names the C engine: a silent fallback to the Python loop fails. Full-length runs of
every scenario: ``benchmarks/compare_engines.py``.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from orchestrator.cosim import master
from orchestrator.cosim.output import CsvSink
from orchestrator.cosim.scenario import list_scenarios, load
from orchestrator.host.base import Instance
from orchestrator.host.fmi2 import Instance2

TIMING = ("wall_time_s", "realtime_factor", "engine")


def _run(tmp: Path, scenario, sets: list[str], engine: str) -> tuple[bytes, dict, object]:
    out = tmp / engine
    out.mkdir(parents=True)
    res = master.run(scenario, sets, sink=CsvSink(out), engine=engine)
    res.write_meta(out)
    summ = json.loads((out / "summary.json").read_text())
    return (out / "results.csv").read_bytes(), summ, res


def same(tmp: Path, scenario, sets: list[str] = ()) -> dict:
    """Run with both engines; assert identical files and that C ran; the C summary."""
    csv_c, sum_c, _ = _run(tmp, scenario, list(sets), "c")
    csv_py, sum_py, _ = _run(tmp, scenario, list(sets), "python")
    assert sum_c["engine"] == "c", "the compiled engine did not run (silent fallback)"
    assert sum_py["engine"] == "python"
    assert csv_c == csv_py
    for k in TIMING:
        sum_c.pop(k), sum_py.pop(k)
    assert sum_c == sum_py
    return sum_c


@pytest.mark.parametrize("name", list_scenarios())
def test_every_scenario_shortened_is_identical(tmp_path, name):
    s = same(tmp_path, name, ["experiment.stop=2"])
    # lqr-1mode-floor1-only diverges (observation spillover), the others run to the end
    assert s["status"] == ("diverged" if name == "lqr-1mode-floor1-only" else "finished")


def test_a_step_multiple_is_identical(tmp_path):
    s = same(tmp_path, "lqr-3modes-35ms", ["experiment.stop=1", "controller.step_multiple=5"])
    assert s["rows"] == 1001


def test_a_diverging_run_is_identical(tmp_path):
    d = {"extends": "uncontrolled", "experiment": {"stop": 10.0},
         "guard": {"bounds": {"frame.x[3]": 0.005}}}
    s = same(tmp_path, d)
    assert s["status"] == "diverged" and "exceeds the bound 0.005" in s["message"]


def test_typed_and_unit_converting_connections_are_identical(tmp_path, cfmu):
    t2, t3 = str(cfmu("Types2")), str(cfmu("Types3"))
    d = {"name": "typed", "experiment": {"stop": 1.0, "step": 0.125}, "components": {
        "a": {"fmu": t2, "parameters": {"i_step": 3, "e_par": 1}},
        "b": {"fmu": t2},
        "c": {"fmu": t3, "parameters": {"int8_par": 100, "uint64_par": 2**64 - 3,
                                        "float32_par": 0.1}},
        "d": {"fmu": t3}, "e": {"fmu": t2}},
         "connections": [
             {"from": "a.counter", "to": "b.i_in"},  # Integer, feedthrough
             {"from": "a.toggle", "to": "b.b_in"},  # Boolean
             {"from": "a.mode", "to": "b.e_in"},  # Enumeration
             {"from": "a.counter", "to": "b.u"},  # Integer into Real
             {"from": "a.x_mm", "to": "b.x_cm"},  # mm into cm: x 0.1
             {"from": "c.int8_out", "to": "d.int8_in"},  # FMI 3 typed, wrapping
             {"from": "c.uint64_out", "to": "d.uint64_in"},
             {"from": "c.boolean_out", "to": "d.boolean_in"},
             {"from": "c.float32_out", "to": "e.u"},  # Float32 into Real
             {"from": "c.counter", "to": "d.int64_in"},  # Int32 into Int64
             {"from": "a.counter", "to": "d.int32_in"}],  # FMI 2 Integer into FMI 3 Int32
         "record": ["a.counter", "a.toggle", "a.mode", "a.x_mm", "b.i_copy", "b.b_copy",
                    "b.e_copy", "b.u_copy", "b.x_mm", "c.int8_out", "c.uint64_out",
                    "c.boolean_out", "c.float32_out", "c.vec_out[2]", "e.u_copy"]}
    # Types3 refuses a get after a set before the next step: d gets typed inputs only (its
    # float outputs are always read), and none of its outputs that depend on them is recorded
    s = same(tmp_path, d)
    assert s["status"] == "finished", s["message"]
    assert s["variables"]["b.i_copy"]["max"] == 24 and s["variables"]["b.e_copy"]["min"] == 1
    assert any("converts mm to cm" in n for n in s["notes"])


def test_the_tendon_interlock_stop_is_identical(tmp_path, cfmu):
    d = {"experiment": {"stop": 5.0}, "components": {
        "ground": {"fmu": "GroundMotion", "parameters": {"scale": 0.25}},
        "signal": {"fmu": str(cfmu("Types2"))},
        "tendon": {"fmu": "ActiveTendon",
                   "parameters": {"stroke_limit": 0.3, "trip_on_limit": True}}},
         "connections": [{"from": "ground.ag", "to": "signal.u"},
                         {"from": "signal.u_copy", "to": "tendon.stroke_cmd"}],
         "record": ["ground.ag", "signal.u_copy", "tendon.stroke"]}
    s = same(tmp_path, d)
    assert s["status"].startswith("terminated by tendon at t = 1.318 s")


def _interrupted(tmp: Path, engine: str) -> tuple[bytes, dict]:
    out = tmp / engine
    env = {**os.environ, "MDOF_TEST_HOOK": "step"}
    p = subprocess.Popen([sys.executable, "-m", "orchestrator", "run", "lqr-3modes-35ms",
                          "--set", "experiment.stop=3", "--engine", engine, "--out", str(out),
                          "--no-progress"], stderr=subprocess.PIPE, text=True, env=env)
    for line in p.stderr:
        if line.startswith("mdof-test-hook: step"):
            p.send_signal(signal.SIGINT)
            break
    rest = p.stderr.read()
    assert p.wait(timeout=120) == 130, rest
    return (out / "results.csv").read_bytes(), json.loads((out / "summary.json").read_text())


def test_sigint_through_the_test_hook_stops_at_the_same_step(tmp_path):
    csv_c, s_c = _interrupted(tmp_path, "c")
    csv_py, s_py = _interrupted(tmp_path, "python")
    assert s_c["engine"] == "c" and s_py["engine"] == "python"
    assert s_c["status"] == s_py["status"] == "interrupted"
    assert s_c["message"] == s_py["message"] and s_c["rows"] == s_py["rows"] == 1538  # hook at 1536
    assert csv_c == csv_py


def test_without_a_compiler_the_python_loop_runs_and_says_so(tmp_path):
    """The compiler hidden from PATH (and CC), a fresh cache: one line, the Python loop."""
    bindir = tmp_path / "bin"  # an empty PATH: no gcc, no cc
    bindir.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "CC"}
    # its own FMU folder: FMUs built without a compiler carry no C shim (another GUID), and
    # would replace the shared fmus/ that later tests take as this tree's current build
    env |= {"PATH": str(bindir), "MDOF_CACHE_DIR": str(tmp_path / "cache"),
            "MDOF_FMU_DIR": str(tmp_path / "fmus")}
    assert shutil.which("gcc", path=env["PATH"]) is None
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "orchestrator", "run", "uncontrolled",
                        "--set", "experiment.stop=0.5", "--out", str(out), "--no-progress"],
                       capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if "C compiler" in ln]
    assert len(lines) == 1 and "Python loop" in lines[0]
    assert json.loads((out / "summary.json").read_text())["engine"] == "python"


def test_a_string_plan_keeps_the_python_loop_and_says_so(cfmu, caplog):
    d = {"name": "strings", "experiment": {"stop": 0.5, "step": 0.125},
         "components": {"a": {"fmu": str(cfmu("Types2"))}}}
    r = master.run(d)  # every output recorded: s_echo is a String
    assert r.engine == "python" and list(r["a.s_echo"]) == ["hello"] * 5
    assert "String or Binary values" in caplog.text and "Python loop" in caplog.text


class _Thunked(Instance2):
    """An FMI 2 instance the engine calls back into Python for every get, set and doStep
    (the generic CFUNCTYPE thunks of :class:`orchestrator.host.base.Instance`, as a
    Python-implemented instance gets them)."""

    c_io = Instance.c_io
    c_step = Instance.c_step


def test_python_instances_run_in_the_engine_through_thunks(tmp_path):
    s = load("lqr-3modes-35ms", ["experiment.stop=1", "controller.step_multiple=5"])
    ref = master.run(s, engine="python")
    plan = master.build_plan(s)
    try:
        for inst in plan.instances.values():
            inst.__class__ = _Thunked
        r = master.execute(s, plan, engine="c")
    finally:
        for inst in plan.instances.values():
            inst.free()
    assert r.engine == "c" and r.ok
    assert (r.data == ref.data).all() and (r.time == ref.time).all()


def test_an_exception_in_a_thunk_is_raised_by_the_master():
    s = load("uncontrolled", ["experiment.stop=1"])
    plan = master.build_plan(s)
    calls = []
    try:
        inst = plan.instances["frame"]
        inst.__class__ = _Thunked
        step = inst.do_step

        def failing(c, t, h):
            calls.append(t)
            if len(calls) == 100:
                raise RuntimeError("the model broke")
            return step(c, t, h)

        inst.do_step = failing
        with pytest.raises(RuntimeError, match="the model broke"):
            master.execute(s, plan, engine="c")
    finally:
        for inst in plan.instances.values():
            inst.free()
    assert len(calls) == 100


@pytest.mark.parametrize("build", ["fmi3", "native", "native-fmi3"])
def test_other_builds_are_identical(tmp_path, build):
    """The FMI 3 builds (arrays: element maps, shadows) and the native ones, shortened; full
    length in benchmarks/compare_engines.py."""
    from orchestrator.cosim.resolve import as_fmi3, as_native

    s = load("lqr-3modes-35ms", ["experiment.stop=1"])
    s = {"fmi3": as_fmi3, "native": as_native,
         "native-fmi3": lambda x: as_native(x, fmi3_build=True)}[build](s)
    assert same(tmp_path, s)["status"] == "finished"
