"""Every file the project writes atomically gets the mode any new file gets: 0o666 less the
umask (0o644 under umask 022), not the 0o600 of a ``tempfile.mkstemp`` name renamed into place.

The reference is the operating system itself: a file created by ``open`` under the same umask.
"""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from orchestrator import ccompile
from orchestrator.files import replacing, write_json, write_text
from orchestrator.host.archive import write_archive

UMASKS = (0o022, 0o027, 0o077)


def _mode(p: Path) -> int:
    return stat.S_IMODE(p.stat().st_mode)


def _plain(d: Path, umask: int) -> int:
    """The mode of a file created by open() under ``umask``: what every writer must give."""
    old = os.umask(umask)
    try:
        p = d / f"plain-{umask:o}"
        p.write_text("x")
    finally:
        os.umask(old)
    return _mode(p)


@pytest.mark.parametrize("umask", UMASKS)
def test_atomic_writers_respect_the_umask(tmp_path, monkeypatch, umask):
    expected = _plain(tmp_path, umask)
    assert expected == 0o666 & ~umask
    cc = ccompile.c_compiler()
    monkeypatch.setenv("MDOF_CACHE_DIR", str(tmp_path / "cache"))  # a fresh compile
    old = os.umask(umask)
    try:
        write_text(tmp_path / "a.txt", "text\n")
        write_json(tmp_path / "a.json", {"x": 1})
        write_archive({"m.txt": b"member"}, tmp_path / "a.zip")
        lib = (ccompile.shared_library({"m.c": b"int f(void) { return 1; }\n"}, "m.c", cc,
                                       ["-shared", "-fPIC"], "modes", key_extra=[bytes([umask])])
               if cc else None)
        with pytest.raises(RuntimeError), replacing(tmp_path / "never.txt") as tmp:
            tmp.write_text("half")
            raise RuntimeError  # an exception in the block: nothing renamed, nothing left
    finally:
        os.umask(old)
    written = [tmp_path / n for n in ("a.txt", "a.json", "a.zip")] + ([lib] if lib else [])
    assert {p.name: _mode(p) for p in written} == {p.name: expected for p in written}
    assert not (tmp_path / "never.txt").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".part")]


def test_exported_ssp_and_built_fmus_respect_the_umask(tmp_path):
    # the real commands, in processes of their own with umask 022
    env = {**os.environ, "MDOF_FMU_DIR": str(tmp_path / "fmus")}
    build = subprocess.run([sys.executable, "-m", "orchestrator", "build"], env=env,
                           capture_output=True, text=True, timeout=300, umask=0o022)
    assert build.returncode == 0, build.stderr
    out = tmp_path / "u.ssp"
    p = subprocess.run([sys.executable, "-m", "orchestrator", "export-ssp", "uncontrolled",
                        "-o", str(out)], env=env, capture_output=True, text=True, timeout=300,
                       umask=0o022)
    assert p.returncode == 0, p.stderr
    fmus = sorted((tmp_path / "fmus").glob("*.fmu"))
    assert fmus and {f.name: _mode(f) for f in fmus} == {f.name: 0o644 for f in fmus}
    assert _mode(out) == 0o644
