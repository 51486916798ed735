"""Every built FMU in hosts without Python: a gcc-compiled C FMI 2 host, and libcosim.

The C host (tests/c_host/fmi2_host.c) links no Python and runs in a clean environment
(``env -i PATH=/usr/bin:/bin`` and this process's ``OPENBLAS_*``, so that both pick one BLAS
kernel). Its results must equal those of the Python host (fmpy, in this process) for the same
input sequences, bit for bit up to float formatting; the Frame's two
instances must also obey superposition (the frame is linear and starts at rest). How the FMUs
get there: docs/hosts.md.
"""

from __future__ import annotations

import dataclasses
import platform
import re
import shutil
import subprocess
import sys
from pathlib import Path

import fmpy
import numpy as np
import pytest

from orchestrator.export import shim as cshim
from orchestrator.export.models import all_cores

from .fmi2_drive import SCALES, input_value, python_host_run, spec
from .util import clean_env_argv, runnable_models

HOST_SRC = Path(__file__).parent / "c_host" / "fmi2_host.c"
STEPS, H = 1000, 1e-3
CLEAN_ENV = clean_env_argv()
MODELS = runnable_models(all_cores())
#: real parameters set before initialization (a non-zero gain; sensor noise, which must
#: reproduce from its seed in both hosts)
PARAMS = {"VelocityFeedback": {"g[1]": 0.02, "g[2]": -0.01}, "Sensors": {"noise_drift": 1e-5}}


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    """fmi2_host compiled with gcc into a temporary folder."""
    exe = tmp_path_factory.mktemp("c_host") / "fmi2_host"
    cc = shutil.which("gcc") or shutil.which("cc")
    assert cc, "no C compiler"
    subprocess.run([cc, "-O1", "-Wall", "-Werror", "-o", str(exe), str(HOST_SRC), "-I",
                    str(Path(fmpy.__file__).parent / "c-code"), "-ldl", "-lpthread", "-lm"],
                   check=True)
    return exe


@pytest.fixture(scope="module")
def specs(fmu_dir, tmp_path_factory):
    """Every built FMU, extracted."""
    root = tmp_path_factory.mktemp("extracted")
    return {m: spec(fmu_dir / f"{m}.fmu", root / m, PARAMS.get(m)) for m in MODELS}


def run_host(host: Path, mode: str, specs_, steps: int = STEPS, env=CLEAN_ENV):
    args = [*env, str(host), mode, str(steps), repr(H)]
    for s in specs_:
        args += s.host_args()
    return subprocess.run(args, capture_output=True, text=True, timeout=300)


def parse(stdout: str) -> dict[tuple[str, str], dict[int, float]]:
    out = {}
    for line in stdout.splitlines():
        model, inst, *vals = line.split()
        out[model, inst] = {int(k): float(v) for k, v in (x.split("=") for x in vals)}
    return out


def test_every_fmu_runs_in_a_c_host_without_python(host, specs):
    """All FMUs in one C process (two instances each, instance b on its own thread), then the
    Frame once more after its library was dlclosed."""
    again = dataclasses.replace(specs["Frame"], name="Frame-again")
    proc = run_host(host, "threads", [*specs.values(), again])
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = parse(proc.stdout)
    assert {m for m, _ in got} == {*MODELS, again.name}
    for m, s in specs.items():
        ref = python_host_run(s, STEPS, H)
        for inst in SCALES:
            for name in (m, again.name) if m == "Frame" else (m,):
                c_vals = [got[name, inst][vr] for vr in s.outputs]
                np.testing.assert_allclose(c_vals, ref[inst], rtol=1e-15, atol=0,
                                           err_msg=f"{name} instance {inst}")
        assert any(v != 0.0 for inst in SCALES for v in ref[inst]), f"{m}: outputs all zero"


def test_frame_alone_serial_superposition(host, specs):
    """Frame alone (the shim starts Python), instances interleaved on one thread."""
    s = specs["Frame"]
    proc = run_host(host, "serial", [s])
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = parse(proc.stdout)
    a = np.array([got["Frame", "a"][vr] for vr in s.outputs])
    b = np.array([got["Frame", "b"][vr] for vr in s.outputs])
    # linear, at rest at t = 0, inputs of b = -0.5 x inputs of a -> outputs too
    np.testing.assert_allclose(b, -0.5 * a, rtol=1e-9, atol=1e-12 * np.abs(a).max())
    assert np.abs(a).max() > 0
    assert input_value(1.0, 1.0, 0, 0) == np.sin(0.05)  # the input formula the host uses


@pytest.mark.parametrize("key, value, expected", [
    ("libpython", "/nonexistent/libpython.so",
     [f"needs Python {platform.python_version()}", "/nonexistent/libpython.so"]),
    ("executable", "/moved/venv/bin/python3",
     ["/moved/venv/bin/python3 not found", "resources/mdof_python.txt"]),
])
def test_a_wrong_python_path_is_named_not_a_crash(host, specs, tmp_path, key, value, expected):
    """A wrong path in resources/mdof_python.txt (a moved build environment): fmi2Instantiate
    returns NULL, and the message names the path and how to repoint it."""
    d = tmp_path / "Frame"
    shutil.copytree(specs["Frame"].dir, d)
    cfg = d / cshim.CONFIG
    cfg.write_text(re.sub(rf"(?m)^{key} = .*$", f"{key} = {value}", cfg.read_text()))
    s = dataclasses.replace(specs["Frame"], dir=d)
    proc = run_host(host, "serial", [s], steps=1)
    assert proc.returncode == 6, (proc.returncode, proc.stderr)
    for fragment in expected:
        assert fragment in proc.stderr


def test_fmus_state_the_python_they_need(specs):
    needs = cshim.python_needs()
    assert needs is not None
    for m, s in specs.items():
        text = (s.dir / cshim.CONFIG).read_text()
        keys = dict(re.findall(r"(?m)^(\w+) = (.*)$", text))
        assert keys["python"] == platform.python_version(), m
        assert keys["executable"] == needs.executable, m
        assert Path(keys["executable"]).parent == Path(sys.executable).absolute().parent, m
        assert Path(keys["libpython"]).is_file(), m
        assert (s.dir / "binaries" / "linux64" / cshim.PYTHONFMU_LIB).is_file(), m


def test_shim_links_no_python_and_compiles_deterministically(tmp_path, monkeypatch):
    libs = []
    for sub in ("a", "b"):
        monkeypatch.setenv("MDOF_CACHE_DIR", str(tmp_path / sub))
        cshim.shim_library.cache_clear()
        lib, why = cshim.shim_library()
        assert lib is not None, why
        assert str(lib).startswith(str(tmp_path / sub))
        libs.append(lib.read_bytes())
        lib3, why = cshim.shim_library(3)  # the FMI 3 shim too (tests/test_fmi3.py runs it)
        assert lib3 is not None, why
        libs.append(lib3.read_bytes())
    cshim.shim_library.cache_clear()
    assert libs[0] == libs[2] and libs[1] == libs[3] and libs[0] != libs[1]
    nm = subprocess.run(["nm", "-D", "--undefined-only", str(lib)], capture_output=True,
                        text=True, check=True).stdout
    assert "fmi2" not in nm and not re.search(r"\bPy", nm), nm
    exported = subprocess.run(["nm", "-D", "--defined-only", str(lib)], capture_output=True,
                              text=True, check=True).stdout.split()
    assert {"fmi2Instantiate", "fmi2DoStep", "fmi2GetFMUstate", "fmi2SerializeFMUstate"} <= \
        set(exported)


# ---- libcosim ----------------------------------------------------------------------------


def test_every_fmu_runs_in_libcosim(specs, fmu_dir):
    """Two instances of every FMU in libcosim (its own worker threads), inputs overridden per
    step; the outputs equal the fmpy run of the same sequence."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    steps = 300
    ex = CosimExecution.from_step_size(step_size=int(round(H * 1e9)))
    manip = CosimManipulator.create_override()
    obs = CosimObserver.create_last_value()
    assert ex.add_manipulator(manip) and ex.add_observer(obs)
    index = {}
    for m in MODELS:
        for inst in SCALES:
            slave = CosimLocalSlave(fmu_path=str(fmu_dir / f"{m}.fmu"), instance_name=f"{m}_{inst}")
            index[m, inst] = ex.add_local_slave(local_slave=slave)
            assert index[m, inst] >= 0, f"libcosim could not load {m}"
            for vr, v in specs[m].params.items():
                assert ex.real_initial_value(index[m, inst], vr, v)
    for k in range(steps):
        for (m, inst), idx in index.items():
            s = specs[m]
            if s.inputs:
                vals = [input_value(SCALES[inst], a, k, i) for i, a in enumerate(s.amps)]
                assert manip.slave_real_values(idx, s.inputs, vals)
        assert ex.step()
    for m in MODELS:
        ref = python_host_run(specs[m], steps, H)
        for inst in SCALES:
            got = obs.last_real_values(index[m, inst], specs[m].outputs)
            np.testing.assert_allclose(got, ref[inst], rtol=1e-9, atol=1e-300,
                                       err_msg=f"libcosim {m} instance {inst}")

