"""Caches keyed by content and verified before use (orchestrator.ccompile: cache_folder, store,
cached; docs/native.md, "Caches").

* a design point whose file parameter is given by a relative name is described again when the
  file changes (the key holds the file's content, whatever its name looks like);
* a cached file cut short or edited (a compiled library, a design point's description file)
  is made again, never loaded: the next run gives the same numbers as the first;
* a cache folder that a file stands in the place of is one line, exit 2.
"""

from __future__ import annotations

import csv
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from orchestrator import ccompile
from orchestrator.cli.main import main

needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="no gcc")
RUN = ["run", "uncontrolled", "--set", "experiment.stop=0.3"]


def _peak(out: Path, column: str) -> float:
    with open(out / "results.csv") as f:
        return max(abs(float(r[column])) for r in csv.DictReader(f))


def _record(path: Path, amplitude: float) -> None:
    path.write_text(f"time,acc\n0,0\n0.1,{amplitude}\n0.2,{-amplitude / 2}\n0.3,0\n1,0\n")


@needs_gcc
def test_a_record_named_without_a_slash_is_keyed_by_its_content(tmp_path, monkeypatch, fmu_dir,
                                                                 capsys):
    """Before: the design point's description file was keyed by the name ``rec.csv`` only, so
    the edited record ran with the old peaks, exit 0."""
    monkeypatch.setenv("MDOF_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)
    rec = tmp_path / "rec.csv"
    peaks = []
    for n, amplitude in enumerate((0.1, 0.3)):
        _record(rec, amplitude)
        assert main([*RUN, "--native", "--set", "ground.record=rec.csv", "--out", f"o{n}"]) == 0
        peaks.append(_peak(tmp_path / f"o{n}", "ground.ag"))
    capsys.readouterr()
    # the independent reference: the record's peak in g, times g and the scenario's 25 %
    assert peaks[0] == pytest.approx(0.1 * 9.80665 * 0.25, rel=1e-12)
    assert peaks[1] == pytest.approx(0.3 * 9.80665 * 0.25, rel=1e-12)


def test_store_and_cached_refuse_what_their_record_does_not_vouch_for(tmp_path):
    f = ccompile.store(tmp_path / "a" / "lib.so", b"0123456789")
    assert ccompile.cached(f) == b"0123456789"
    f.write_bytes(b"01234")  # cut short
    assert ccompile.cached(f) is None
    f.write_bytes(b"0123456780")  # same size, other bytes
    assert ccompile.cached(f) is None
    ccompile.store(f, b"xyz")
    (tmp_path / "a" / ".lib.so.sum").unlink()  # no record: not trusted
    assert ccompile.cached(f) is None
    assert ccompile.cached(tmp_path / "a" / "missing.so") is None


def _mdof(args: list[str], env: dict, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "orchestrator", *args], env=env, cwd=cwd,
                          capture_output=True, text=True, timeout=300)


@needs_gcc
def test_a_compiled_library_cut_short_is_compiled_again(tmp_path, fmu_dir):
    """Before: the engine library cut short was loaded: SIGBUS, no message, and ``.mdof.lock``
    and ``.results.csv.part`` left in --out."""
    log = tmp_path / "compiles.txt"
    env = {**os.environ, "MDOF_CACHE_DIR": str(tmp_path / "cache"), "MDOF_COMPILE_LOG": str(log)}
    first = _mdof([*RUN, "--out", "a"], env, tmp_path)
    assert first.returncode == 0, first.stderr
    (lib,) = (tmp_path / "cache" / "mdof" / "engine").glob("engine-*.so")
    size = lib.stat().st_size
    with open(lib, "r+b") as f:
        f.truncate(size // 2)
    again = _mdof([*RUN, "--out", "b"], env, tmp_path)
    assert again.returncode == 0, (again.returncode, again.stderr)
    assert f"cache file {lib} is not as recorded" in again.stderr
    assert lib.stat().st_size == size
    engine = [line for line in log.read_text().splitlines() if line.endswith("engine.c -lm")]
    assert len(engine) == 2  # compiled once more, not loaded
    assert sorted(p.name for p in (tmp_path / "b").iterdir()) == sorted(
        p.name for p in (tmp_path / "a").iterdir())  # no lock, no .part
    assert (tmp_path / "a" / "results.csv").read_bytes() == (tmp_path / "b" / "results.csv"
                                                             ).read_bytes()


@needs_gcc
def test_a_design_point_file_cut_short_is_written_again(tmp_path, monkeypatch, fmu_dir, capsys):
    """Before: the description file cut short was handed to the FMU, which refused it."""
    monkeypatch.setenv("MDOF_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)
    assert main([*RUN, "--native", "--out", "a"]) == 0
    points = sorted((tmp_path / "cache" / "mdof" / "native" / "points").glob("*.txt"))
    assert points
    for p in points:
        with open(p, "r+b") as f:
            f.truncate(p.stat().st_size // 3)
    assert main([*RUN, "--native", "--out", "b"]) == 0, capsys.readouterr().err
    assert (tmp_path / "a" / "results.csv").read_bytes() == (tmp_path / "b" / "results.csv"
                                                             ).read_bytes()


@needs_gcc
@pytest.mark.parametrize("blocked", ["mdof", "mdof/native", "mdof/native/points"])
def test_a_file_in_place_of_a_cache_folder_is_one_line(tmp_path, monkeypatch, fmu_dir, capsys,
                                                       blocked):
    """Before: NotADirectoryError / FileExistsError, an internal error (exit 3)."""
    monkeypatch.setenv("MDOF_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)
    f = tmp_path / "cache" / blocked
    f.parent.mkdir(parents=True, exist_ok=True)
    f.write_text("a file, not a folder")
    code = main([*RUN, "--native", "--out", "o"])
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1 and err.startswith("mdof: error: cache folder "), err
    assert f"{tmp_path / 'cache'}" in err and "Traceback" not in err


def test_a_resumed_sweep_reruns_a_point_whose_record_named_from_the_working_folder_changed(
        tmp_path, monkeypatch, fmu_dir, capsys):
    """Before: ``--set ground.record=rec.csv`` (a name relative to the working folder, not to
    the sweep's) was in the points' keys by its name only: after an edit, --resume reused both
    points, the old peaks, exit 0."""
    monkeypatch.setenv("MDOF_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "rec.toml").write_text(
        'name = "rec"\nscenario = "uncontrolled"\nset = ["experiment.stop=0.3"]\n'
        '[axes]\n"ground.scale" = [0.25, 0.5]\n')
    for amplitude in (0.1, 0.3):
        _record(tmp_path / "rec.csv", amplitude)
        assert main(["sweep", "sub/rec.toml", "--set", "ground.record=rec.csv", "--workers", "0",
                     "--out", "o", "--resume", "--no-progress"]) == 0
    capsys.readouterr()
    with open(tmp_path / "o" / "results.csv") as f:
        rows = {float(r["ground.scale"]): float(r["peak:ground.ag"]) for r in csv.DictReader(f)}
    assert rows == pytest.approx({s: 0.3 * 9.80665 * s for s in (0.25, 0.5)}, rel=1e-12)


def _damage(fmu: Path, member_prefix: str) -> None:
    """Flip one byte inside the data of the first member starting with ``member_prefix`` (the
    central directory stays readable: only the member's CRC fails)."""
    import struct
    import zipfile

    with zipfile.ZipFile(fmu) as z:
        info = next(i for i in z.infolist() if i.filename.startswith(member_prefix))
    with open(fmu, "r+b") as f:
        f.seek(info.header_offset + 26)
        n, m = struct.unpack("<HH", f.read(4))
        at = info.header_offset + 30 + n + m + info.compress_size // 2
        f.seek(at)
        b = f.read(1)
        f.seek(at)
        f.write(bytes([b[0] ^ 0xFF]))


@needs_gcc
def test_a_damaged_built_fmu_is_built_again(tmp_path, fmu_dir):
    """Before: a built FMU (pythonfmu, or a native step FMU) with a damaged member was taken
    as current, and the run refused it: 'corrupt archive member'."""
    fmus = tmp_path / "fmus"
    shutil.copytree(fmu_dir, fmus, ignore=shutil.ignore_patterns("native", "fmi3", "*.md"))
    env = {**os.environ, "MDOF_FMU_DIR": str(fmus), "MDOF_CACHE_DIR": str(tmp_path / "cache")}
    for n, args in enumerate((RUN, [*RUN, "--native"])):
        first = _mdof([*args, "--out", f"a{n}"], env, tmp_path)
        assert first.returncode == 0, first.stderr
        damaged = [fmus / "Frame.fmu"] if n == 0 else list((fmus / "native" / "step").glob(
            "*/Frame.fmu"))
        assert damaged
        for f in damaged:
            _damage(f, "binaries/" if n else "resources/")
        again = _mdof([*args, "--out", f"b{n}"], env, tmp_path)
        assert again.returncode == 0, again.stderr
        assert (tmp_path / f"a{n}" / "results.csv").read_bytes() == (
            tmp_path / f"b{n}" / "results.csv").read_bytes()
