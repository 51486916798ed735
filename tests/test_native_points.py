"""A design point is data, not a compile (docs/native.md, "Design points").

* through fmpy, FMI 2 and FMI 3: the native FMU of a model at its step runs a design point
  from a description file (``description_file``) bit for bit like the FMU re-exported at that
  point (its own resources/description.txt), and equal to the pythonfmu twin;
* the FMU refuses, with fmi2Error / fmi3Error, a fixed parameter that disagrees with the values
  the file was made for, a damaged file and a file made for another FMU;
* from an empty compile cache, a second design point makes no compiler call, and a longer
  sweep makes as many as a short one (``MDOF_COMPILE_LOG``); the sweep table names the
  native build;
* without a C compiler the batch jobs run the pythonfmu FMUs and say so.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException

import orchestrator
from orchestrator.cosim import resolve
from orchestrator.cosim.resolve import as_native, choose_build
from orchestrator.cosim.scenario import load
from orchestrator.export import native
from orchestrator.export.models import all_cores

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="no gcc")
Frame = {c.MODEL: c for c in all_cores()}["Frame"]

H = 1e-3
POINT = {"K[1,1]": 2.9e6, "K[2,2]": 3.1e6, "modal_damping[2]": 0.02, "damping": "modal"}


def _ag() -> np.ndarray:
    t = np.arange(0, 0.6 + H / 2, H)
    sig = np.zeros(t.size, dtype=[("time", float), ("ag", float)])
    sig["time"], sig["ag"] = t, 2.0 * np.sin(2 * np.pi * 3.0 * t) * np.exp(-t)
    return sig


def _fmpy_start(version: int, values: dict) -> dict:
    """FMI 3 arrays as fmpy takes them: the whole array, from the core's defaults."""
    if version == 2:
        return dict(values)
    defaults = {p.name: p.start for p in Frame.ports()}
    out: dict = {}
    for k, v in values.items():
        if "[" not in k:
            out[k] = v
            continue
        base = k.split("[")[0]
        if base not in out:
            out[base] = [defaults[n] for n in defaults if n.startswith(base + "[")]
        names = [n for n in defaults if n.startswith(base + "[")]
        out[base][names.index(k)] = v
    return out


def _simulate(fmu: Path, start: dict, version: int = 2) -> np.ndarray:
    start = _fmpy_start(version, start)
    return simulate_fmu(str(fmu), stop_time=0.6, step_size=H, output_interval=H,
                        start_values=start, input=_ag(), output=OUT[version])


OUT = {2: ["x[1]", "a[3]", "drift[2]"], 3: ["x", "a", "drift"]}


@pytest.fixture(scope="module")
def frame_fmus(tmp_path_factory):
    """The native Frame FMUs at 1 ms, a point's description files for them, and the FMUs
    re-exported at the point."""
    reexport = "mdof build --native --scenario test"
    f2, f3 = native.step_fmus(Frame, H, reexport)
    files = {v: native.point_file(f, Frame, POINT, H, 0.0, 0.6, reexport)
             for v, f in ((2, f2), (3, f3))}
    d = tmp_path_factory.mktemp("reexported")
    r2, r3 = native.ensure_native(Frame, POINT, H, 0.0, 0.6, d / "Frame.fmu",
                                  d / "fmi3" / "Frame.fmu", reexport, full=False)
    return {2: (f2, files[2], r2), 3: (f3, files[3], r3)}


@pytest.mark.parametrize("version", [2, 3])
def test_point_as_data_equals_reexport_bit_for_bit(frame_fmus, version):
    fmu, data, again = frame_fmus[version]
    md = read_model_description(str(fmu))
    names = [v.name for v in md.modelVariables]
    assert native.FILE_PARAMETER in names
    got = _simulate(fmu, {**POINT, native.FILE_PARAMETER: str(data)}, version)
    want = _simulate(again, POINT, version)
    for n in OUT[version]:
        assert np.array_equal(got[n], want[n]), n
    x = OUT[version][0]
    assert np.abs(got[x]).max() > 1e-5  # the ground moved the frame
    # another point: another response (the file is what ran)
    base = _simulate(fmu, {}, version)
    assert not np.array_equal(base[x], got[x])


@pytest.mark.parametrize("version", [2, 3])
def test_refusals(frame_fmus, version, tmp_path):
    fmu, data, _ = frame_fmus[version]
    # a fixed parameter left at the FMU's start value disagrees with the file
    with pytest.raises(FMICallException, match="xitInitializationMode"):
        _simulate(fmu, {native.FILE_PARAMETER: str(data), "damping": "modal"}, version)
    # the file made for the other FMI version's FMU (another token)
    other = frame_fmus[5 - version][1]
    with pytest.raises(FMICallException, match="etString"):
        _simulate(fmu, {**POINT, native.FILE_PARAMETER: str(other)}, version)
    # a damaged file: one digit changed, the checksum no longer holds
    bad = tmp_path / "damaged.txt"
    text = data.read_text()
    i = text.index("pool\n") + 10
    bad.write_text(text[:i] + ("1" if text[i] != "1" else "2") + text[i + 1:])
    with pytest.raises(FMICallException, match="etString"):
        _simulate(fmu, {**POINT, native.FILE_PARAMETER: str(bad)}, version)


def test_design_points_equal_the_twin_and_compile_nothing(tmp_path, monkeypatch):
    """From an empty compile cache and FMU folder: the first point compiles the runtime
    (once per FMI version), the next points of the same structure — and of another one — none;
    every point equals the pythonfmu run within 1e-12 of each peak."""
    log = tmp_path / "compile.log"
    monkeypatch.setenv("MDOF_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("MDOF_FMU_DIR", str(tmp_path / "fmus"))
    monkeypatch.setenv("MDOF_COMPILE_LOG", str(log))
    monkeypatch.setattr(native, "_STEP_FMUS", {})
    monkeypatch.setattr(resolve, "_FRESH", set())  # the pythonfmu FMUs: built in this folder

    def calls() -> int:  # the native runtime's compiles (the pythonfmu runs compile a shim)
        return len(_native_calls(log))

    sets = ["experiment.stop=0.8", "ground.scale=0.4"]
    points = [[], ["frame.K[1,1]=2.8e6", "frame.damping=modal"],
              ["frame.modal_damping[1]=0.05", "frame.damping=modal", "ground.scale=0.3"]]
    counts, fmus = [], set()
    for extra in points:
        s = load("uncontrolled", sets + extra)
        ns = as_native(s)
        counts.append(calls())
        fmus.add(tuple(c.fmu for c in ns.components.values()))
        py, nat = orchestrator.run(s).frame(), orchestrator.run(ns).frame()
        for c in py.columns:
            peak = np.abs(py[c]).max()
            assert np.abs(py[c] - nat[c]).max() <= 1e-12 * peak, (extra, c)
    assert counts[0] == 2, counts  # the runtime for FMI 2 and FMI 3, this machine
    assert counts[1:] == [counts[0]] * (len(points) - 1), counts
    assert len(fmus) == 1  # one FMU per model and step, whatever the point


def _native_calls(log: Path) -> list[str]:
    lines = log.read_text().splitlines() if log.is_file() else []
    return [ln for ln in lines if ln.endswith((" fmi2.c -lm", " fmi3.c -lm"))]


def test_sweep_compiles_as_much_as_a_short_one(tmp_path, monkeypatch):
    """Each from its own empty compile cache (and no native FMU), a 40-point native sweep on
    ioc-closed-35ms over controller.Q_over_R x ground.scale makes as many compiler calls as a
    10-point one (the runtime, once per FMI version), and its table says the native build
    ran."""
    from orchestrator.sweep import engine as sw

    monkeypatch.setenv("MDOF_FMU_DIR", str(tmp_path / "fmus"))
    monkeypatch.setattr(resolve, "_FRESH", set())  # the pythonfmu FMUs: built in this folder

    def sweep(n: int) -> sw.Sweep:
        qr = np.geomspace(5e3, 5e6, n // 2)
        pts = [sw.Point(i, "g", "ioc-closed-35ms", {}, (
            "experiment.stop=0.05", f"controller.Q_over_R={float(qr[i // 2])!r}",
            f"ground.scale={0.1 + 0.2 * (i % 2)}")) for i in range(n)]
        return sw.Sweep(f"s{n}", "", pts, [], None)

    runs, calls = {}, {}
    for n in (10, 40):
        log = tmp_path / f"compile{n}.log"
        monkeypatch.setenv("MDOF_CACHE_DIR", str(tmp_path / f"cache{n}"))
        monkeypatch.setenv("MDOF_COMPILE_LOG", str(log))
        monkeypatch.setattr(native, "_STEP_FMUS", {})
        shutil.rmtree(tmp_path / "fmus" / "native", ignore_errors=True)  # made from the cache
        runs[n] = sw.run(sweep(n), out=tmp_path / f"s{n}", workers=0, progress=False,
                         fmus="native")
        calls[n] = _native_calls(log)
    assert len(calls[10]) == 2 and len(calls[40]) == len(calls[10]), calls
    for r in runs.values():
        assert set(r.table["fmus"]) == {"native"} and set(r.table["status"]) == {"ok"}
    assert runs[40].table["reused"].iloc[1:].all()  # one FMU set: instances reused via reset
    peaks = runs[40].table["peak:tendon.F"].to_numpy()
    assert len(set(peaks.round(15))) == 40  # every point is a distinct design


def test_no_compiler_falls_back_to_pythonfmu(tmp_path, monkeypatch):
    """gcc hidden from PATH: the batch default is pythonfmu, said in one line, and the table
    names it; asking for native is a one-line error."""
    empty = tmp_path / "bin"
    empty.mkdir()
    monkeypatch.setenv("PATH", str(empty))
    monkeypatch.delenv("CC", raising=False)
    build, note = choose_build(None)
    assert build == "pythonfmu" and "no C compiler" in note
    toml = tmp_path / "one.toml"
    toml.write_text('name = "one"\nset = ["experiment.stop=0.1"]\n[axes]\n'
                    'scenario = ["uncontrolled"]\n')
    env = {k: v for k, v in os.environ.items() if k != "CC"}
    env["PATH"] = str(empty)
    env["MDOF_FMU_DIR"] = str(tmp_path / "fmus")  # no-shim builds stay out of the shared fmus/
    p = subprocess.run([sys.executable, "-m", "orchestrator", "sweep", str(toml), "--workers",
                        "0", "--no-progress", "--out", str(tmp_path / "out")],
                       capture_output=True, text=True, env=env)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "no C compiler" in p.stderr and "on the pythonfmu FMUs" in p.stdout
    import pandas as pd

    assert set(pd.read_csv(tmp_path / "out" / "results.csv")["fmus"]) == {"pythonfmu"}
    q = subprocess.run([sys.executable, "-m", "orchestrator", "sweep", str(toml), "--fmus",
                        "native", "--out", str(tmp_path / "out2")],
                       capture_output=True, text=True, env=env)
    assert q.returncode != 0 and "needs a C compiler" in q.stderr
    assert "Traceback" not in q.stderr
