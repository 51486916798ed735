"""The project's own native FMUs are described (docs/analysis.md, "Which FMUs are described").

* ``mdof analyze`` of ``lqr-3modes-35ms`` on native FMUs, FMI 2 and FMI 3, gives the verdict,
  spectral radius, modes and delay margin of the pythonfmu build (the reference, itself checked
  against hand-built loops in test_analyze.py) to 1e-12: on the scenario's step FMUs with their
  design-point files (what ``mdof run --native`` runs) and on design-point FMUs named by path
  with no parameter given (the values the FMU carries, not the core's defaults: at those the
  loop is unstable);
* ``mdof run SCENARIO --native`` predicts as ``mdof run`` does: the warning line of an unstable
  loop, the verdict in summary.json;
* ``mdof robust`` takes a native scenario and gives the pythonfmu numbers;
* a stale native FMU (the source changed since it was made), an edited one, a description
  file made for another FMU and a fixed parameter set to another value are refused in one line.
"""

from __future__ import annotations

import copy
import json
import os
import shutil
import subprocess
import sys
import zipfile
import zlib
from pathlib import Path

import pytest

from orchestrator.analysis import stability as st
from orchestrator.analysis.closed_loop import make_parts
from orchestrator.cli.main import main
from orchestrator.cosim import resolve
from orchestrator.cosim.resolve import as_native
from orchestrator.cosim.scenario import load
from orchestrator.errors import MdofError
from orchestrator.export import native
from orchestrator.export.models import all_cores

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="no gcc")
CORES = {c.MODEL: c for c in all_cores()}
SCENARIO = "lqr-3modes-35ms"
TOL = 1e-12  # relative, on every number compared (the same core at the same values: equal)


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("fmus")
    mp = pytest.MonkeyPatch()
    mp.setenv("MDOF_FMU_DIR", str(d))
    yield d
    mp.undo()


@pytest.fixture(scope="module")
def reference(fmu_dir):
    s = load(SCENARIO)
    return st.analyze(s, make_parts(s), margins=True, classical=False)


def _points(s, d: Path, version: int):
    """``s`` with every component on its design-point native FMU (made as ``mdof build
    --native --scenario`` makes them, this machine's binary only), named by path, and no
    parameter given: the FMU carries them."""
    out = copy.deepcopy(s)
    for name, comp in out.components.items():
        core = CORES[resolve.model_of(comp.fmu)]
        f2, f3 = native.ensure_native(core, resolve._resolved(s, core, comp.parameters),
                                      s.step * comp.step_multiple, s.start, s.stop,
                                      d / f"{name}.fmu", d / "fmi3" / f"{name}.fmu",
                                      resolve._reexport(s), full=False)
        comp.fmu, comp.parameters = str(f3 if version == 3 else f2), {}
    return out


def _same(got: dict, want: dict) -> None:
    assert got["stable"] == want["stable"]
    assert got["spectral_radius"] == pytest.approx(want["spectral_radius"], rel=TOL)
    for g, w in zip(got["modes"], want["modes"], strict=True):
        for k in ("frequency_hz", "damping_pct", "rate_per_s"):
            assert g[k] == pytest.approx(w[k], rel=TOL), (g["mode"], k)
    assert got["delay_margins"] == want["delay_margins"]


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("build", ["step+point", "design point"])
def test_analyze_of_native_fmus_equals_pythonfmu(fmu_dir, reference, tmp_path, version, build):
    s = load(SCENARIO)
    ns = as_native(s, fmi3_build=version == 3) if build == "step+point" else \
        _points(s, tmp_path, version)
    assert all(Path(c.fmu).is_file() for c in ns.components.values())
    _same(st.analyze(ns, make_parts(ns), margins=True, classical=False), reference)
    assert reference["delay_margins"]["controller.u -> tendon.stroke_cmd"]["stable_from_s"] == 0.01
    if build == "design point":  # the core's defaults (delay 0, scale 1) would be another loop
        bare = copy.deepcopy(s)
        for c in bare.components.values():
            c.parameters = {}
        assert st.preflight(bare)["stable"] is False


def test_analyze_cli_on_a_scenario_naming_native_fmus(fmu_dir, reference, tmp_path, capsys):
    s = _points(load(SCENARIO), tmp_path, 2)
    toml = tmp_path / "native.toml"
    toml.write_text(f'name = "native"\nextends = "{SCENARIO}"\n' + "".join(
        f'[components.{n}]\nfmu = "{c.fmu}"\n' for n, c in s.components.items()))
    assert main(["analyze", str(toml), "--json"]) == 0
    _same(json.loads(capsys.readouterr().out), reference)


def test_robust_takes_a_native_scenario(fmu_dir, tmp_path, capsys):
    s = _points(load(SCENARIO), tmp_path, 3)
    toml = tmp_path / "native.toml"
    toml.write_text(f'name = "{SCENARIO}"\nextends = "{SCENARIO}"\n' + "".join(
        f'[components.{n}]\nfmu = "{c.fmu}"\n' for n, c in s.components.items()))
    args = ["--vary", "frame.K=normal:0.05", "--samples", "12", "--margins", "0", "--starts",
            "0", "--workers", "0", "--json"]
    got = [main(["robust", ref, *args]) for ref in (SCENARIO, str(toml))]
    want, nat = (json.loads(t) for t in capsys.readouterr().out.strip().splitlines())
    assert got == [0, 0]
    assert nat["nominal"]["spectral_radius"] == pytest.approx(
        want["nominal"]["spectral_radius"], rel=TOL)
    assert nat["summary"][0]["spectral_radius"] == pytest.approx(
        want["summary"][0]["spectral_radius"], rel=TOL)


def _run(args: list[str], out: Path, env_dir: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "MDOF_FMU_DIR": str(env_dir)}
    return subprocess.run([sys.executable, "-m", "orchestrator", "run", *args, "--out", str(out),
                           "--no-progress", "--set", "experiment.stop=0.5"],
                          capture_output=True, text=True, timeout=600, env=env)


def test_run_native_predicts_like_pythonfmu(fmu_dir, tmp_path):
    bad = "lqr-3modes-35ms-uncompensated"
    want = st.preflight(load(bad, ["experiment.stop=0.5"]))
    assert want["warning"] and "predicted unstable" in want["warning"]
    r = _run([bad, "--native"], tmp_path / "bad", fmu_dir)
    assert r.returncode in (0, 1), r.stderr
    assert want["warning"] in r.stderr.splitlines()
    r = _run([SCENARIO, "--native"], tmp_path / "good", fmu_dir)
    assert r.returncode == 0, r.stderr
    got = json.loads((tmp_path / "good" / "summary.json").read_text())["stability"]
    ref = st.preflight(load(SCENARIO, ["experiment.stop=0.5"]))
    assert got["predicted"] == "stable" and "reason" not in got
    assert got["predicted_spectral_radius"] == pytest.approx(ref["spectral_radius"], rel=TOL)


def _rewrite(src: Path, dest: Path, member: str, edit) -> Path:
    with zipfile.ZipFile(src) as zi, zipfile.ZipFile(dest, "w") as zo:
        for n in zi.namelist():
            data = zi.read(n)
            zo.writestr(n, edit(data) if n == member else data)
    return dest


def test_stale_edited_and_mismatched_native_fmus_are_named(fmu_dir, tmp_path, monkeypatch):
    s = _points(load(SCENARIO), tmp_path, 2)
    frame = Path(s.components["frame"].fmu)
    assert resolve.core_of(str(frame)) is CORES["Frame"]

    # edited: a pool value changed, the file's CRC made right again; its token no longer is
    def edit(data: bytes) -> bytes:
        text = data.decode()
        i = text.index("\npool\n") + 6
        body = text[:i] + "0x1.8p+1" + text[text.index(" ", i):text.rindex("end ")]
        return (body + f"end {zlib.crc32(body.encode()) & 0xFFFFFFFF:08x}\n").encode()

    bad = copy.deepcopy(s)
    bad.components["frame"].fmu = str(_rewrite(frame, tmp_path / "edited.fmu",
                                               native.DESCRIPTION, edit))
    with pytest.raises(MdofError, match=r"^lqr-3modes-35ms: component frame .*edited\.fmu\) "
                       r"has no description: it is a native Frame FMU whose description does "
                       r"not match its token \(edited or damaged"):
        make_parts(bad)
    assert resolve.core_of(bad.components["frame"].fmu) is None

    # a description file made for another FMU (the controller's step FMU's point)
    other = as_native(load(SCENARIO))
    bad = copy.deepcopy(s)
    bad.components["frame"].parameters = {
        "description_file": other.components["controller"].parameters["description_file"]}
    with pytest.raises(MdofError, match="made for another FMU"):
        make_parts(bad)
    bad.components["frame"].parameters = {"description_file": "other.txt"}
    with pytest.raises(MdofError, match="other.txt: no such file in the FMU's resources"):
        make_parts(bad)
    bad.components["frame"].parameters = {"description_file": "description.txt"}
    assert make_parts(bad)["frame"].params == make_parts(s)["frame"].params

    # a fixed parameter set to another value: the FMU would refuse it, so does analyze
    bad = copy.deepcopy(other)
    bad.components["controller"].parameters["delay"] = 0.03
    with pytest.raises(MdofError, match="controller.*delay = 0.03, but its native description "
                       "fixes delay at 0.035"):
        make_parts(bad)

    # stale: the source changed since the FMU was made (as if the core's code were edited)
    native._CARRIED.clear()
    monkeypatch.setitem(native._CODE, CORES["Frame"].__module__, b"another version")
    with pytest.raises(MdofError, match="native Frame FMU made by another version of this "
                       "source \\(stale"):
        make_parts(s)
    pre = st.preflight(s)
    assert pre["stable"] is None
    assert pre["warning"].startswith("mdof: warning: no stability prediction: ")
    assert "stale" in pre["warning"] and "\n" not in pre["warning"]
    native._CARRIED.clear()
