"""Every built FMU: validation, metadata, bit-identity with its core, several instances."""

from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

from orchestrator.export.fmi2 import build_all, slave_module
from orchestrator.export.models import CORES, all_cores

from .util import model_params

MODELS = model_params(all_cores())


@pytest.mark.parametrize("model", MODELS)
def test_fmu_validates_and_declares_metadata(fmu_dir, model):
    path = fmu_dir / f"{model}.fmu"
    assert validate_fmu(str(path)) == []
    with zipfile.ZipFile(path) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
        names = z.namelist()
    cs = root.find("CoSimulation")
    assert cs.get("needsExecutionTool") == "false" and cs.get("modelIdentifier") == model
    assert root.find("DefaultExperiment") is not None
    units = {u.get("name") for u in root.iter("Unit")}
    for sv in root.iter("ScalarVariable"):
        assert sv.get("description"), sv.get("name")
        real = sv.find("Real")
        if real is not None and real.get("unit"):
            assert real.get("unit") in units
    assert f"resources/{slave_module_name(model)}.py" in names
    assert f"binaries/linux64/{model}.so" in names


def slave_module_name(model: str) -> str:
    return slave_module(next(c for c in all_cores() if c.MODEL == model))


def test_identifiers_and_slave_scripts_are_unique():
    assert len(set(MODELS)) == len(MODELS)
    mods = [slave_module(c) for c in all_cores()]
    assert len(set(mods)) == len(mods)


def test_build_is_deterministic(tmp_path):
    a = build_all(tmp_path / "a")
    b = build_all(tmp_path / "b")
    for fa, fb in zip(a, b, strict=True):
        assert fa.read_bytes() == fb.read_bytes(), fa.name


@pytest.mark.parametrize("model", MODELS)
def test_fmpy_simulate_fmu_runs_it(fmu_dir, model):
    res = simulate_fmu(str(fmu_dir / f"{model}.fmu"), stop_time=0.5, step_size=0.001)
    assert len(res) == 501 and all(np.isfinite(res[n]).all() for n in res.dtype.names)


class Slave:
    """A raw fmpy instance with named access, stepped by hand."""

    def __init__(self, path, unzipdir, name, params=None):
        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.md = md
        self.s = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                           modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.s.instantiate()
        for k, v in (params or {}).items():
            setter = {bool: self.s.setBoolean, int: self.s.setInteger, float: self.s.setReal,
                      str: self.s.setString}[type(v)]
            setter([self.vr[k]], [v])
        self.s.setupExperiment(startTime=0.0)
        self.s.enterInitializationMode()
        self.s.exitInitializationMode()
        self.inputs = [v.name for v in md.modelVariables if v.causality == "input"]
        self.outputs = [v.name for v in md.modelVariables if v.causality == "output"]

    def run(self, u: np.ndarray, h: float) -> np.ndarray:
        """Same protocol as Core.simulate: set u_k, read y_k, step."""
        ivr = [self.vr[n] for n in self.inputs]
        ovr = [self.vr[n] for n in self.outputs]
        y = []
        for k in range(len(u)):
            if ivr:
                self.s.setReal(ivr, list(u[k]))
            y.append(self.s.getReal(ovr))
            self.s.doStep(k * h, h)
        y.append(self.s.getReal(ovr))
        return np.array(y)

    def free(self):
        self.s.terminate()
        self.s.freeInstance()


PARAMS = {"Frame": {"x0[2]": 0.003}, "Sensors": {"noise_drift": 1e-4, "seed": 5,
                                                 "differentiator_bandwidth": 30.0},
          "ActiveTendon": {"servo_bandwidth": 15.0}, "Butterworth6": {"order": 4},
          "GroundMotion": {"scale": 0.25}}


@pytest.mark.parametrize("core", CORES[:7], ids=lambda c: c.MODEL)
def test_fmu_outputs_are_bit_identical_to_the_core(fmu_dir, core):
    path = fmu_dir / f"{core.MODEL}.fmu"
    d = extract(str(path))
    rng = np.random.default_rng(0)
    params = PARAMS.get(core.MODEL, {})
    c = core(params)
    n_in = len(c.input_names)
    u = rng.standard_normal((400, max(n_in, 1)))[:, :n_in] * 1e-2
    fmu = Slave(path, d, "a", params)
    y_fmu = fmu.run(u if n_in else np.zeros((400, 0)), 0.001)
    fmu.free()
    y_core = c.simulate(u if n_in else np.zeros((400, 0)), 0.001)
    assert np.array_equal(y_fmu, y_core)


@pytest.mark.parametrize("model, pa, pb", [
    ("Frame", {"x0[1]": 0.01}, {"x0[1]": 0.02, "K[1,1]": 3.0e6}),
    ("Butterworth", {"cutoff": 5.0}, {"cutoff": 2.0, "order": 2}),
])
def test_two_instances_side_by_side(fmu_dir, model, pa, pb):
    path = fmu_dir / f"{model}.fmu"
    d = extract(str(path))
    a, b = Slave(path, d, "a", pa), Slave(path, d, "b", pb)
    core = next(c for c in CORES[:7] if c.MODEL == model)
    n_in = len(core().input_names)
    u = np.sin(np.arange(300) * 0.05)[:, None] * np.ones((1, n_in)) * 0.1
    # interleave the two instances step by step
    ivr_a = [a.vr[n] for n in a.inputs]
    ovr = [a.vr[n] for n in a.outputs]
    ya, yb = [], []
    for k in range(300):
        for s, y in ((a, ya), (b, yb)):
            s.s.setReal(ivr_a, list(u[k]))
            y.append(s.s.getReal(ovr))
            s.s.doStep(k * 0.001, 0.001)
    a.free()
    b.free()
    assert np.array_equal(np.array(ya), core(pa).simulate(u, 0.001)[:300])
    assert np.array_equal(np.array(yb), core(pb).simulate(u, 0.001)[:300])
    assert not np.array_equal(np.array(ya), np.array(yb))
