"""`mdof build` and `mdof info` through the real console entry point."""

from __future__ import annotations

import subprocess
import sys


def mdof(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "orchestrator", *args], capture_output=True,
                          text=True, timeout=300)


def test_build_writes_every_fmu(tmp_path):
    r = mdof("build", "--dest", str(tmp_path))
    assert r.returncode == 0, r.stderr
    from orchestrator.export.models import all_cores

    assert {p.stem for p in tmp_path.glob("*.fmu")} == {c.MODEL for c in all_cores()}
    assert "Python 3." in r.stdout


def test_info_lists_variables_with_units(fmu_dir):
    r = mdof("info", "Frame")
    assert r.returncode == 0, r.stderr
    line = next(ln for ln in r.stdout.splitlines() if ln.startswith("K[1,2]"))
    assert "parameter" in line and "N/m" in line and "Stiffness" in line
    assert "[-1e+11, 1e+11]" in line  # its range (FMI min / max)
    assert any(ln.startswith("a[3]") and "output" in ln and "m/s2" in ln
               for ln in r.stdout.splitlines())


def test_info_unknown_fmu_is_one_line_exit_2():
    r = mdof("info", "NoSuchModel")
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "NoSuchModel" in r.stderr
