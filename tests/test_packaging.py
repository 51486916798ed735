"""A non-editable wheel, installed in a fresh venv, builds the FMUs and runs a scenario there:
package data and imports that only work from the source tree fail here."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run(cmd: list[str], cwd: Path, timeout: float = 600) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "MDOF_FMU_DIR"}  # the default folder
    out = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)
    assert out.returncode == 0, f"{' '.join(cmd)}:\n{out.stdout[-2000:]}\n{out.stderr[-2000:]}"
    return out


def test_wheel_in_a_fresh_venv_builds_and_runs(tmp_path):
    _run([sys.executable, "-m", "pip", "wheel", "-q", str(ROOT), "--no-deps", "-w",
          str(tmp_path / "wheel")], tmp_path)
    wheel = next((tmp_path / "wheel").glob("*.whl"))
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", str(venv)], tmp_path)
    _run([str(venv / "bin" / "pip"), "install", "-q", str(wheel)], tmp_path)
    work = tmp_path / "work"  # no source tree around: FMUs go to ./fmus
    work.mkdir()
    mdof = str(venv / "bin" / "mdof")
    built = _run([mdof, "build"], work).stdout
    assert len(list((work / "fmus").glob("*.fmu"))) == 13  # NonlinearFrame too (openseespy or not)
    # the C shims compiled from the wheel's sources (c/*.c and c/python_embed.h)
    assert "hosts without Python on" in built, built[-500:]
    assert "hosts without Python on" in _run([mdof, "build3", "Frame"], work).stdout
    _run([mdof, "run", "uncontrolled", "--set", "experiment.stop=0.5", "--out", "r"], work)
    rows = (work / "r" / "results.csv").read_text().splitlines()
    assert len(rows) == 1 + 501
    # the C sources the package compiles come with the wheel: the native FMUs, the engine
    _run([mdof, "build", "--native"], work)
    assert len(list((work / "fmus" / "native").glob("*.fmu"))) == 12
    assert len(list((work / "fmus" / "native" / "fmi3").glob("*.fmu"))) == 12
    assert json.loads((work / "r" / "summary.json").read_text())["engine"] == "c"
    _run([mdof, "run", "uncontrolled", "--native", "--set", "experiment.stop=0.5", "--out", "n"],
         work)
    assert json.loads((work / "n" / "summary.json").read_text())["engine"] == "c"
    assert len((work / "n" / "results.csv").read_text().splitlines()) == 1 + 501


def test_ci_installs_the_readme_packages_then_runs_exactly_readme_b():
    """``.ci/run`` is the README's system-package install, then exactly its command (b): the
    packages of the README's table are the ones CI installs, so a user who follows the README
    has every tool the suite would otherwise skip a test for."""
    import re

    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    b = re.search(r"# \(b\)[^\n]*\n(.+)\n", readme).group(1).strip()
    assert ci.strip().splitlines()[-1].strip() == b
    section = readme.split("**System packages**", 1)[1].split("```bash", 1)[0]
    table = set(re.findall(r"^\| `([a-z0-9.+-]+)` \|", section, re.M))
    install = re.search(r"apt-get install -y -q (.+?)(?<!\\)\n", ci, re.S).group(1)
    assert set(install.replace("\\", " ").split()) == table
    assert {"gcc-mingw-w64-x86-64", "wine", "libtbb12"} <= table
