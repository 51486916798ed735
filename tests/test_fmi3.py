"""FMI 3.0 builds of every core: validation, arrays and units, fmpy, a C FMI 3 host, the master.

References: the cores themselves (the FMU must give exactly what the core computes), the FMI 2
build run by the same master (bit-identical results), and the port declarations.
"""

from __future__ import annotations

import ctypes
import os
import platform
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
import pythonfmu3
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from fmu_kit.fmi3_vars import element_names, fmi3_variables
from orchestrator.cosim import scenario as sc
from orchestrator.cosim.master import run
from orchestrator.cosim.resolve import as_fmi3
from orchestrator.errors import MdofError
from orchestrator.export import shim as cshim
from orchestrator.export.fmi3 import build_fmu3, slave_module3
from orchestrator.export.models import all_cores
from orchestrator.host.archive import load as load_archive
from orchestrator.host.fmi3 import Instance3
from structure_fmu.structure import K_SI

from .util import clean_env, model_params

CORES = all_cores()
MODELS = model_params(CORES)
HOST_SRC = Path(__file__).parent / "c_host3" / "fmi3_host.c"
STEPS, H = 1000, 0.001


pytestmark = pytest.mark.usefixtures("private_fmu_dir")


@pytest.fixture(scope="module")
def fmu3_dir(private_fmu_dir) -> Path:
    """Every FMI 3 FMU, built once for this module (conftest.private_fmu_dir)."""
    return private_fmu_dir / "fmi3"


@pytest.mark.parametrize("model", MODELS)
def test_fmi3_fmu_validates(fmu3_dir, model):
    path = fmu3_dir / f"{model}.fmu"
    assert read_model_description(str(path)).fmiVersion == "3.0"
    assert validate_fmu(str(path)) == []


def test_validation_is_not_vacuous(fmu3_dir, tmp_path):
    """fmpy's validator rejects an FMI 3 modelDescription with an undefined unit."""
    src = fmu3_dir / "Frame.fmu"
    bad = tmp_path / "Frame.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(bad, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'unit="N/m"', b'unit="furlong"')
            zout.writestr(item, data)
    assert validate_fmu(str(bad)) != []


def test_arrays_units_and_dependencies_come_from_the_ports(fmu3_dir):
    with zipfile.ZipFile(fmu3_dir / "Frame.fmu") as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
        names = z.namelist()
    mv = {v.get("name"): v for v in root.find("ModelVariables")}
    assert mv["time"].get("causality") == "independent" and mv["time"].get("valueReference") == "0"
    dims = {n: [int(d.get("start")) for d in v.findall("Dimension")] for n, v in mv.items()}
    assert dims["x"] == [3] and dims["F"] == [3] and dims["K"] == [3, 3] and dims["ag"] == []
    k = np.array([float(s) for s in mv["K"].get("start").split()])
    assert np.array_equal(k, K_SI.ravel())  # row-major, exact
    assert mv["K"].get("unit") == "N/m" and mv["x"].get("unit") == "m"
    assert mv["K"].get("description") == "Stiffness matrix, entry (i,j)"
    units = {u.get("name") for u in root.iter("Unit")}
    assert {v.get("unit") for v in mv.values() if v.get("unit")} <= units
    deps = {o.get("valueReference"): o.get("dependencies") for o in root.find("ModelStructure")
            if o.tag == "Output"}
    assert deps[mv["a"].get("valueReference")] == mv["F"].get("valueReference")  # a = M^-1 (F - ...)
    assert deps[mv["x"].get("valueReference")] == ""
    assert f"resources/{slave_module3(CORES[1])}.py" in names
    assert "binaries/x86_64-linux/Frame.so" in names and "binaries/x86_64-windows/Frame.dll" in names
    # the same scalar names as the FMI 2 build, element by element
    for core in CORES:
        flat = [n for v in fmi3_variables(core.ports()) for n in element_names(v.name, v.shape)]
        assert flat == [p.name for p in core.ports()], core.MODEL


def test_build3_is_deterministic(tmp_path):
    core = CORES[1]
    a = build_fmu3(core, tmp_path / "a").read_bytes()
    b = build_fmu3(core, tmp_path / "b").read_bytes()
    assert a == b


@pytest.mark.parametrize("model", MODELS)
def test_fmpy_simulate_fmu_runs_fmi3(fmu3_dir, model):
    res = simulate_fmu(str(fmu3_dir / f"{model}.fmu"), stop_time=0.2, step_size=0.001)
    assert len(res) == 201 and all(np.isfinite(res[n]).all() for n in res.dtype.names)


def _amplitude(unit: str) -> float:
    return {"m": 1e-3, "m/s": 1e-2, "m/s2": 1.0, "N": 100.0}.get(unit, 1e-3)


def _reference(core_cls, amps: np.ndarray, scale: float) -> np.ndarray:
    """The core alone, stepped exactly as the C host steps the FMU."""
    core = core_cls()
    i = np.arange(1, len(amps) + 1)
    y = np.zeros(len(core.output_names))
    for k in range(STEPS):
        u = scale * amps * np.sin(0.05 * (k + 1) * i)
        core.step(k * H, H, u)
        y = core.outputs(u)
    return y


@pytest.fixture(scope="module")
def c_host3(tmp_path_factory) -> Path:
    """tests/c_host3/fmi3_host.c compiled with gcc (FMI 3 headers from fmpy)."""
    exe = tmp_path_factory.mktemp("host3") / "fmi3_host"
    inc = Path(fmpy.__file__).parent / "c-code"
    subprocess.run(["gcc", "-O1", "-std=gnu11", "-Wall", "-Werror", "-I", str(inc), "-o", str(exe),
                    str(HOST_SRC), "-ldl", "-lm"], check=True)
    return exe


#: a host without Python: no LD_PRELOAD, no PYTHON* variables (the FMI 3 shim loads libpython);
#: this process's OPENBLAS_* kept, so the FMU's numpy picks the master's BLAS kernel
CLEAN_ENV = clean_env()


def _master_run(path: Path, in_names: list[str], amps: list[float], out_names: list[str]
                ) -> dict[str, np.ndarray]:
    """The same FMU, the same input sequences, two instances stepped by our master's FMI 3
    instance class (orchestrator.host.fmi3.Instance3, its hot-path calls), in this process."""
    arch = load_archive(path)
    insts = {n: Instance3(f"master_{n}", arch) for n in ("a", "b")}
    out = {}
    try:
        for inst in insts.values():
            inst.enter_initialization(0.0)
            inst.exit_initialization()
        for n, inst in insts.items():
            scale = 1.0 if n == "a" else -0.5
            ivr = (ctypes.c_uint32 * max(len(in_names), 1))(*[inst.vars[x].vr for x in in_names])
            ovr = (ctypes.c_uint32 * len(out_names))(*[inst.vars[x].vr for x in out_names])
            u, y = (ctypes.c_double * max(len(in_names), 1))(), (ctypes.c_double * len(out_names))()
            i = np.arange(1, len(in_names) + 1)
            for k in range(STEPS):
                if in_names:
                    u[:len(in_names)] = list(scale * np.array(amps) * np.sin(0.05 * (k + 1) * i))
                    assert inst.set_real(inst.c, ivr, len(in_names), u) == 0
                assert inst.do_step(inst.c, k * H, H) == 0
                assert inst.get_real(inst.c, ovr, len(out_names), y) == 0
            out[n] = np.array(y[:])
    finally:
        for inst in insts.values():
            inst.free()
    return out


@pytest.mark.parametrize("model", model_params(CORES, state=True))
def test_c_fmi3_host_without_python_runs_two_instances_and_restores_state(
        fmu3_dir, c_host3, tmp_path, model):
    """The gcc-built FMI 3 host, under env -i PATH=/usr/bin:/bin (no libpython preloaded: the
    FMU's C shim loads and starts Python), runs every FMI 3 FMU: its outputs equal our master's
    run of the same FMU bit for bit, and the core stepped directly in Python."""
    core = next(c for c in CORES if c.MODEL == model)
    path = fmu3_dir / f"{model}.fmu"
    md = read_model_description(str(path))
    unzip = extract(str(path), unzipdir=str(tmp_path / "fmu"))
    ports = {p.name: p for p in core.ports()}
    in_vrs, amps, out_vrs, in_names, out_names = [], [], [], [], []
    for v in fmi3_variables(core.ports()):
        names = element_names(v.name, v.shape)
        if v.first.causality == "input" and v.first.type == "Real":
            in_vrs += [v.vr] * v.size
            in_names += names
            amps += [_amplitude(ports[n].unit) for n in names]
        elif v.first.causality == "output" and v.first.type == "Real":
            out_vrs.append(v.vr)
            out_names += names
    lst = lambda xs: ",".join(map(str, xs)) or "-"  # noqa: E731
    proc = subprocess.run(
        [str(c_host3), str(Path(unzip, "binaries", "x86_64-linux", f"{model}.so")),
         str(Path(unzip, "resources")), md.guid, str(STEPS), repr(H), lst(in_vrs), lst(amps),
         lst(out_vrs), str(len(out_names))],
        env=CLEAN_ENV, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = dict(line.split(" ", 1) for line in proc.stdout.strip().splitlines())
    master = _master_run(path, in_names, amps, out_names)
    for inst, scale in (("a", 1.0), ("b", -0.5)):
        got = np.array(lines[inst].split(), dtype=float)
        assert np.array_equal(got, master[inst]), (inst, got, master[inst])
        ref = _reference(core, np.array(amps), scale)
        assert got.shape == ref.shape
        assert np.allclose(got, ref, rtol=1e-12, atol=1e-300), (inst, got, ref)
    if model in ("Frame", "GroundMotion"):
        assert np.abs(master["a"]).max() > 0  # the comparison is not vacuous


def test_fmi3_shim_names_a_moved_python(fmu3_dir, c_host3, tmp_path):
    """A wrong libpython in resources/mdof_python.txt: fmi3InstantiateCoSimulation returns
    NULL, and the message, logged through the host's callback, names the path."""
    path = fmu3_dir / "Frame.fmu"
    md = read_model_description(str(path))
    unzip = Path(extract(str(path), unzipdir=str(tmp_path / "fmu")))
    cfg = unzip / cshim.CONFIG
    cfg.write_text(re.sub(r"(?m)^libpython = .*$", "libpython = /nonexistent/libpython.so",
                          cfg.read_text()))
    proc = subprocess.run(
        [str(c_host3), str(unzip / "binaries" / "x86_64-linux" / "Frame.so"),
         str(unzip / "resources"), md.guid, "1", repr(H), "-", "-", "8", "3"],
        env=CLEAN_ENV, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 5, (proc.returncode, proc.stderr)
    assert "logStatusFatal" in proc.stderr and "/nonexistent/libpython.so" in proc.stderr
    assert f"needs Python {platform.python_version()}" in proc.stderr


def test_fmi3_shim_links_no_python_and_compiles_warning_free(tmp_path, fmu3_dir):
    """Both shims compile with -Werror under the build's flags (C99, -Wall -Wextra
    -pedantic); the FMI 3 one links no Python, exports every fmi3 function pythonfmu3 does, and
    is the binary of every FMI 3 FMU, with pythonfmu3's library and the Python it needs."""
    inc = [a for i in cshim._includes() for a in ("-I", i)]
    for src in cshim.SOURCES.values():
        subprocess.run(["gcc", *cshim.FLAGS, "-Werror", *inc, "-o", str(tmp_path / "s.so"),
                        str(src), *cshim.LIBS], check=True, capture_output=True)
    lib, why = cshim.shim_library(3)
    assert lib is not None, why
    nm = lambda f, *o: subprocess.run(["nm", "-D", *o, str(f)], capture_output=True,  # noqa: E731
                                      text=True, check=True).stdout
    undefined = nm(lib, "--undefined-only")
    assert "fmi3" not in undefined and not re.search(r"\bPy", undefined), undefined
    theirs = Path(pythonfmu3.__file__).parent / "resources" / "binaries" / "x86_64-linux"
    want = set(re.findall(r"\b(fmi3\w+)", nm(next(theirs.glob("*.so")), "--defined-only")))
    assert len(want) > 70 and want == set(re.findall(r"\b(fmi3\w+)", nm(lib, "--defined-only")))
    with zipfile.ZipFile(fmu3_dir / "Frame.fmu") as z:
        assert z.read("binaries/x86_64-linux/Frame.so") == lib.read_bytes()
        assert z.read(f"binaries/x86_64-linux/{cshim.PYTHONFMU3_LIB}") == \
            next(theirs.glob("*.so")).read_bytes()
        text = z.read(cshim.CONFIG).decode()
    assert f"python = {platform.python_version()}" in text


def test_fmi3_fmus_free_and_exit_cleanly_in_python(fmu3_dir):
    """pythonfmu3 in a Python process: many instances, free, exit 0 (no exit-time crash)."""
    code = (
        "import sys\n"
        "from fmpy import extract, read_model_description\n"
        "from fmpy.fmi3 import FMU3Slave\n"
        "p = sys.argv[1]\n"
        "md = read_model_description(p); d = extract(p)\n"
        "for i in range(6):\n"
        "    s = FMU3Slave(guid=md.guid, unzipDirectory=d, modelIdentifier='Frame', "
        "instanceName=f'i{i}')\n"
        "    s.instantiate(); s.enterInitializationMode(); s.exitInitializationMode()\n"
        "    s.setFloat64([6], [1.0]); s.doStep(0.0, 0.001)\n"
        "    assert s.getFloat64([8], 3)[0] != 0.0\n"
        "    s.terminate(); s.freeInstance()\n"
        "print('done')\n")
    proc = subprocess.run([sys.executable, "-c", code, str(fmu3_dir / "Frame.fmu")],
                          capture_output=True, text=True, timeout=120,
                          env={**os.environ, "PYTHONFAULTHANDLER": "1"})
    assert proc.returncode == 0 and proc.stdout.strip() == "done", proc.stderr[-2000:]


@pytest.mark.parametrize("name, stop", [("uncontrolled", 10.0), ("lqr-3modes-35ms", 3.0)])
def test_master_gives_the_same_results_with_fmi3(name, stop):
    """Our master on FMI 3 FMUs = on FMI 2 FMUs, bit for bit (arrays mapped to elements)."""
    s2 = sc.load(name, [f"experiment.stop={stop}"])
    s3 = as_fmi3(s2)
    assert all(c.fmu.startswith("fmi3:") for c in s3.components.values())
    r2, r3 = run(s2), run(s3)
    assert r2.message is None and r3.message is None
    d2, d3 = r2.frame(), r3.frame()
    assert list(d2.columns) == list(d3.columns) and len(d2) == round(stop / 0.001) + 1
    assert np.array_equal(d2.values, d3.values)
    assert r3.peak("frame.x[3]") > 1e-3  # the frame moves: the comparison is not vacuous
    guids = {n: f["guid"] for n, f in r3.fmus.items()}
    assert guids != {n: f["guid"] for n, f in r2.fmus.items()}


def test_master_refuses_a_nonzero_start_with_pythonfmu3_fmus():
    """pythonfmu3 drops fmi3EnterInitializationMode's startTime: said, not silently wrong."""
    s = as_fmi3(sc.load("uncontrolled", ["experiment.start=1", "experiment.stop=1.01"]))
    with pytest.raises(MdofError, match="experiment.start must be 0 .*pythonfmu3"):
        run(s)
