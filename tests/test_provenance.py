"""An FMU given by path runs the code it carries, whatever the host imported before.

Each FMU carries its Python packages under names of its own (``mdof_<8 hex>_structure_fmu``,
docs/hosts.md). A GroundMotion FMU is built from a modified copy of the sources (its output is
twice the scale) and run, in a process that imported the unmodified installed package first,
through our master and through fmpy, beside the unmodified build: each runs its own code, and
run.json names the file that ran. An archive edited after the build (same names, other code)
is refused in a process that already runs the original, and runs alone in a process of its own.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCALE = 'self._a = acc * float(p["scale"])'
DOUBLED = 'self._a = acc * (2.0 * float(p["scale"]))'


def _python(code: str, cwd: Path, env: dict[str, str] | None = None, *args: str) -> str:
    out = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                         timeout=300, cwd=cwd, env={**os.environ, **(env or {})})
    assert out.returncode == 0, out.stdout + out.stderr
    return out.stdout


@pytest.fixture(scope="module")
def fmus(tmp_path_factory, private_fmu_dir) -> dict[str, Path]:
    """``standard``: GroundMotion of this tree; ``modified``: of a copy whose output is twice
    the scale, built in a process whose structure_fmu is that copy; ``patched``: the standard
    archive with the carried ground.py edited the same way and nothing recomputed."""
    tmp = tmp_path_factory.mktemp("prov")
    src = tmp / "src"
    for pkg in ("fmu_kit", "structure_fmu", "controller_fmu"):
        shutil.copytree(ROOT / "src" / pkg, src / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    ground = src / "structure_fmu" / "ground.py"
    text = ground.read_text()
    assert text.count(SCALE) == 1
    ground.write_text(text.replace(SCALE, DOUBLED))
    (tmp / "mod").mkdir()
    _python("import structure_fmu\n"
            f"assert structure_fmu.__file__.startswith({str(src)!r}), structure_fmu.__file__\n"
            "from orchestrator.export.fmi2 import build_fmu\n"
            "from orchestrator.export.models import core_by_model\n"
            f"build_fmu(core_by_model('GroundMotion'), __import__('pathlib').Path({str(tmp)!r}))\n",
            tmp, {"PYTHONPATH": str(src)})
    modified = tmp / "GroundMotion.fmu"
    standard = tmp / "std" / "GroundMotion.fmu"
    standard.parent.mkdir()
    shutil.copy(private_fmu_dir / "GroundMotion.fmu", standard)
    patched = tmp / "patched" / "GroundMotion.fmu"
    patched.parent.mkdir()
    with zipfile.ZipFile(standard) as zin, zipfile.ZipFile(patched, "w") as zout:
        for info in zin.infolist():
            blob = zin.read(info)
            if info.filename.endswith("_structure_fmu/ground.py"):
                assert blob.decode().count(SCALE) == 1
                blob = blob.decode().replace(SCALE, DOUBLED).encode()
            zout.writestr(info, blob)
    return {"standard": standard, "modified": modified, "patched": patched, "dir": tmp}


def _md(path: Path, attr: str = "guid") -> str:
    import re

    with zipfile.ZipFile(path) as z:
        return re.search(rf'{attr}="([^"]+)"', z.read("modelDescription.xml").decode()).group(1)


def test_the_modified_build_has_other_names_and_guid(fmus):
    names = {k: {n.split("/")[1] for n in zipfile.ZipFile(fmus[k]).namelist()
                 if n.endswith("/ground.py")} for k in ("standard", "modified", "patched")}
    assert names["standard"] != names["modified"]
    assert names["standard"] == names["patched"]  # edited after the build: the same names
    assert _md(fmus["standard"]) != _md(fmus["modified"])


SIDE_BY_SIDE = """
import hashlib, json, sys
import structure_fmu.ground  # the unmodified installed package, imported first
import fmpy
import orchestrator

std, mod, out = sys.argv[1:4]
STOP = ["experiment.stop=2", "experiment.step=0.01"]
peak = {}
for label, fmu in (("mod", mod), ("std", std), ("mod_again", mod)):
    r = orchestrator.run("uncontrolled", [f"ground.fmu={fmu}", *STOP])
    peak["master_" + label] = float(abs(r.frame()["ground.ag"]).max())
    if label == "mod":
        r.write(out)
r = orchestrator.run("uncontrolled", ["ground.fmu=GroundMotion", *STOP])  # the built one
peak["master_built"] = float(abs(r.frame()["ground.ag"]).max())
for label, fmu in (("mod", mod), ("std", std)):
    res = fmpy.simulate_fmu(fmu, stop_time=2.0, output_interval=0.01,
                            start_values={"scale": 0.25})
    peak["fmpy_" + label] = float(abs(res["ag"]).max())
loaded = sorted({m.split(".")[0] for m in sys.modules if m.endswith("structure_fmu")})
print(json.dumps({"peak": peak, "packages": loaded,
                  "installed": structure_fmu.ground.__file__}))
"""


def test_each_fmu_runs_its_own_code_in_our_master_and_in_fmpy(fmus, private_fmu_dir):
    out = fmus["dir"] / "run_mod"
    got = json.loads(_python(SIDE_BY_SIDE, fmus["dir"], {"MDOF_FMU_DIR": str(private_fmu_dir)},
                             str(fmus["standard"]), str(fmus["modified"]), str(out))
                     .splitlines()[-1])
    p = got["peak"]
    assert p["master_std"] > 0.5  # m/s2: El Centro at 25 %
    assert p["master_mod"] == pytest.approx(2 * p["master_std"], rel=1e-12)
    assert p["master_mod_again"] == p["master_mod"]
    assert p["master_built"] == p["master_std"]
    assert p["fmpy_mod"] == pytest.approx(2 * p["fmpy_std"], rel=1e-12)
    assert p["fmpy_std"] == pytest.approx(p["master_std"], rel=1e-12)
    # the installed package and the two FMUs' copies (and the Frame's), side by side
    carried = {k: next(n.split("/")[1] for n in zipfile.ZipFile(fmus[k]).namelist()
                        if n.endswith("_structure_fmu/ground.py")) for k in ("standard", "modified")}
    assert {"structure_fmu", *carried.values()} <= set(got["packages"]), got["packages"]
    assert got["installed"].startswith(str(ROOT / "src"))
    # run.json is true: the file that ran, its GUID
    info = json.loads((out / "run.json").read_text())["fmus"]["ground"]
    assert info["sha256"] == hashlib.sha256(fmus["modified"].read_bytes()).hexdigest()
    assert info["guid"] == _md(fmus["modified"])
    assert Path(info["path"]).resolve() == fmus["modified"].resolve()


REFUSED = """
import sys
import fmpy
import orchestrator
from orchestrator.errors import MdofError

std, patched = sys.argv[1:3]
STOP = ["experiment.stop=0.5", "experiment.step=0.01"]
r = orchestrator.run("uncontrolled", [f"ground.fmu={std}", *STOP])
print("std", float(abs(r.frame()["ground.ag"]).max()))
try:
    orchestrator.run("uncontrolled", [f"ground.fmu={patched}", *STOP])
except MdofError as exc:
    print("master refused:", str(exc).replace(chr(10), " "))
try:
    fmpy.simulate_fmu(patched, stop_time=0.5, output_interval=0.01)
except Exception as exc:
    print("fmpy refused:", type(exc).__name__)
"""

ALONE = """
import sys
import orchestrator

r = orchestrator.run("uncontrolled", [f"ground.fmu={sys.argv[1]}", "experiment.stop=0.5",
                                      "experiment.step=0.01"])
print("patched", float(abs(r.frame()["ground.ag"]).max()))
"""


def test_an_archive_edited_after_the_build_is_refused_beside_the_original(fmus, private_fmu_dir):
    env = {"MDOF_FMU_DIR": str(private_fmu_dir)}
    std, patched = str(fmus["standard"]), str(fmus["patched"])
    lines = subprocess.run([sys.executable, "-c", REFUSED, std, patched], capture_output=True,
                           text=True, timeout=300, cwd=fmus["dir"], env={**os.environ, **env})
    assert lines.returncode == 0, lines.stderr
    out = dict(line.split(" ", 1) for line in lines.stdout.splitlines() if " " in line)
    msg = out.get("master", "")
    assert msg.startswith("refused:"), lines.stdout + lines.stderr
    assert "cannot run its own code" in msg and msg.count("GUID {") == 2, msg
    assert "fmpy" in out, lines.stdout + lines.stderr  # fmpy's instantiation fails as well
    # alone in a process of its own, the edited archive runs its own (edited) code
    alone = subprocess.run([sys.executable, "-c", ALONE, patched], capture_output=True, text=True,
                           timeout=300, cwd=fmus["dir"], env={**os.environ, **env})
    assert alone.returncode == 0, alone.stderr
    assert float(alone.stdout.split()[-1]) == pytest.approx(2 * float(out["std"]), rel=1e-12)


PATH_FIRST = """
import sys
{before}
import orchestrator

r = orchestrator.run("uncontrolled", [f"ground.fmu={{sys.argv[1]}}", "experiment.stop=0.2",
                                      "experiment.step=0.01"])
print(float(abs(r.frame()["frame.x[3]"]).max()))
"""

#: a Python host that drove the FMU before (fmpy, the extracted folder kept): pythonfmu leaves
#: the FMU's resources folder on sys.path
FMPY_FIRST = """
import fmpy
from fmpy.fmi2 import FMU2Slave
d = fmpy.extract(sys.argv[1])
md = fmpy.read_model_description(sys.argv[1])
f = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
              instanceName="g")
f.instantiate()
f.freeInstance()
assert any(p.endswith("resources") for p in sys.path), sys.path
"""


@pytest.mark.parametrize("before", ["", FMPY_FIRST], ids=["fresh", "after-fmpy"])
def test_a_path_fmu_first_then_a_model_built_by_name(fmus, tmp_path, before):
    """A GroundMotion given by path, listed first, then ``Frame`` by name, built in that process
    (an empty fmus folder): the build uses the installed pythonfmu, not a copy an FMU carries."""
    out = subprocess.run([sys.executable, "-c", PATH_FIRST.format(before=before),
                          str(fmus["modified"])], capture_output=True, text=True, timeout=300,
                         cwd=tmp_path, env={**os.environ, "MDOF_FMU_DIR": str(tmp_path / "fmus")})
    assert out.returncode == 0, out.stderr
    assert float(out.stdout.split()[-1]) > 0
    assert (tmp_path / "fmus" / "Frame.fmu").is_file()
