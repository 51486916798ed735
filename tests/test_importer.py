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
    assert len((out / "results.csv").read_text().splitlines()) == 1 + 4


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
    from orchestrator.build import shim

    if shim.shim_library()[0] is None:
        pytest.skip("no C shim: pythonfmu alone reports a refusal as discard")
    # a refused step (the Delay's step size changed) is fmi2Error, not fmi2Discard
    fmu, vr = _our_fmu2("Delay", fmu_dir)
    fmu.instantiate()
    fmu.setReal([vr["delay"]], [0.002])
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.doStep(0.0, 0.001)
    assert _flag(fmu) == (False, 0.001)
    with pytest.raises(FMICallException) as e:
        fmu.doStep(0.001, 0.0015)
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
