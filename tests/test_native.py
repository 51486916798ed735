"""The native FMUs (``mdof build --native``, docs/native.md) against their pythonfmu twins.

* every shipped scenario, and overrides covering every element, run with native FMUs equals
  the pythonfmu run within 1e-9 of each signal's peak (runs shortened; one full record);
* a parameter the runtime cannot apply is refused with the re-export command;
* foreign hosts: a gcc-built C host (FMI 2 and 3, two instances, FMU state, no libpython, a
  clean environment, from another folder), fmpy.simulate_fmu and libcosim; win64 under wine;
* the sources alone reproduce the shipped reference result; fmpy validate is clean.
"""

from __future__ import annotations

import ctypes
import io
import os
import shutil
import subprocess
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

import orchestrator
from orchestrator.cosim.resolve import as_native
from orchestrator.cosim.scenario import list_scenarios, load
from orchestrator.errors import MdofError
from orchestrator.export import native
from orchestrator.export.models import all_cores

from .util import clean_env_argv

#: every core with a native FMU (NonlinearFrame has none: tests/test_nonlinear_frame.py)
MODELS = [c.MODEL for c in all_cores() if not c.NOT_NATIVE]
HOST_SRC = Path(__file__).parent / "c_host" / "native_host.c"
HEADERS = native.fmi_headers()
CLEAN_ENV = clean_env_argv()
TOL = 1e-9

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="no gcc")


@pytest.fixture(scope="module")
def built() -> dict[str, tuple[Path, Path]]:
    native.build_all_native()
    d = native.native_dir()
    return {m: (d / f"{m}.fmu", d / "fmi3" / f"{m}.fmu") for m in MODELS}


def _compare(a, b, label: str) -> float:
    """Largest difference relative to each signal's peak; both runs end alike."""
    fa, fb = a.frame(), b.frame()
    assert list(fa.columns) == list(fb.columns), label
    assert len(fa) == len(fb), (label, len(fa), len(fb), a.message, b.message)
    assert a.diverged == b.diverged and (a.message is None) == (b.message is None), \
        (label, a.message, b.message)
    worst = 0.0
    for c in fa.columns:
        x, y = fa[c].to_numpy(), fb[c].to_numpy()
        peak = np.abs(x).max()
        if peak == 0:
            assert np.abs(y).max() == 0, (label, c)
            continue
        worst = max(worst, float(np.abs(x - y).max() / peak))
    assert worst <= TOL, (label, worst)
    return worst


def _both(scenario, sets: list[str]) -> float:
    s = load(scenario, sets)
    py = orchestrator.run(s)
    nat = orchestrator.run(as_native(s))
    return _compare(py, nat, f"{getattr(s, 'name', scenario)} {sets}")


@pytest.mark.parametrize("name", [n for n in list_scenarios() if "nonlinear" not in n])
def test_shipped_scenarios(name, built):  # NonlinearFrame refuses --native (its own tests)
    print(f"{name}: {_both(name, ['experiment.stop=1.5']):.2e}")


def test_full_record(built):
    """One full El Centro record, controlled, at 1 ms."""
    print(f"lqr-3modes-35ms full record: {_both('lqr-3modes-35ms', []):.2e}")


@pytest.mark.parametrize("scenario, sets", [
    ("uncontrolled-as-run", []),
    ("lqr-3modes-35ms", ["tendon.actuator=hydraulic", "tendon.servo_gain=40",
                         "tendon.bulk_modulus=1e8", "tendon.leakage=5e-12",
                         "tendon.stroke_limit=5e-4", "experiment.stop=5.0"])])
def test_hydraulic_actuator(scenario, sets, built):
    """The servo-hydraulic actuator (docs/models.md): native equals pythonfmu within 1e-12 of
    each signal's peak."""
    worst = _both(scenario, sets)
    print(f"{scenario} {sets}: {worst:.2e}")
    assert worst <= 1e-12


def _record(tmp: Path) -> Path:
    t = np.arange(0, 6.0, 0.01)
    a = 0.3 * np.sin(2 * np.pi * 2.0 * t) * np.exp(-0.3 * t)
    f = tmp / "pulse.csv"
    f.write_text("time,acc\n" + "".join(f"{float(x)!r},{float(y)!r}\n" for x, y in zip(t, a, strict=True)))
    return f


FEEDBACK = {
    "name": "native-elements", "extends": "uncontrolled",
    "components": {
        "sensors": {"fmu": "Sensors", "parameters": {"noise_drift": 2e-6,
                                                     "noise_velocity": 2e-5,
                                                     "noise_acceleration": 0.01, "seed": 7}},
        "controller": {"fmu": "VelocityFeedback", "parameters": {"g[1]": 0.004, "g[2]": 0.001}},
        "lag": {"fmu": "Delay", "parameters": {"delay": 0.035, "y0": 0.0}},
        "filter": {"fmu": "Butterworth6", "parameters": {"cutoff": 6.0}},
        "tendon": {"fmu": "ActiveTendon", "parameters": {"stroke_limit": 4e-4,
                                                          "force_limit": 1500.0}}},
    "connections": (
        [{"from": f"frame.{q}[{i}]", "to": f"sensors.{q}[{i}]"} for q in "xva" for i in (1, 2, 3)]
        + [{"from": f"sensors.drift_velocity[{i}]", "to": f"controller.drift_velocity[{i}]"}
           for i in (1, 2, 3)]
        + [{"from": "controller.u", "to": "lag.u"},
           {"from": "lag.y", "to": "filter.u[1]"},
           {"from": "sensors.drift[1]", "to": "filter.u[2]"},
           {"from": "filter.y[1]", "to": "tendon.stroke_cmd"},
           {"from": "tendon.F", "to": "frame.F[1]"}]),
}


@pytest.mark.parametrize("case", [
    "record", "elements", "noise", "limits", "interlock", "lqr-5ms", "lqr-2.5ms", "ioc-5ms",
    "ioc-open-2.5ms", "step-multiple"])
def test_overrides(case, built, tmp_path):
    short = ["experiment.stop=2.0"]
    cases = {
        "record": ("uncontrolled", [f"ground.record={_record(tmp_path)}",
                                    "ground.time_scale=0.8", "ground.scale=0.5", *short]),
        "elements": (FEEDBACK, short),
        "noise": ("lqr-3modes-35ms", ["sensors.noise_drift=1e-5", "sensors.noise_velocity=1e-4",
                                      "sensors.noise_acceleration=0.02", "sensors.seed=3",
                                      *short]),
        "limits": ("lqr-3modes-35ms", ["tendon.stroke_limit=5e-4", "tendon.force_limit=1500",
                                       "tendon.servo_bandwidth=40", *short]),
        "interlock": ("lqr-3modes-35ms", ["tendon.stroke_limit=5e-4",
                                          "tendon.trip_on_limit=true", *short]),
        "lqr-5ms": ("lqr-3modes-35ms", ["controller.sample_period=0.005", *short]),
        "lqr-2.5ms": ("lqr-3modes-35ms", ["controller.sample_period=0.0025", *short]),
        "ioc-5ms": ("ioc-closed-35ms", ["controller.sample_period=0.005", *short]),
        "ioc-open-2.5ms": ("ioc-open-35ms", ["controller.sample_period=0.0025", *short]),
        "step-multiple": ("ioc-open-closed-35ms", ["controller.step_multiple=5", *short]),
    }
    scenario, sets = cases[case]
    if case == "interlock":
        r = orchestrator.run(load(scenario, sets))
        assert r.message and "interlock" in r.message, r.message
    print(f"{case}: {_both(scenario, sets):.2e}")


def test_default_native_tunable_and_fixed(built):
    """native:MODEL takes the tunable parameters itself; a baked one is refused with the
    re-export command."""
    py = orchestrator.run("uncontrolled", ["experiment.stop=1.0"])
    nat = orchestrator.run("uncontrolled", ["experiment.stop=1.0", "ground.fmu=native:GroundMotion",
                                            "frame.fmu=native:Frame"])
    _compare(py, nat, "native:GroundMotion with scale 0.25")
    with pytest.raises(MdofError, match="mdof build --native --scenario"):
        orchestrator.run("uncontrolled", ["experiment.stop=1.0", "frame.fmu=native:Frame",
                                          "frame.K[1,1]=2e6"])


def test_step_multiple_substeps_and_refusal(built):
    """A communication step of 5 h runs as 5 substeps (equal to 5 steps of h); 1.5 h is
    refused at the call."""
    f2, _ = built["Frame"]
    md = read_model_description(str(f2))
    assert md.coSimulation.canHandleVariableCommunicationStepSize is False
    a = simulate_fmu(str(f2), stop_time=0.5, step_size=0.005, output_interval=0.005,
                     start_values={"x0[1]": 0.01})
    b = simulate_fmu(str(f2), stop_time=0.5, step_size=0.001, output_interval=0.005,
                     start_values={"x0[1]": 0.01})
    assert np.abs(a["x[3]"] - b["x[3]"]).max() <= 1e-12 * np.abs(b["x[3]"]).max()
    with pytest.raises(FMICallException):
        simulate_fmu(str(f2), stop_time=0.01, step_size=0.0015, output_interval=0.0015)


def test_trip_asks_to_terminate(tmp_path):
    """A tripped interlock: FMI 2 doStep returns fmi2Discard and fmi2Terminated is true; FMI 3
    sets terminateSimulation."""
    from fmpy.fmi2 import FMU2Slave, fmi2Terminated
    from fmpy.fmi3 import FMU3Slave

    core = {c.MODEL: c for c in all_cores()}["ActiveTendon"]
    f2, f3 = native.ensure_native(core, {"stroke_limit": 1e-3, "trip_on_limit": True}, None,
                                  None, None, tmp_path / "t.fmu", tmp_path / "t3.fmu")
    md = read_model_description(str(f2))
    d = fmpy.extract(str(f2), unzipdir=str(tmp_path / "x2"))
    s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier="ActiveTendon")
    s.instantiate()
    s.setupExperiment(startTime=0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    s.setReal([md.modelVariables[[v.name for v in md.modelVariables].index("stroke_cmd")]
               .valueReference], [2e-3])
    assert s._functions["fmi2DoStep"](s.component, 0.0, 1e-3, 1) == 2  # fmi2Discard
    assert s.getBooleanStatus(fmi2Terminated)
    s.terminate()
    s.freeInstance()
    md3 = read_model_description(str(f3))
    d3 = fmpy.extract(str(f3), unzipdir=str(tmp_path / "x3"))
    s3 = FMU3Slave(guid=md3.guid, unzipDirectory=d3, modelIdentifier="ActiveTendon")
    s3.instantiate()
    s3.enterInitializationMode(startTime=0)
    s3.exitInitializationMode()
    vr = [v.valueReference for v in md3.modelVariables if v.name == "stroke_cmd"]
    s3.setFloat64(vr, [2e-3])
    flags = [ctypes.c_bool() for _ in range(3)]
    last = ctypes.c_double()
    st = s3._functions["fmi3DoStep"](s3.component, 0.0, 1e-3, True,
                                     *[ctypes.byref(b) for b in flags], ctypes.byref(last))
    assert st == 2 and flags[1].value  # fmi3Discard, terminateSimulation
    s3.freeInstance()


def test_refuses_what_it_cannot_express(monkeypatch):
    """--native refuses a core element outside the format, naming component and element."""
    from fmu_kit.description import NotDescribable

    core = {c.MODEL: c for c in all_cores()}["Frame"]

    def nope(self, h, stop=None):
        raise NotDescribable("Frame", "a nonlinear spring")

    monkeypatch.setattr(core, "describe", nope)
    with pytest.raises(MdofError, match="component Frame: a nonlinear spring"):
        native.make_export(core)


# -- foreign hosts -----------------------------------------------------------------------------
def _vrs(md, causality: str) -> str:
    out = []
    for v in md.modelVariables:
        if v.causality == causality and v.type in ("Real", "Float64"):
            n = int(np.prod([int(d.start) for d in v.dimensions])) if v.dimensions else 1
            out.append(f"{v.valueReference}:{n}")
    return ",".join(out) or "-"


def _host_args(fmu: Path, where: Path, platform: str = "linux") -> list[str]:
    md = read_model_description(str(fmu))
    d = Path(fmpy.extract(str(fmu), unzipdir=str(where)))
    ident = md.coSimulation.modelIdentifier
    if md.fmiVersion == "2.0":
        folder, ext = ("linux64", ".so") if platform == "linux" else ("win64", ".dll")
    else:
        folder, ext = ("x86_64-linux", ".so") if platform == "linux" else ("x86_64-windows", ".dll")
    token = md.guid
    return [md.fmiVersion[0], str(d / "binaries" / folder / f"{ident}{ext}"), token,
            _vrs(md, "input"), _vrs(md, "output")]


def _host_lines(out: str) -> dict[tuple[str, str], list[float]]:
    """(FMU folder/binary, instance) -> final outputs (the host prints them with %a)."""
    res = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[1] in ("a", "b"):
            p = Path(parts[0].replace("\\", "/"))
            res[(f"{p.parents[2].parent.name}/{p.stem}", parts[1])] = [
                float.fromhex(x) for x in parts[2:]]
    return res


def test_c_host_clean_env(built, tmp_path):
    """gcc host, env -i: every native FMU, FMI 2 and 3, two instances, 1000 steps, get/set,
    FMU state save/serialize/restore, exit 0, no libpython mapped; then run from another
    folder after the build tree is out of reach (the FMUs copied away, the host in /tmp)."""
    exe = tmp_path / "native_host"
    subprocess.run(["gcc", "-O1", "-Wall", "-Werror", "-o", str(exe), str(HOST_SRC), "-I",
                    str(HEADERS), "-ldl", "-lm"], check=True)
    away = tmp_path / "moved"
    away.mkdir()
    args2, args3 = [], []
    for m, (f2, f3) in built.items():
        c2, c3 = away / f"{m}.fmu", away / f"{m}3.fmu"
        shutil.copy(f2, c2)
        shutil.copy(f3, c3)
        args2 += _host_args(c2, tmp_path / "x" / m)
        args3 += _host_args(c3, tmp_path / "x3" / m)
    p = subprocess.run([*CLEAN_ENV, str(exe), "1000", "0.001", *args2, *args3],
                       capture_output=True, text=True, cwd="/")
    assert p.returncode == 0, p.stderr[-2000:]
    assert "no libpython mapped" in p.stdout
    lines = _host_lines(p.stdout)
    assert len(lines) == 4 * len(MODELS)
    for m in MODELS:  # FMI 3 arrays carry the same values in the same order
        for inst in "ab":
            assert lines[(f"x/{m}", inst)] == lines[(f"x3/{m}", inst)], m
    for f in (tmp_path / "x").rglob("*.so"):
        ldd = subprocess.run(["ldd", str(f)], capture_output=True, text=True).stdout
        libs = {ln.split()[0] for ln in ldd.splitlines() if ln.strip()}
        assert libs <= {"linux-vdso.so.1", "libm.so.6", "libc.so.6",
                        "/lib64/ld-linux-x86-64.so.2"}, (f, libs)


def test_python_hosts_agree_with_c_host(built, tmp_path):
    """fmpy drives the FMI 2 FMUs with the C host's inputs: the same final outputs."""
    from fmpy.fmi2 import FMU2Slave

    exe = tmp_path / "native_host"
    subprocess.run(["gcc", "-O1", "-Wall", "-o", str(exe), str(HOST_SRC), "-I", str(HEADERS),
                    "-ldl", "-lm"], check=True)
    for m in ("Frame", "Butterworth6", "IocOpenLoop", "ActiveTendon"):
        f2 = built[m][0]
        args = _host_args(f2, tmp_path / m)
        p = subprocess.run([str(exe), "300", "0.001", *args], capture_output=True, text=True,
                           check=True)
        c_out = _host_lines(p.stdout)[(f"{tmp_path.name}/{m}", "a")]
        md = read_model_description(str(f2))
        ins = [v.valueReference for v in md.modelVariables if v.causality == "input"]
        outs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
        s = FMU2Slave(guid=md.guid, unzipDirectory=str(tmp_path / m), modelIdentifier=m)
        s.instantiate()
        s.setupExperiment(startTime=0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        for k in range(300):
            s.setReal(ins, [1e-3 * np.sin(0.05 * (k + 1) * (i + 1)) for i in range(len(ins))])
            s.doStep(k * 0.001, 0.001)
        assert s.getReal(outs) == c_out, m
        s.terminate()
        s.freeInstance()


def test_fmpy_simulate_and_validate(built):
    """fmpy validate is clean; simulate_fmu with default settings runs every FMU and gives
    the twin's reference result (shipped in documentation/reference.csv)."""
    for _m, pair in built.items():
        for f in pair:
            assert validate_fmu(str(f)) == [], f
            ref = _reference(f)
            r = simulate_fmu(str(f))
            k = np.rint(r["time"] / 1e-3).astype(int)
            for name in ref.dtype.names[1:]:
                want = ref[name][k]
                got = _column(r, name)
                assert np.abs(got - want).max() <= 1e-12 * max(np.abs(want).max(), 1e-300), \
                    (f, name)


def _column(r: np.ndarray, name: str) -> np.ndarray:
    """A result column by its FMI 2 name (fmpy gives FMI 3 arrays as one field)."""
    if name in r.dtype.names:
        return r[name]
    base, idx = name[:-1].split("[")
    return r[base][:, int(idx) - 1]


def _reference(fmu: Path) -> np.ndarray:
    data = zipfile.ZipFile(fmu).read(native.REFERENCE).decode()
    names = data.splitlines()[0].split(",")
    arr = np.loadtxt(io.StringIO(data), delimiter=",", skiprows=1, ndmin=2)
    return np.rec.fromarrays(arr.T, names=names)


def test_libcosim_runs_native(built):
    """libcosim loads and steps every native FMI 2 FMU."""
    cosim = pytest.importorskip("libcosimpy.CosimExecution")
    from libcosimpy.CosimSlave import CosimLocalSlave

    ex = cosim.CosimExecution.from_step_size(step_size=int(1e6))  # 1 ms in ns
    for m, (f2, _) in built.items():
        slave = CosimLocalSlave(fmu_path=str(f2), instance_name=m.lower())
        assert ex.add_local_slave(local_slave=slave) >= 0, m
    assert ex.simulate_until(target_time=int(0.5e9))


def test_sources_alone_reproduce_reference(built, tmp_path):
    """The unzipped sources/ of each FMU, compiled in an empty folder with gcc and the FMI
    headers only, run to the shipped reference result."""
    for m in ("GroundMotion", "Frame", "LqrController", "Delay"):
        for f, main, ver in ((built[m][0], "fmi2.c", 2), (built[m][1], "fmi3.c", 3)):
            work = tmp_path / f"{m}{ver}"
            work.mkdir()
            with zipfile.ZipFile(f) as z:
                for n in z.namelist():
                    if n.startswith("sources/"):
                        (work / Path(n).name).write_bytes(z.read(n))
                md = z.read("modelDescription.xml").decode()
            assert (f'<File name="{main}"' in md) if ver == 2 else \
                (work / "buildDescription.xml").is_file()
            subprocess.run(["gcc", "-std=c99", "-pedantic", "-Wall", "-Werror", "-O2", "-fPIC",
                            "-shared", "-I", str(HEADERS),
                            "-o", "lib.so", main, "-lm"], cwd=work, check=True)
            # put the fresh binary in place of the shipped one and simulate
            d = Path(fmpy.extract(str(f), unzipdir=str(work / "fmu")))
            plat = "linux64" if ver == 2 else "x86_64-linux"
            shutil.copy(work / "lib.so", d / "binaries" / plat / f"{m}.so")
            r = simulate_fmu(str(d), output_interval=1e-3)
            ref = _reference(f)
            n = min(len(r), len(ref))
            for name in ref.dtype.names[1:]:
                want = ref[name][:n]
                assert np.abs(_column(r, name)[:n] - want).max() <= 1e-9 * max(np.abs(want).max(), 1e-300), \
                    (m, ver, name)


def test_function_prefix_static_link(built, tmp_path):
    """Two FMUs compiled with FMI2_FUNCTION_PREFIX / FMI3_FUNCTION_PREFIX link into one
    program."""
    objs = []
    for m, pre in (("Frame", "Frame_"), ("Delay", "Delay_")):
        for f, main, macro in ((built[m][0], "fmi2.c", "FMI2_FUNCTION_PREFIX"),
                               (built[m][1], "fmi3.c", "FMI3_FUNCTION_PREFIX")):
            work = tmp_path / f"{m}{main}"
            work.mkdir()
            with zipfile.ZipFile(f) as z:
                for n in z.namelist():
                    if n.startswith("sources/"):
                        (work / Path(n).name).write_bytes(z.read(n))
            obj = tmp_path / f"{m}_{main}.o"
            subprocess.run(["gcc", "-std=c99", "-pedantic", "-Wall", "-Werror", "-c",
                            f"-D{macro}={pre}", "-I", str(HEADERS), "-o", str(obj), main],
                           cwd=work, check=True)
            objs.append(str(obj))
    main_c = tmp_path / "main.c"
    main_c.write_text('#include <stdio.h>\nconst char *Frame_fmi2GetVersion(void);\n'
                      'const char *Delay_fmi3GetVersion(void);\nint main(void) { '
                      'printf("%s %s\\n", Frame_fmi2GetVersion(), Delay_fmi3GetVersion()); '
                      'return 0; }\n')
    exe = tmp_path / "linked"
    subprocess.run(["gcc", "-o", str(exe), str(main_c), *objs, "-lm"], check=True)
    assert subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split() \
        == ["2.0", "3.0"]


WINE = shutil.which("wine64") or shutil.which("wine")


@pytest.mark.skipif(shutil.which(native.MINGW) is None or WINE is None,
                    reason="win64 needs x86_64-w64-mingw32-gcc and wine64 (apt-get install "
                           "gcc-mingw-w64-x86-64 wine64)")
def test_win64_under_wine(built, tmp_path):
    """The win64 binaries, driven by the same host built with mingw, under wine: every FMU,
    FMI 2 and 3, bit for bit the linux64 results (printed with %a: docs/hosts.md)."""
    exe = tmp_path / "native_host.exe"
    subprocess.run([native.MINGW, "-O1", "-Wall", "-o", str(exe), str(HOST_SRC), "-I",
                    str(HEADERS)], check=True)
    lin = tmp_path / "native_host"
    subprocess.run(["gcc", "-O1", "-o", str(lin), str(HOST_SRC), "-I", str(HEADERS), "-ldl",
                    "-lm"], check=True)
    args_w, args_l = [], []
    for m, (f2, f3) in built.items():
        args_w += _host_args(f2, tmp_path / "w" / m, "win") + _host_args(f3, tmp_path / "w3" / m,
                                                                          "win")
        args_l += _host_args(f2, tmp_path / "l" / m) + _host_args(f3, tmp_path / "l3" / m)
    env = {**os.environ, "WINEDEBUG": "-all", "WINEPREFIX": str(tmp_path / "wineprefix")}
    pw = subprocess.run([WINE, str(exe), "1000", "0.001", *args_w], capture_output=True,
                        text=True, env=env, timeout=600)
    assert pw.returncode == 0, pw.stderr[-2000:]
    pl = subprocess.run([str(lin), "1000", "0.001", *args_l], capture_output=True, text=True,
                        check=True)
    w = {(k[0][1:], k[1]): v for k, v in _host_lines(pw.stdout).items()}
    lx = {(k[0][1:], k[1]): v for k, v in _host_lines(pl.stdout).items()}
    assert w.keys() == lx.keys() and len(w) == 4 * len(MODELS)
    for k in lx:
        assert np.array_equal(np.array(w[k]).view(np.uint64), np.array(lx[k]).view(np.uint64)), k


def test_native_ssp_portable_in_fmpy_and_libcosim(built, tmp_path, monkeypatch):
    """``export-ssp --native``: no absolute path anywhere; runs in fmpy's simulate_ssp and in
    libcosim from another working directory, equal to the pythonfmu SSP in the same host."""
    from fmpy.ssp.simulation import simulate_ssp

    from orchestrator.interop.ssp import export_ssp, fmpy_parameter_set

    sets = ["experiment.stop=1.0"]
    nat = export_ssp("lqr-3modes-35ms", tmp_path / "n.ssp", sets, native=True).path
    py = export_ssp("lqr-3modes-35ms", tmp_path / "p.ssp", sets).path
    with zipfile.ZipFile(nat) as z:
        for n in z.namelist():
            data = z.read(n)
            members = [data]
            if n.endswith(".fmu"):
                inner = zipfile.ZipFile(io.BytesIO(data))
                members = [inner.read(m) for m in inner.namelist() if not m.startswith("binaries/")]
            for d in members:
                for root in (str(Path.home()), "/work/", "/tmp/", str(tmp_path)):
                    assert root.encode() not in d, (n, root)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    rn = simulate_ssp(str(nat), stop_time=1.0, step_size=1e-3)
    rp = simulate_ssp(str(py), stop_time=1.0, step_size=1e-3,
                      parameter_set=fmpy_parameter_set(py))
    x = "frame.x[3]"
    assert np.abs(rn[x] - rp[x]).max() <= TOL * np.abs(rp[x]).max()
    from libcosimpy.CosimExecution import CosimExecution

    ex = CosimExecution.from_ssp_file(str(nat))
    assert ex.simulate_until(int(1e9))
