"""The ports' physical ranges (fmu_kit.ports.Port.min / max; docs/models.md, "Ranges"):
declared for every numeric parameter of every core, respected by everything the project
ships, written as FMI min / max in every modelDescription (checked by fmpy's reader and
validator, which compares each start value with them) and refused by the FMUs where a value
is set: the pythonfmu adapter and the native runtime. ``tests/test_hostile.py`` walks every
bound through ``mdof run --set``."""

from __future__ import annotations

import csv
import math
import subprocess
import sys
import zipfile

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from fmu_kit.fmi3_vars import fmi3_variables
from orchestrator import paths
from orchestrator.cosim import parameter_sets as ps
from orchestrator.cosim import scenario as sc
from orchestrator.cosim.resolve import out_of_range
from orchestrator.export import fmi2, fmi3
from orchestrator.export.models import all_cores, core_by_model
from orchestrator.sweep import file as sweep_file

#: parameters with no physical range, and why
UNBOUNDED = {("Delay", "y0"): "a signal value of any unit (the delay line's output before it fills)"}


def test_every_numeric_parameter_has_a_range_and_its_default_is_in_it():
    for core in all_cores():
        for p in core.ports():
            if p.causality != "parameter" or p.type not in ("Real", "Integer"):
                continue
            assert p.bounded or (core.MODEL, p.name) in UNBOUNDED, (core.MODEL, p.name)
            assert p.range_error(p.start) is None, (core.MODEL, p.name, p.start)
            if p.min is not None and p.max is not None:
                assert p.min < p.max, (core.MODEL, p.name)


def test_a_core_refuses_a_value_outside_its_range_naming_it():
    tendon = core_by_model("ActiveTendon")
    with pytest.raises(ValueError, match=r"^piston_area = 1e-30 is outside its range "
                                         r"\[1e-05, 1\] m2$"):
        tendon({"actuator": "hydraulic", "piston_area": 1e-30})
    nonlinear = core_by_model("NonlinearFrame")
    with pytest.raises(ValueError, match=r"^steel02_R0 = -1.0 is outside its range \[1, 30\]$"):
        nonlinear({"steel02_R0": -1.0})  # before: "Newton did not converge" in the child
    with pytest.raises(ValueError, match=r"boucwen_gamma = 0.75 is outside"):
        nonlinear({"boucwen_gamma": 0.75})  # beta < gamma: outside Bouc-Wen's class I
    with pytest.raises(ValueError, match=r"servo_gain = nan is outside"):
        tendon({"servo_gain": math.nan})


def _shipped_scenarios() -> list[sc.Scenario]:
    return [sc.load(name, []) for name in sc.list_scenarios()]


def test_every_shipped_scenario_sweep_and_parameter_set_is_in_range():
    """The bounds admit everything the project ships: scenarios, every point of every sweep,
    the parameter sets (applied to the components they name) and the calibration targets."""
    for s in _shipped_scenarios():
        assert out_of_range(s) == [], s.name
    for name in sweep_file.list_sweeps():
        for point in sweep_file.load(name).points:
            s = sc.load(point.scenario, list(point.overrides))
            assert out_of_range(s) == [], (name, point.index)
    comps = {c.MODEL: c for c in all_cores()}
    for set_name in ps.list_parameter_sets():
        data = ps.read_set(set_name)
        models = {s.components[c].fmu for s in _shipped_scenarios() for c in data["apply_to"]
                  if c in s.components}
        assert models, set_name
        for model in models:
            ports = {p.name: p for p in comps[model].ports()}
            for k, v in data["values"].items():
                assert ports[k].range_error(v) is None, (set_name, k, v)
    for f in (paths.PACKAGE / "study" / "targets").glob("*.csv"):
        rows = [r for r in csv.reader(line for line in f.read_text().splitlines()
                                      if not line.startswith("#"))][1:]
        for var, _metric, value, _weight in rows:
            comp, port = var.split(".", 1)
            model = {c: s.components[c].fmu for s in _shipped_scenarios()
                     for c in s.components}[comp]
            p = {q.name: q for q in comps[model].ports()}[port]
            assert p.range_error(float(value)) is None, (f.name, var)


def _read_md(tmp_path, xml: bytes):
    (tmp_path / "modelDescription.xml").write_bytes(xml)
    return read_model_description(str(tmp_path / "modelDescription.xml"), validate=True)


@pytest.mark.parametrize("core", all_cores(), ids=lambda c: c.MODEL)
def test_model_descriptions_carry_the_ranges(tmp_path, core):
    """FMI 2 (scalar by scalar) and FMI 3 (an array's loosest element range) min / max, read
    back by fmpy with its validation, and every start value inside them (fmpy 0.3's validation
    does not compare them: checked here)."""
    md2 = _read_md(tmp_path, fmi2.model_description(core, "{x}"))
    ports = {p.name: p for p in core.ports()}
    for v in md2.modelVariables:
        p = ports[v.name]
        want = [None if e is None else float(e) for e in (p.min, p.max)]
        got = [None if e is None else float(e) for e in (v.min, v.max)]
        assert got == want, v.name
        _start_inside(v)
    md3 = _read_md(tmp_path, fmi3.model_description3(core, "{x}"))
    by_name = {v.name: v for v in md3.modelVariables}
    for var in fmi3_variables(core.ports()):
        mins = [p.min for p in var.ports]
        v = by_name[var.name]
        want = None if None in mins else float(min(mins))
        assert (None if v.min is None else float(v.min)) == want, var.name
        _start_inside(v)


def _start_inside(v) -> None:
    if v.start is None or v.type not in ("Real", "Integer", "Float64", "Int32"):
        return
    for x in str(v.start).split():
        assert v.min is None or float(v.min) <= float(x), (v.name, x, v.min)
        assert v.max is None or float(x) <= float(v.max), (v.name, x, v.max)


@pytest.mark.parametrize("fmi3_build", [False, True], ids=["fmi2", "fmi3"])
def test_pythonfmu_fmus_refuse_a_parameter_outside_its_range_at_the_set(private_fmu_dir,
                                                                        fmi3_build):
    """The master (which does not check ranges itself) sets a parameter outside its range on
    the pythonfmu FMU: fmi2SetReal / fmi3SetFloat64 fails with fmi2Error / fmi3Error (the
    shim's answer; pythonfmu's own would be Fatal, after which the instance is unusable) and
    one line naming the parameter, its value and its range."""
    import orchestrator
    from orchestrator.cosim.resolve import as_fmi3
    from orchestrator.errors import MdofError

    s = sc.load("lqr-3modes-35ms", ["tendon.piston_area=1e-30", "experiment.stop=0.01"])
    with pytest.raises(MdofError) as exc:
        orchestrator.run(as_fmi3(s) if fmi3_build else s)
    msg = str(exc.value)
    assert "\n" not in msg and msg.endswith(
        "failed: [error] ActiveTendon: piston_area = 1e-30 is outside its range [1e-05, 1] m2"
    ), msg


def test_native_fmu_refuses_a_parameter_outside_its_range_at_set_real(tmp_path, monkeypatch,
                                                                         capfd):
    """The native runtime: fmi2SetReal returns fmi2Error (3) with one line naming the
    parameter, its value and its range (the description file's min / max)."""
    from orchestrator.export import native

    if "linux64" not in native.compilers():
        pytest.skip("no C compiler")
    linux = {k: v for k, v in native.compilers().items() if k == "linux64"}
    monkeypatch.setattr(native, "compilers", lambda: linux)  # this test needs linux64 only
    core = core_by_model("ActiveTendon")
    out2, out3 = native.build_native(native.make_export(core), tmp_path / "ActiveTendon.fmu",
                                     tmp_path / "fmi3" / "ActiveTendon.fmu")
    assert validate_fmu(str(out2)) == [] and validate_fmu(str(out3)) == []
    with zipfile.ZipFile(out2) as z:
        text = z.read("resources/description.txt").decode()
    assert "port \"piston_area\"" in text
    # driven by fmpy in a process of its own (fmpy's default logger prints the messages)
    out = subprocess.run([sys.executable, "-c", DRIVE, str(out2), str(tmp_path / "x"), str(out3),
                          str(tmp_path / "x3")],
                         capture_output=True, text=True, timeout=120, check=True).stdout
    lines = out.splitlines()
    assert [line for line in lines if not line.startswith("[")] == [
        "refused 3", "refused 3", "taken", "fmi3 refused 3"], out
    msgs = [line for line in lines if "outside" in line]
    assert msgs == ["[ERROR] ActiveTendon: servo_gain = 100000.00000000001 is outside its range "
                    "[1, 100000]", "[ERROR] ActiveTendon: leakage = nan is outside its range "
                    "[0, 1e-09]", "[ERROR] ActiveTendon: piston_area = 0 is outside its range "
                    "[1e-05, 1]"], out


DRIVE = """
import math, sys
import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
md = read_model_description(sys.argv[1])
vr = {v.name: v.valueReference for v in md.modelVariables}
s = FMU2Slave(guid=md.guid, unzipDirectory=extract(sys.argv[1], sys.argv[2]),
              modelIdentifier="ActiveTendon", instanceName="t")
s.instantiate(loggingOn=True)
for name, value in (("servo_gain", np.nextafter(1e5, np.inf)), ("leakage", math.nan)):
    try:
        s.setReal([vr[name]], [value])
        print("taken")
    except FMICallException as exc:
        print("refused", exc.status, flush=True)
s.setReal([vr["servo_gain"]], [1e5])  # the end itself is inside
print("taken", flush=True)
from fmpy.fmi3 import FMU3Slave
md = read_model_description(sys.argv[3])
vr = {v.name: v.valueReference for v in md.modelVariables}
s = FMU3Slave(guid=md.instantiationToken, unzipDirectory=extract(sys.argv[3], sys.argv[4]),
              modelIdentifier="ActiveTendon", instanceName="t")
s.instantiate(loggingOn=True)
try:
    s.setFloat64([vr["piston_area"]], [0.0])
except FMICallException as exc:
    print("fmi3 refused", exc.status, flush=True)
"""


def test_a_port_declares_a_consistent_range():
    from fmu_kit.ports import Port

    with pytest.raises(ValueError, match="min 1.0 is not below max 0.5"):
        Port("x", "parameter", "", "d", 0.7, min=1.0, max=0.5)
    with pytest.raises(ValueError, match=r"its start x = 0.0 is outside its range \[1, inf\)"):
        Port("x", "parameter", "", "d", 0.0, min=1.0)
    with pytest.raises(ValueError, match="a String has no range"):
        Port("x", "parameter", "", "d", "a", type="String", min=0.0)
    assert Port("n", "parameter", "", "d", 3, type="Integer", min=1, max=10).range_error(11) \
        == "n = 11 is outside its range [1, 10]"
