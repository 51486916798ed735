"""Files the user names are read with a bound (orchestrator/files.py, the one reader; the
record reader of GroundMotion; the native runtime's description-file reader): a pipe or a
device is refused without being opened for reading, a file over the limit before it is read
whole, a description file whose first bytes are not its header before the rest is read.

Memory is measured as the peak resident size of an ``mdof`` process (``ru_maxrss``) against
the same command on a small file: a bounded reader adds far less than the file's size.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from orchestrator import files
from orchestrator.errors import MdofError
from structure_fmu import ground

ROOT = Path(__file__).resolve().parents[1]
BIG = 512 * 2**20  # a sparse file: no disk used, 512 MiB read by a reader without a bound
PEAK = ("import resource, sys\n"
        "from orchestrator.cli.main import main\n"
        "code = main(sys.argv[1:])\n"
        "print('peak-kib', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, file=sys.stderr)\n"
        "sys.exit(code)\n")


def _sparse(path: Path, size: int = BIG, head: bytes = b"") -> Path:
    path.write_bytes(head)
    os.truncate(path, size)
    return path


def _mdof(args: list[str], cwd: Path) -> tuple[int, str, int]:
    """(exit code, the message lines, peak resident KiB) of ``mdof ARGS``."""
    p = subprocess.run([sys.executable, "-c", PEAK, *args], cwd=cwd, capture_output=True,
                       text=True, timeout=120)
    lines = p.stderr.strip().splitlines()
    peak = int(lines[-1].split()[1])
    return p.returncode, "\n".join(lines[:-1]), peak


def test_the_limits_are_one(tmp_path):
    assert ground.MAX_RECORD_BYTES == files.MAX_BYTES
    c = (ROOT / "orchestrator/export/native/mdof_data.c").read_text()
    shift = int(re.search(r"#define MDOF_MAX_FILE \(\(size_t\)(\d+) << 20\)", c).group(1))
    assert shift << 20 == files.MAX_BYTES


def test_a_pipe_a_device_and_a_huge_file_are_refused_before_reading(tmp_path):
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)  # no writer: opening it would block for ever
    for path, why in ((fifo, "not a regular file"), (Path("/dev/zero"), "not a regular file"),
                      (_sparse(tmp_path / "big.toml"), f"more than the {files.MAX_BYTES} bytes"),
                      (tmp_path, "is a folder")):
        with pytest.raises(MdofError, match=why):
            files.read_text(path)
    with pytest.raises(MdofError, match="does not start with"):
        files.read_bytes(_sparse(tmp_path / "zeros.txt", 10), head=b"mdof-description")
    assert files.read_bytes(_sparse(tmp_path / "ok.txt", 3, b"abc"), head=b"ab") == b"abc"


@pytest.mark.parametrize("args, why", [
    (["run", "big.toml"], f"big.toml: {BIG} bytes, more than the {files.MAX_BYTES} bytes"),
    (["run", "uncontrolled", "--set", "ground.record=big.csv", "--set", "experiment.stop=0.01"],
     f"big.csv: {BIG} bytes, more than the {files.MAX_BYTES} bytes a record file may have"),
    (["calibrate", "uncontrolled", "--targets", "big.csv", "--fit", "frame.K[1,1]=3e6:4e6"],
     f"big.csv: {BIG} bytes, more than"),
])
def test_a_huge_file_is_one_line_and_not_read(tmp_path, fmu_dir, args, why):
    """Before: each was read whole (the record: 300 MB resident for 100 MB) before a message
    about its content (``fewer than 2 samples``, a TOML error)."""
    _sparse(tmp_path / "big.toml")
    _sparse(tmp_path / "big.csv")
    code, err, peak = _mdof([*args, "--out", "o"], tmp_path)
    assert code == 2 and len(err.splitlines()) == 1 and why in err, err
    assert peak < BIG // 2**10 // 2, peak  # far less than the file
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("value", ["/dev/zero", "fifo"])
def test_a_file_parameter_naming_a_pipe_or_a_device_is_refused(tmp_path, fmu_dir, value):
    os.mkfifo(tmp_path / "fifo")
    code, err, _ = _mdof(["run", "uncontrolled", "--set", f"ground.record={value}",
                          "--set", "experiment.stop=0.01", "--out", "o"], tmp_path)
    assert code == 2 and err == f"mdof: error: {value}: not a regular file (a pipe or a device "\
        "is not read)", err


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no gcc")
@pytest.mark.parametrize("head, why", [
    (b"", "not a description file (it does not start with 'mdof-description')"),
    (b"mdof-description 1\n", "64 MiB or more: not a description file"),
])
def test_the_native_runtime_reads_a_description_file_with_a_bound(tmp_path, fmu_dir, head, why):
    """Before: the C runtime read the whole file (any size, /dev/zero for ever) before its
    first word was checked."""
    from orchestrator.export import native
    from orchestrator.export.models import core_by_model

    f2, _ = native.step_fmus(core_by_model("Frame"), 1e-3)
    small = tmp_path / "small.txt"
    small.write_bytes(head or b"x")
    _sparse(tmp_path / "big.txt", head=head)
    runs = {}
    for name in ("small.txt", "big.txt"):
        runs[name] = _mdof(["run", "uncontrolled", "--set", f"frame.fmu={f2}", "--set",
                            f"frame.description_file={tmp_path / name}", "--set",
                            "experiment.stop=0.01", "--out", "o"], tmp_path)
    code, err, peak = runs["big.txt"]
    assert code == 2 and len(err.splitlines()) == 1 and why in err, err
    grown = (peak - runs["small.txt"][2]) * 2**10
    assert grown < (2 * files.MAX_BYTES if head else 8 * 2**20), grown  # never the whole file
