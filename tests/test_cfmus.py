"""The C test FMUs of tests/cfmus: they build, validate, and behave as README.md describes.

Results are compared exactly against hand-written references; the step size 0.125 is a
binary fraction, so y = y0 + k*t has no rounding. Low-level behaviour (status values,
forbidden calls, initial equations, Int64/Binary values) is driven through fmpy's
FMU2Slave / FMU3Slave; the call log of the FMU is the witness of what it received.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from ctypes import byref
from pathlib import Path

import fmpy
import fmpy.fmi2
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Discard,
    fmi2Error,
    fmi2Fatal,
    fmi2LastSuccessfulTime,
    fmi2Terminated,
)
from fmpy.fmi3 import FMU3Slave, fmi3Discard, fmi3Error
from fmpy.logging import addLoggerProxy
from fmpy.validation import validate_fmu

from .cfmus import MODELS, build_test_fmu
from .cfmus.models import TYPES2_VARS, TYPES3_VARS

H = 0.125
STEPS = 8
TIMES = [H * i for i in range(STEPS + 1)]
VR2 = {v.name: v.vr for v in TYPES2_VARS}
VR3 = {v.name: v.vr for v in TYPES3_VARS}


def quiet_logger(*_args):
    pass


def _quiet_logger2(_env, _name, _status, _category, _message):
    pass


#: Lives as long as the process. fmpy's FMI 2 logging proxy (fmpy/logging) keeps ONE
#: process-global pointer to the Python logger; ``simulate_fmu(logger=...)`` points it at a
#: ctypes callback that is freed when the call returns, and the next FMI 2 FMU that logs
#: through fmpy crashes the process. So FMI 2 runs here never pass ``logger=``, and the
#: low-level FMI 2 instances use these callbacks, which re-point the proxy at a live logger.
_LOGGER2 = fmi2CallbackLoggerTYPE(_quiet_logger2)


def callbacks2() -> fmi2CallbackFunctions:
    cb = fmi2CallbackFunctions()
    cb.logger = _LOGGER2
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.fmi2.calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.fmi2.free)
    addLoggerProxy(byref(cb))
    return cb


@pytest.fixture(scope="module")
def unzipped(cfmu, tmp_path_factory):
    """name -> extracted FMU folder (one per model, shared by the low-level tests)."""
    root = tmp_path_factory.mktemp("cfmus_x")
    cache: dict[str, str] = {}

    def get(name: str) -> str:
        if name not in cache:
            cache[name] = fmpy.extract(str(cfmu(name)), str(root / name))
        return cache[name]

    return get


def slave2(unzipped, name="Types2", instance="a") -> FMU2Slave:
    d = unzipped(name)
    md = fmpy.read_model_description(d)
    fmu = FMU2Slave(guid=md.guid, modelIdentifier=md.coSimulation.modelIdentifier, unzipDirectory=d,
                    instanceName=instance)
    plain = fmu.instantiate
    fmu.instantiate = lambda: plain(callbacks=callbacks2())
    return fmu


def started2(unzipped, logfile: Path | None = None, reals: dict | None = None) -> FMU2Slave:
    """A Types2 instance in StepComplete at t = 0 (optionally logging, with Real start values)."""
    fmu = slave2(unzipped)
    fmu.instantiate()
    if logfile is not None:
        fmu.setString([VR2["logfile"]], [str(logfile)])
    for name, value in (reals or {}).items():
        fmu.setReal([VR2[name]], [value])
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    return fmu


def slave3(unzipped, **instantiate) -> FMU3Slave:
    d = unzipped("Types3")
    md = fmpy.read_model_description(d)
    fmu = FMU3Slave(guid=md.guid, modelIdentifier=md.coSimulation.modelIdentifier, unzipDirectory=d,
                    instanceName="c")
    fmu.instantiate(**instantiate)
    return fmu


def started3(unzipped, logfile: Path | None = None, reals: dict | None = None, **instantiate) -> FMU3Slave:
    fmu = slave3(unzipped, **instantiate)
    if logfile is not None:
        fmu.setString([VR3["logfile"]], [str(logfile)])
    for name, value in (reals or {}).items():
        fmu.setFloat64([VR3[name]], [value])
    fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    return fmu


def log_lines(path: Path) -> list[str]:
    return path.read_text().splitlines()


# ---------------------------------------------------------------------------- building


@pytest.mark.parametrize("name", sorted(MODELS))
def test_builds_and_validates(cfmu, name):
    fmu = cfmu(name)
    assert validate_fmu(str(fmu)) == []
    md = fmpy.read_model_description(str(fmu))
    if MODELS[name].me:  # a Model Exchange FMU (tests/test_me.py): that interface only
        assert md.coSimulation is None
        assert md.modelExchange.modelIdentifier == name
        return
    assert md.coSimulation.modelIdentifier == name
    assert md.coSimulation.canBeInstantiatedOnlyOncePerProcess == (name == "Once2")


@pytest.mark.parametrize("name", sorted(MODELS))
def test_fmpy_validate_cli(cfmu, name):
    cmd = [sys.executable, "-m", "fmpy", "validate", str(cfmu(name))]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.strip() == "No problems found."


def test_build_is_cached(cfmu, tmp_path):
    first = cfmu("Types2")
    mtime = first.stat().st_mtime_ns
    t0 = time.perf_counter()
    assert cfmu("Types2") == first
    assert first.stat().st_mtime_ns == mtime
    other = build_test_fmu("Types2", tmp_path)  # another folder: a copy, no compiler run
    assert time.perf_counter() - t0 < 0.5
    assert other.read_bytes() == first.read_bytes()


def test_binary_layout(cfmu):
    import zipfile

    assert "binaries/linux64/Types2.so" in zipfile.ZipFile(cfmu("Types2")).namelist()
    assert "binaries/linux64/Once2.so" in zipfile.ZipFile(cfmu("Once2")).namelist()
    assert "binaries/x86_64-linux/Types3.so" in zipfile.ZipFile(cfmu("Types3")).namelist()


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc")
def test_sources_are_warning_free_c99():
    from .cfmus.build import CFLAGS, FMI_HEADERS, HERE

    for src in ("types2.c", "types3.c"):
        r = subprocess.run(["gcc", *CFLAGS, "-fsyntax-only", f"-I{FMI_HEADERS}", f"-I{HERE}",
                            '-DMODEL_GUID="x"', str(HERE / src)], capture_output=True, text=True)
        assert r.returncode == 0 and r.stderr == "", r.stderr


# ---------------------------------------------------------------------------- FMI 2


def test_types2_simulate_reference(cfmu):
    start = {"k": 3.0, "y0": 0.5, "i_step": 2, "e_par": 3, "u": 1.5, "x_cm": 2.0, "i_in": 7, "b_in": True,
             "e_in": 2}
    out = ["y", "y_alias", "u_copy", "init_out", "x_mm", "time_s", "counter", "i_copy", "i_copy_alias",
           "toggle", "b_copy", "mode", "e_copy"]
    r = fmpy.simulate_fmu(str(cfmu("Types2")), stop_time=1.0, output_interval=H, start_values=start,
                          output=out)
    assert list(r["time"]) == TIMES
    n = np.arange(STEPS + 1)
    assert list(r["y"]) == [0.5 + 3.0 * t for t in TIMES]
    assert list(r["y_alias"]) == list(r["y"])
    assert list(r["u_copy"]) == [1.5] * (STEPS + 1)
    assert list(r["init_out"]) == [4.0] * (STEPS + 1)
    assert list(r["x_mm"]) == [20.0] * (STEPS + 1)
    assert list(r["time_s"]) == TIMES
    assert list(r["counter"]) == list(2 * n)
    assert list(r["i_copy"]) == list(r["i_copy_alias"]) == [7] * (STEPS + 1)
    assert list(r["toggle"]) == [i % 2 == 1 for i in n]
    assert list(r["b_copy"]) == [True] * (STEPS + 1)
    assert list(r["mode"]) == [(3 - 1 + i) % 3 + 1 for i in n]  # 3, 1, 2, 3, ...
    assert list(r["e_copy"]) == [2] * (STEPS + 1)
    # fmpy's result has no String columns
    assert "s_echo" not in r.dtype.names


def test_types2_strings_and_feedthrough(unzipped):
    fmu = slave2(unzipped)
    fmu.instantiate()
    fmu.setString([VR2["s_par"]], ["param"])
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    assert fmu.getString([VR2["s_echo"], VR2["s_copy"]]) == [b"param", b""]  # fmpy's FMI 2 getString: bytes
    fmu.setString([VR2["s_in"]], ["input"])
    fmu.setInteger([VR2["i_in"], VR2["e_in"]], [-5, 3])
    fmu.setBoolean([VR2["b_in"]], [True])
    fmu.setReal([VR2["u"], VR2["x_cm"]], [0.25, 1.5])
    # direct feedthrough: visible without doStep
    assert fmu.getString([VR2["s_copy"]]) == [b"input"]
    assert fmu.getInteger([VR2["i_copy"], VR2["e_copy"]]) == [-5, 3]
    assert fmu.getBoolean([VR2["b_copy"]]) == [True]
    assert fmu.getReal([VR2["u_copy"], VR2["x_mm"]]) == [0.25, 15.0]
    fmu.terminate()
    fmu.freeInstance()


def test_types2_init_equation(unzipped, tmp_path):
    fmu = slave2(unzipped)
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setReal([VR2["u"]], [2.5])
    assert fmu.getReal([VR2["init_out"]]) == [6.0]
    fmu.setReal([VR2["u"]], [4.0])
    assert fmu.getReal([VR2["init_out"]]) == [9.0]
    fmu.exitInitializationMode()
    fmu.setReal([VR2["u"]], [10.0])
    assert fmu.getReal([VR2["init_out"], VR2["u_copy"]]) == [9.0, 10.0]
    fmu.doStep(0.0, H)
    assert fmu.getReal([VR2["init_out"]]) == [9.0]
    fmu.terminate()
    fmu.freeInstance()


def test_types2_call_log(cfmu, tmp_path):
    log = tmp_path / "calls.log"
    fmpy.simulate_fmu(str(cfmu("Types2")), stop_time=1.0, output_interval=H,
                      start_values={"logfile": str(log)})
    lines = log_lines(log)
    names = [ln.split()[0] for ln in lines]
    assert names[0] == "fmi2Instantiate"
    assert names[-2:] == ["fmi2Terminate", "fmi2FreeInstance"]
    assert f"fmi2SetString OK vr={VR2['logfile']}" in lines
    steps = [ln for ln in lines if ln.startswith("fmi2DoStep")]
    assert steps == [f"fmi2DoStep OK t={t:.17g} h=0.125" for t in TIMES[:-1]]
    assert names.index("fmi2EnterInitializationMode") < names.index("fmi2ExitInitializationMode")
    assert not any(ln.startswith("FORBIDDEN") for ln in lines)


def test_types2_terminate_in_fmpy(cfmu):
    """fmpy: Discard + fmi2Terminated ends the run at fmi2LastSuccessfulTime, no exception."""
    r = fmpy.simulate_fmu(str(cfmu("Types2")), stop_time=1.0, output_interval=H,
                          start_values={"terminate_at": 0.3}, output=["y", "counter"])
    assert list(r["time"]) == [0.0, 0.125, 0.25, 0.3]
    y_end = 1.0 + 2.0 * 0.25
    y_end += 2.0 * (0.3 - 0.25)
    assert list(r["y"]) == [1.0, 1.25, 1.5, y_end]
    assert list(r["counter"]) == [0, 1, 2, 3]


def test_types2_terminate_status(unzipped, tmp_path):
    log = tmp_path / "t.log"
    fmu = started2(unzipped, log, {"terminate_at": 0.25})
    fmu.doStep(0.0, H)
    with pytest.raises(FMICallException) as e:
        fmu.doStep(H, H)
    assert e.value.status == fmi2Discard
    assert fmu.getBooleanStatus(fmi2Terminated) is True or fmu.getBooleanStatus(fmi2Terminated) == 1
    assert fmu.getRealStatus(fmi2LastSuccessfulTime) == 0.25
    assert fmu.getReal([VR2["time_s"]]) == [0.25]
    fmu.terminate()
    fmu.freeInstance()
    assert "fmi2DoStep Discard t=0.125 h=0.125" in log_lines(log)


def test_types2_discard_then_restore(unzipped, tmp_path):
    log = tmp_path / "d.log"
    fmu = started2(unzipped, log, {"discard_at": 0.25})
    fmu.doStep(0.0, H)
    state = fmu.getFMUstate()
    with pytest.raises(FMICallException) as e:
        fmu.doStep(H, H)
    assert e.value.status == fmi2Discard
    assert not fmu.getBooleanStatus(fmi2Terminated)
    assert fmu.getRealStatus(fmi2LastSuccessfulTime) == H
    # the standard's way to retry: restore the state taken before the failed step
    fmu.setFMUstate(state)
    fmu.doStep(H, H)
    assert fmu.getInteger([VR2["counter"]]) == [2]
    fmu.freeFMUstate(state)
    fmu.terminate()
    fmu.freeInstance()
    assert not any(ln.startswith("FORBIDDEN") for ln in log_lines(log))


def test_types2_discard_in_fmpy_is_retried_in_step_failed(cfmu, tmp_path):
    """fmpy retries doStep after a plain Discard without restoring the FMU state; in
    state StepFailed the FMI 2 state machine allows no doStep, so the FMU refuses."""
    log = tmp_path / "d.log"
    with pytest.raises(FMICallException) as e:
        fmpy.simulate_fmu(str(cfmu("Types2")), stop_time=1.0, output_interval=H,
                          start_values={"discard_at": 0.25, "logfile": str(log)})
    assert e.value.status == fmi2Error
    lines = log_lines(log)
    discard = lines.index("fmi2DoStep Discard t=0.125 h=0.125")
    assert lines[discard + 1] == "fmi2GetBooleanStatus OK fmi2Terminated"  # fmpy asks, gets False
    assert lines[-1] == "FORBIDDEN fmi2DoStep StepFailed"  # ... and calls doStep again


def test_types2_error_state(unzipped, tmp_path):
    log = tmp_path / "e.log"
    fmu = started2(unzipped, log, {"error_at": 0.25})
    fmu.doStep(0.0, H)
    with pytest.raises(FMICallException) as e:
        fmu.doStep(H, H)
    assert e.value.status == fmi2Error
    assert fmu.getReal([VR2["y"]]) == [1.25]  # allowed after Error (values for debugging)
    for call in (lambda: fmu.doStep(H, H), fmu.terminate, lambda: fmu.getBooleanStatus(fmi2Terminated),
                 lambda: fmu.setReal([VR2["u"]], [1.0])):
        with pytest.raises(FMICallException):
            call()
    fmu.reset()  # allowed: back to Instantiated
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.doStep(0.0, H)
    fmu.terminate()
    fmu.freeInstance()
    forbidden = [ln for ln in log_lines(log) if ln.startswith("FORBIDDEN")]
    assert forbidden == ["FORBIDDEN fmi2DoStep Error", "FORBIDDEN fmi2Terminate Error",
                         "FORBIDDEN fmi2GetBooleanStatus Error", "FORBIDDEN fmi2SetReal Error"]
    assert log_lines(log)[-1] == "fmi2FreeInstance"


def test_types2_restore_after_error(unzipped, tmp_path):
    log = tmp_path / "r.log"
    fmu = started2(unzipped, log, {"error_at": 0.25})
    fmu.doStep(0.0, H)
    state = fmu.getFMUstate()
    with pytest.raises(FMICallException):
        fmu.doStep(H, H)
    fmu.setFMUstate(state)  # allowed in Error; restores StepComplete
    assert fmu.getInteger([VR2["counter"]]) == [1]
    fmu.freeFMUstate(state)
    fmu.terminate()
    fmu.freeInstance()


def test_types2_fatal_state(unzipped, tmp_path):
    log = tmp_path / "f.log"
    fmu = started2(unzipped, log, {"fatal_at": 0.125})
    with pytest.raises(FMICallException) as e:
        fmu.doStep(0.0, H)
    assert e.value.status == fmi2Fatal
    with pytest.raises(FMICallException):
        fmu.getReal([VR2["y"]])
    with pytest.raises(FMICallException):
        fmu.reset()
    fmu.freeInstance()
    assert log_lines(log)[-3:] == ["FORBIDDEN fmi2GetReal Fatal", "FORBIDDEN fmi2Reset Fatal",
                                   "FORBIDDEN fmi2FreeInstance Fatal"]


def test_types2_settable_per_state(unzipped, tmp_path):
    log = tmp_path / "s.log"
    fmu = slave2(unzipped)
    fmu.instantiate()
    fmu.setString([VR2["logfile"]], [str(log)])
    with pytest.raises(FMICallException):
        fmu.getReal([VR2["y"]])  # no fmi2GetXXX in Instantiated
    fmu.freeInstance()
    fmu = started2(unzipped, log)
    with pytest.raises(FMICallException):
        fmu.setReal([VR2["k"]], [1.0])  # a fixed parameter after initialization
    fmu.freeInstance()
    forbidden = [ln for ln in log_lines(log) if ln.startswith("FORBIDDEN")]
    assert forbidden == ["FORBIDDEN fmi2GetReal Instantiated",
                         f"FORBIDDEN fmi2SetReal StepComplete vr={VR2['k']}"]


def test_once2_refuses_a_second_instance(unzipped):
    a = slave2(unzipped, "Once2", "a")
    b = slave2(unzipped, "Once2", "b")
    a.instantiate()
    with pytest.raises(Exception, match="Failed to instantiate"):
        b.instantiate()
    a.freeInstance()
    b.instantiate()  # the first is gone: allowed again
    b.freeInstance()
    # Types2 can be instantiated twice
    c, d = slave2(unzipped, "Types2", "c"), slave2(unzipped, "Types2", "d")
    c.instantiate()
    d.instantiate()
    c.freeInstance()
    d.freeInstance()


# ---------------------------------------------------------------------------- FMI 3

BLOCK_OUT = {  # name -> output for the default parameter and the inputs set below
    "float32_out": np.float32(0.5) + np.float32(0.25),
    "float64_out": 0.75,
    "int8_out": -128,        # 1 + 127 wraps in Int8
    "uint8_out": 0,          # 1 + 255 wraps in UInt8
    "int16_out": 1 - 300,
    "uint16_out": 1 + 300,
    "int32_out": 1 - 2**31 + 1,
    "uint32_out": 1 + 2**32 - 2,
    "int64_out": 9007199254740993 - 2**62,
    "uint64_out": 9007199254740993 + 2**63,
    "boolean_out": False,    # true xor true
}
BLOCK_IN = {"float32_in": 0.25, "float64_in": 0.25, "int8_in": 127, "uint8_in": 255, "int16_in": -300,
            "uint16_in": 300, "int32_in": -(2**31) + 1, "uint32_in": 2**32 - 2, "int64_in": -(2**62),
            "uint64_in": 2**63, "boolean_in": True}


def test_types3_simulate_reference(cfmu):
    r = fmpy.simulate_fmu(str(cfmu("Types3")), stop_time=1.0, output_interval=H, start_values=BLOCK_IN,
                          logger=quiet_logger)
    assert list(r["time"]) == TIMES
    n = np.arange(STEPS + 1)
    for name, value in BLOCK_OUT.items():
        assert list(r[name]) == [value] * (STEPS + 1), name
    assert r["int64_out"].dtype == np.int64 and r["uint64_out"].dtype == np.uint64
    assert list(r["y"]) == [1.0 + 2.0 * t for t in TIMES]
    assert list(r["t_out"]) == TIMES
    assert list(r["counter"]) == list(r["counter_alias"]) == list(n)
    assert [int(x) for x in r["big_i64"]] == [2**62 + int(i) for i in n]  # exact beyond 2^53
    assert [int(x) for x in r["big_u64"]] == [2**63 + 2**62 + int(i) for i in n]
    assert list(r["toggle"]) == [i % 2 == 1 for i in n]
    assert r["vec_out"].tolist() == [[1.0 + i, 2.0 + 2 * i, 3.0 + 3 * i] for i in n]
    assert r["dyn_out"].tolist() == [[float(i), 1.0 + i] for i in n]
    # fmpy's result has neither String nor Binary columns
    assert "string_out" not in r.dtype.names and "bin_out" not in r.dtype.names


def test_types3_int64_binary_string_lowlevel(unzipped):
    fmu = slave3(unzipped)
    fmu.enterInitializationMode(startTime=0.0)
    fmu.setBinary([VR3["binary_in"]], [b"\xff\x00"])
    fmu.setString([VR3["string_in"]], ["def"])
    assert fmu.getBinary([VR3["binary_out"]]) == [b"\x01\x02\xff\x00"]
    assert fmu.getString([VR3["string_out"]]) == ["abcdef"]
    fmu.exitInitializationMode()
    for _ in range(3):
        t = fmu.getFloat64([VR3["time"]])[0]
        fmu.doStep(t, H)
    big = fmu.getInt64([VR3["big_i64"]])[0]
    assert big == 2**62 + 3 and float(big) != big
    assert fmu.getUInt64([VR3["big_u64"]]) == [2**63 + 2**62 + 3]
    assert fmu.getInt64([VR3["int64_par"]]) == [2**53 + 1]
    assert fmu.getBinary([VR3["bin_out"]]) == [b"\xde\xad\x03"]
    assert fmu.getFloat64([VR3["vec_out"]], nValues=3) == [4.0, 8.0, 12.0]
    fmu.terminate()
    fmu.freeInstance()


def test_types3_init_equation(unzipped):
    fmu = slave3(unzipped)
    fmu.enterInitializationMode(startTime=0.0)
    fmu.setFloat64([VR3["u"]], [2.5])
    assert fmu.getFloat64([VR3["init_out"]]) == [6.0]
    fmu.exitInitializationMode()
    fmu.setFloat64([VR3["u"]], [10.0])
    fmu.doStep(0.0, H)
    assert fmu.getFloat64([VR3["init_out"]]) == [6.0]
    fmu.terminate()
    fmu.freeInstance()


def test_types3_structural_parameter(unzipped):
    fmu = slave3(unzipped)
    fmu.enterConfigurationMode()
    fmu.setUInt64([VR3["n"]], [4])
    fmu.exitConfigurationMode()
    fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    fmu.doStep(0.0, H)
    assert fmu.getFloat64([VR3["dyn_out"]], nValues=4) == [1.0, 2.0, 3.0, 4.0]
    fmu.terminate()
    fmu.freeInstance()


def test_types3_call_log(cfmu, tmp_path):
    log = tmp_path / "calls3.log"
    fmpy.simulate_fmu(str(cfmu("Types3")), stop_time=0.5, output_interval=H,
                      start_values={"logfile": str(log)}, logger=quiet_logger)
    lines = log_lines(log)
    assert lines[0] == "fmi3InstantiateCoSimulation eventModeUsed=0 earlyReturnAllowed=0"
    assert [ln.split()[0] for ln in lines[-2:]] == ["fmi3Terminate", "fmi3FreeInstance"]
    assert sum(ln.startswith("fmi3DoStep OK") for ln in lines) == 4
    assert not any(ln.startswith("FORBIDDEN") for ln in lines)


@pytest.mark.parametrize("early", [False, True])
def test_types3_terminate_in_fmpy(cfmu, early):
    """fmpy: terminateSimulation ends the run after recording that step; with early return
    allowed, the FMU stops at terminate_at and fmpy records lastSuccessfulTime."""
    r = fmpy.simulate_fmu(str(cfmu("Types3")), stop_time=1.0, output_interval=H,
                          start_values={"terminate_at": 0.3}, output=["y", "counter"],
                          early_return_allowed=early, logger=quiet_logger)
    end = 0.3 if early else 0.375
    assert list(r["time"]) == [0.0, 0.125, 0.25, end]
    assert list(r["counter"]) == [0, 1, 2, 3]
    assert r["y"][-1] == 1.5 + 2.0 * (end - 0.25)


def test_types3_terminate_lowlevel(unzipped, tmp_path):
    log = tmp_path / "t3.log"
    fmu = started3(unzipped, log, {"terminate_at": 0.3}, earlyReturnAllowed=True)
    assert fmu.doStep(0.0, H) == (False, False, False, H)
    fmu.doStep(H, H)
    event, terminate, early, last = fmu.doStep(0.25, H)
    assert (event, terminate, early, last) == (False, True, True, 0.3)
    with pytest.raises(FMICallException):  # the FMU asked to stop
        fmu.doStep(0.3, H)
    fmu.freeInstance()
    line = ("fmi3DoStep OK t=0.25 h=0.125 terminateSimulation=1 earlyReturn=1"
            " lastSuccessfulTime=0.29999999999999999")
    assert line in log_lines(log)


def test_types3_discard(unzipped, cfmu, tmp_path):
    fmu = started3(unzipped, reals={"discard_at": 0.25})
    fmu.doStep(0.0, H)
    with pytest.raises(FMICallException) as e:
        fmu.doStep(H, H)
    assert e.value.status == fmi3Discard
    # FMI 3: Discard leaves the FMU in Step Mode, as before the call; the repeated step succeeds
    assert fmu.getInt32([VR3["counter"]]) == [1]
    fmu.doStep(H, H)
    assert fmu.getInt32([VR3["counter"]]) == [2]
    fmu.terminate()
    fmu.freeInstance()
    # fmpy does not handle an FMI 3 Discard: simulate_fmu raises
    with pytest.raises(FMICallException) as e:
        fmpy.simulate_fmu(str(cfmu("Types3")), stop_time=1.0, output_interval=H,
                          start_values={"discard_at": 0.25}, logger=quiet_logger)
    assert e.value.status == fmi3Discard


def test_types3_error_state(unzipped, tmp_path):
    log = tmp_path / "e3.log"
    fmu = started3(unzipped, log, {"error_at": 0.25})
    fmu.doStep(0.0, H)
    with pytest.raises(FMICallException) as e:
        fmu.doStep(H, H)
    assert e.value.status == fmi3Error
    assert fmu.getFloat64([VR3["y"]]) == [1.25]  # Terminated: getters allowed
    for call in (lambda: fmu.doStep(H, H), fmu.terminate, lambda: fmu.setFloat64([VR3["u"]], [1.0])):
        with pytest.raises(FMICallException):
            call()
    fmu.reset()
    fmu.freeInstance()
    forbidden = [ln for ln in log_lines(log) if ln.startswith("FORBIDDEN")]
    assert forbidden == ["FORBIDDEN fmi3DoStep Terminated(Error)",
                         "FORBIDDEN fmi3Terminate Terminated(Error)",
                         "FORBIDDEN fmi3SetFloat64 Terminated(Error)"]


def test_types3_get_after_set_in_step_mode(unzipped, tmp_path):
    log = tmp_path / "gs.log"
    fmu = started3(unzipped, log)
    fmu.setFloat64([VR3["x_cm"]], [1.0])
    with pytest.raises(FMICallException):
        fmu.getFloat64([VR3["x_mm"]])
    fmu.freeInstance()
    assert "FORBIDDEN fmi3GetFloat64 StepMode get after set without fmi3DoStep" in log_lines(log)


def test_types3_event_mode_refused(unzipped):
    with pytest.raises(Exception, match="Failed to instantiate"):
        slave3(unzipped, eventModeUsed=True)
