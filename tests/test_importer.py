"""The master as an importer of any FMU: FMI status semantics, checked on the C test FMUs.

The call log of the C test FMUs (tests/cfmus/README.md) is the witness of what the master called:
it flags every call the standard forbids in the instance's state.
"""

from __future__ import annotations

import json
import subprocess
import sys
from ctypes import byref
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2Boolean,
    fmi2LastSuccessfulTime,
    fmi2Real,
    fmi2Terminated,
)

import orchestrator
from orchestrator import paths
from orchestrator.errors import MdofError

H = 0.125


def log_lines(path: Path) -> list[str]:
    return path.read_text().splitlines()


def one(fmu: Path, stop: float = 1.0, record: list[str] | None = None, **parameters) -> dict:
    return {"name": "one", "experiment": {"stop": stop, "step": H},
            "components": {"a": {"fmu": str(fmu), "parameters": parameters}},
            "record": record or ["a.y"]}


def test_fmi2_terminate_is_a_clean_stop(cfmu, tmp_path):
    log = tmp_path / "calls.log"
    r = orchestrator.run(one(cfmu("Types2"), terminate_at=0.3, logfile=str(log)))
    assert r.ok and r.error is None and r.status == "terminated by a at t = 0.3 s"
    assert list(r.time) == [0.0, 0.125, 0.25]  # every communication point before 0.3
    ref = fmpy.simulate_fmu(str(cfmu("Types2")), stop_time=1.0, output_interval=H,
                            start_values={"terminate_at": 0.3}, output=["y"])
    assert list(r["a.y"]) == list(ref["y"][:3])
    lines = log_lines(log)
    assert lines[-4:] == ["fmi2GetBooleanStatus OK fmi2Terminated",
                          "fmi2GetRealStatus OK fmi2LastSuccessfulTime",
                          "fmi2Terminate OK", "fmi2FreeInstance"]
    assert not any(ln.startswith("FORBIDDEN") for ln in lines)


def test_fmi2_terminate_cli_exit_0_and_summary(cfmu, tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(f'[experiment]\nstop = 1.0\nstep = 0.125\n[components.a]\nfmu = "{cfmu("Types2")}"\n'
                 '[components.a.parameters]\nterminate_at = 0.5\n')
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(p), "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "terminated by a at t = 0.5 s" and s["error"] is None
    assert len((out / "results.csv").read_text().splitlines()) == 1 + 5  # the row at 0.5 too


def test_fmi2_discard_without_terminated_stops_with_exit_2(cfmu, tmp_path):
    log = tmp_path / "calls.log"
    p = tmp_path / "s.toml"
    p.write_text(f'[experiment]\nstop = 1.0\nstep = 0.125\n[components.a]\nfmu = "{cfmu("Types2")}"\n'
                 f'[components.a.parameters]\ndiscard_at = 0.5\nlogfile = "{log}"\n')
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(p), "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "fmi2DoStep at t = 0.375 s returned status discard" in r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "error" and s["steps"] == 3
    assert len((out / "results.csv").read_text().splitlines()) == 1 + 4
    lines = log_lines(log)
    i = lines.index("fmi2DoStep Discard t=0.375 h=0.125")
    assert lines[i + 1:] == ["fmi2GetBooleanStatus OK fmi2Terminated", "fmi2Terminate OK",
                             "fmi2FreeInstance"]
    assert not any(ln.startswith("FORBIDDEN") for ln in lines)


@pytest.mark.parametrize("switch, status, after", [
    ("error_at", "Error", ["fmi2FreeInstance"]),  # no fmi2Terminate after fmi2Error
    ("fatal_at", "Fatal", []),  # nothing after fmi2Fatal
])
def test_fmi2_no_forbidden_call_after_error_or_fatal(cfmu, tmp_path, switch, status, after):
    log = tmp_path / "calls.log"
    r = orchestrator.run(one(cfmu("Types2"), **{switch: 0.5, "logfile": str(log)}))
    assert r.error and f"returned status {status.lower()}" in r.error
    assert list(r.time) == [0.0, 0.125, 0.25, 0.375]
    lines = log_lines(log)
    i = lines.index(f"fmi2DoStep {status} t=0.375 h=0.125")
    assert lines[i + 1:] == after
    assert not any(ln.startswith("FORBIDDEN") for ln in lines)


def _our_fmu2(name: str, fmu_dir: Path, instance: str = "x") -> FMU2Slave:
    d = fmpy.extract(str(fmu_dir / f"{name}.fmu"))
    md = fmpy.read_model_description(d)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=instance)
    return fmu, {v.name: v.valueReference for v in md.modelVariables}


def _flag(fmu: FMU2Slave) -> tuple[bool, float]:
    f = fmu._functions
    b, t = fmi2Boolean(0), fmi2Real(-1.0)
    assert f["fmi2GetBooleanStatus"](fmu.component, fmi2Terminated, byref(b)) == 0
    assert f["fmi2GetRealStatus"](fmu.component, fmi2LastSuccessfulTime, byref(t)) == 0
    return bool(b.value), t.value


def test_our_fmus_refuse_with_error_and_ask_to_terminate_with_discard(fmu_dir):
    from orchestrator.export import shim

    if shim.shim_library()[0] is None:
        pytest.skip("no C shim: pythonfmu alone reports a refusal as discard")
    # a refused step (the host skips time: a step from another time than the one reached)
    # is fmi2Error, not fmi2Discard; so is a step size <= 0
    fmu, vr = _our_fmu2("Delay", fmu_dir)
    fmu.instantiate()
    fmu.setReal([vr["delay"]], [0.002])
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.doStep(0.0, 0.001)
    assert _flag(fmu) == (False, 0.001)
    with pytest.raises(FMICallException) as e:
        fmu.doStep(0.005, 0.001)
    assert e.value.status == 3
    fmu.freeInstance()
    # the tripped interlock is a request to terminate: Discard, fmi2Terminated, t reached
    fmu, vr = _our_fmu2("ActiveTendon", fmu_dir, "t")
    fmu.instantiate()
    fmu.setReal([vr["stroke_limit"]], [0.01])
    fmu.setBoolean([vr["trip_on_limit"]], [True])
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.setReal([vr["stroke_cmd"]], [0.005])
    fmu.doStep(0.0, 0.001)
    fmu.setReal([vr["stroke_cmd"]], [0.02])
    with pytest.raises(FMICallException) as e:
        fmu.doStep(0.001, 0.001)
    assert e.value.status == 2
    assert _flag(fmu) == (True, 0.001)
    fmu.terminate()
    fmu.freeInstance()


def test_summary_counts_warnings(cfmu):
    r = orchestrator.run(one(cfmu("Types2")))
    s = r.summary()
    assert s["status"] == "finished" and s["warnings"] == {}
    assert np.array_equal(r["a.y"], 1.0 + 2.0 * np.arange(9) * H)
    assert paths.fmu_dir()  # the fmus folder is not touched by a foreign FMU


# ------------------------------------------------------------------ every variable type


def test_fmi2_every_type_recorded_and_equal_to_fmpy(cfmu, tmp_path):
    start = {"k": 3.0, "y0": 0.5, "i_step": 2, "e_par": 3, "s_par": "p,q"}
    r = orchestrator.run({"experiment": {"stop": 1.0, "step": H},
                          "components": {"a": {"fmu": str(cfmu("Types2")), "parameters": start}}})
    assert r.ok
    ref = fmpy.simulate_fmu(str(cfmu("Types2")), stop_time=1.0, output_interval=H,
                            start_values=start)
    for name in ref.dtype.names[1:]:
        got = r[f"a.{name}"]
        assert list(got) == list(ref[name]), name
    assert r["a.counter"].dtype == np.int64 and r["a.toggle"].dtype == bool
    assert list(r["a.s_echo"]) == ["p,q"] * 9
    df = r.frame()
    assert df["a.mode"].dtype == np.int64 and df["a.b_copy"].dtype == bool
    out = r.write(tmp_path / "o")
    rows = (out / "results.csv").read_text().splitlines()
    head = rows[0].split(",")
    first = dict(zip(head, rows[1].replace('"p,q"', "PQ").split(","), strict=True))
    assert first["a.counter"] == "0" and first["a.toggle"] == "false" and first["a.mode"] == "3"
    s = json.loads((out / "summary.json").read_text())
    assert s["variables"]["a.counter"] == {"type": "Integer", "last": 16, "min": 0, "max": 16}


def test_fmi3_every_type_exact_and_aliases(cfmu):
    big = 2**62 + 5
    r = orchestrator.run({"experiment": {"stop": 1.0, "step": H}, "components": {"a": {
        "fmu": str(cfmu("Types3")),
        "parameters": {"int64_par": big, "uint64_par": 2**64 - 3, "binary_par": "0a0b",
                       "k": 3.0}}}})
    assert r.ok, r.message
    assert r["a.int64_out"].tolist() == [big] * 9  # through int64, not float64
    assert r["a.uint64_out"].tolist() == [2**64 - 3] * 9
    assert r["a.big_u64"].tolist() == [2**63 + 2**62 + i for i in range(9)]
    assert list(r["a.counter_alias"]) == list(r["a.counter"]) == list(range(9))
    assert r["a.binary_out"][0] == bytes.fromhex("0a0b")
    assert list(r["a.y"]) == [1.0 + 3.0 * H * i for i in range(9)]
    assert list(r["a.vec_out[3]"]) == [3.0 + 3 * i for i in range(9)]
    ref = fmpy.simulate_fmu(str(cfmu("Types3")), stop_time=1.0, output_interval=H,
                            start_values={"int64_par": big, "k": 3.0},
                            output=["int64_out", "big_i64", "y", "counter"])
    assert r.frame()["a.big_i64"].tolist() == ref["big_i64"].tolist()


def test_fmi3_messages_name_fmi3_calls(cfmu):
    r = orchestrator.run(one(cfmu("Types3"), error_at=0.5))
    assert "fmi3DoStep at t = 0.375 s returned status error" in r.error


def test_fmi3_terminate_simulation_is_a_clean_stop(cfmu, tmp_path):
    r = orchestrator.run(one(cfmu("Types3"), terminate_at=0.5))
    assert r.ok and r.status == "terminated by a at t = 0.5 s"
    assert list(r.time) == [0.0, 0.125, 0.25, 0.375, 0.5]  # the row at the requested stop


@pytest.mark.parametrize("name", ["Types2", "Types3"])
@pytest.mark.parametrize("engine", ["c", "python"])
def test_a_stop_on_a_communication_point_records_that_row_as_fmpy(cfmu, tmp_path, name, engine):
    """terminate_at on a communication point: the last row is there, equal to fmpy's."""
    log = tmp_path / "calls.log"
    r = orchestrator.run(one(cfmu(name), record=["a.y", "a.counter"], terminate_at=0.5,
                             logfile=str(log)), engine=engine)
    assert r.ok and r.engine == engine and r.status == "terminated by a at t = 0.5 s"
    ref = fmpy.simulate_fmu(str(cfmu(name)), stop_time=1.0, output_interval=H,
                            start_values={"terminate_at": 0.5}, output=["y", "counter"])
    assert list(r.time) == list(ref["time"]) == [0.0, 0.125, 0.25, 0.375, 0.5]
    assert list(r["a.y"]) == list(ref["y"]) and list(r["a.counter"]) == list(ref["counter"])
    lines = log_lines(log)
    assert not any(ln.startswith("FORBIDDEN") for ln in lines)
    assert sum(ln.startswith(("fmi2DoStep", "fmi3DoStep")) for ln in lines) == 4


@pytest.mark.parametrize("engine", ["c", "python"])
def test_with_several_components_the_others_finish_the_step(cfmu, tmp_path, engine):
    """a stops at 0.5; b (after a in stepping order) still steps to 0.5, the row at 0.5 is read
    with no set into a (its call log: no call after the step that asked to stop but gets)."""
    log = tmp_path / "a.log"
    t2 = str(cfmu("Types2"))
    r = orchestrator.run({"name": "two", "experiment": {"stop": 1.0, "step": H}, "components": {
        "a": {"fmu": t2, "parameters": {"terminate_at": 0.5, "logfile": str(log)}},
        "b": {"fmu": t2, "parameters": {"k": 3.0}}},
        "connections": [{"from": "b.y", "to": "a.u"}, {"from": "a.y", "to": "b.u"}],
        "record": ["a.y", "b.y", "a.u_copy", "b.u_copy"]}, engine=engine)
    assert r.ok and r.engine == engine and r.status == "terminated by a at t = 0.5 s"
    assert list(r.time) == [0.0, 0.125, 0.25, 0.375, 0.5]
    assert r["b.y"][-1] == 1.0 + 3.0 * 0.5  # b finished the step to 0.5
    assert r["b.u_copy"][-1] == r["a.y"][-1] == 2.0  # a's outputs at 0.5 read
    assert r["a.u_copy"][-1] == r["b.y"][-2]  # a's input not set at 0.5
    lines = log_lines(log)
    last_step = max(i for i, ln in enumerate(lines) if ln.startswith("fmi2DoStep"))
    after = [ln.split()[0] for ln in lines[last_step + 1:]]
    assert "fmi2SetReal" not in after and "fmi2DoStep" not in after and "fmi2GetReal" in after


def _pair(src: str, dst: str, fmu2: Path, fmu3: Path | None = None, **kw) -> dict:
    return {"experiment": {"stop": 0.5, "step": H},
            "components": {"a": {"fmu": str(fmu2)}, "b": {"fmu": str(fmu3 or fmu2)}},
            "connections": [{"from": f"a.{src}", "to": f"b.{dst}", **kw}]}


def test_typed_connections_and_lossless_conversions(cfmu):
    t2, t3 = cfmu("Types2"), cfmu("Types3")
    r = orchestrator.run(_pair("counter", "i_in", t2))  # Integer -> Integer, feedthrough
    assert list(r["b.i_copy"]) == list(r["a.counter"]) == [0, 1, 2, 3, 4]
    r = orchestrator.run(_pair("toggle", "b_in", t2))
    assert list(r["b.b_copy"]) == list(r["a.toggle"])
    r = orchestrator.run(_pair("mode", "e_in", t2))  # the same enumeration
    assert list(r["b.e_copy"]) == list(r["a.mode"])
    r = orchestrator.run(_pair("counter", "u", t2))  # Integer -> Real: exact
    assert list(r["b.u_copy"]) == [0.0, 1.0, 2.0, 3.0, 4.0]
    r = orchestrator.run(_pair("counter", "i_in", t3, t2))  # FMI 3 Int32 -> FMI 2 Integer
    assert list(r["b.i_copy"]) == [0, 1, 2, 3, 4]
    r = orchestrator.run(_pair("uint16_out", "u", t3, t2))  # UInt16 -> Real
    assert list(r["b.u_copy"]) == [1.0] * 5


@pytest.mark.parametrize("src, dst, fragment", [
    ("y", "i_in", "Real to Integer would lose information"),
    ("counter", "b_in", "Integer to Boolean"),
    ("s_echo", "u", "String to Real"),
    ("mode", "i_in", None),  # an enumeration into a wide enough Integer: allowed
])
def test_lossy_connections_are_refused(cfmu, src, dst, fragment):
    if fragment is None:
        assert orchestrator.run(_pair(src, dst, cfmu("Types2"))).ok
        return
    with pytest.raises(MdofError, match=fragment):
        orchestrator.run(_pair(src, dst, cfmu("Types2")))
    with pytest.raises(MdofError, match="Int64 values do not all fit into Integer"):
        orchestrator.run(_pair("big_i64", "i_in", cfmu("Types3"), cfmu("Types2")))


def test_no_float_output_does_not_crash_the_guard(cfmu):
    r = orchestrator.run({"experiment": {"stop": 0.5, "step": H},
                          "components": {"a": {"fmu": str(cfmu("Types2"))}},
                          "record": ["a.counter", "a.toggle"]})
    assert r.ok and list(r["a.counter"]) == [0, 1, 2, 3, 4]


def test_typed_columns_stream_to_disk_with_statistics_from_every_step(cfmu, tmp_path):
    """mdof run streams typed columns (decimated to output_interval) in their own text form;
    summary.json has float statistics and, for the typed columns, type, last, min, max."""
    p = tmp_path / "s.toml"
    p.write_text(f'[experiment]\nstop = 2.0\nstep = 0.125\noutput_interval = 0.25\n'
                 f'[components.a]\nfmu = "{cfmu("Types2")}"\n')
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(p), "--out", str(out),
                        "--no-progress"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    lines = (out / "results.csv").read_text().splitlines()
    head = lines[0].split(",")
    assert len(lines) == 1 + 9 and not (out / ".results.csv.part").exists()
    row = dict(zip(head, lines[-1].split(","), strict=True))
    assert row["time"] == "2" and row["a.counter"] == "16" and row["a.toggle"] in ("true", "false")
    assert row["a.s_echo"] == "hello"
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "finished" and s["rows"] == 9 and s["t_last"] == 2.0
    assert s["variables"]["a.counter"] == {"type": "Integer", "last": 16, "min": 0, "max": 16}
    assert s["variables"]["a.toggle"]["type"] == "Boolean"
    assert s["variables"]["a.y"]["peak"] == 5.0
    res = orchestrator.run(str(p))
    assert res.frame()["a.counter"].dtype == np.int64 and list(res["a.counter"][:3]) == [0, 2, 4]
