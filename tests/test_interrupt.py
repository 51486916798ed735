"""SIGINT / SIGTERM during ``mdof run``: the current step finishes, everything computed so far is
written consistently (as many rows as summary.json says), exit 130 / 143, no temporary folder
left. The three points (initialization, mid-run, while writing) are reached through the test
hook ``MDOF_TEST_HOOK`` (orchestrator.cosim.interrupt), not by timing."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest


@pytest.mark.parametrize("point", ["init", "step", "write"])
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupted_run_writes_what_it_computed(tmp_path, point, sig):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    out = tmp_path / "out"
    env = {**os.environ, "MDOF_TEST_HOOK": point, "TMPDIR": str(tmp)}
    p = subprocess.Popen([sys.executable, "-m", "orchestrator", "run", "uncontrolled", "--set",
                          "experiment.stop=4", "--out", str(out), "--no-progress"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    line = p.stderr.readline()
    assert line.strip() == f"mdof-test-hook: {point}", line + p.stderr.read()
    p.send_signal(sig)
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode == 128 + sig, stderr
    assert "Traceback" not in stderr + stdout
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and f"interrupted by {sig.name}" in lines[0], stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    rows = (out / "results.csv").read_text().splitlines()
    assert len(rows) == 1 + summary["rows"] and summary["rows"] >= 1
    last = float(rows[-1].split(",")[0])
    assert last == pytest.approx(summary["t_last"]) and last < 4.0
    assert all(len(r.split(",")) == len(rows[0].split(",")) for r in rows)
    if point == "step":
        assert summary["t_last"] >= 2.0 - 0.3
    assert sorted(f.name for f in out.iterdir()) == ["displacements.png", "results.csv",
                                                     "run.json", "summary.json"]
    assert not list(Path(tmp).glob("mdof_*")), list(Path(tmp).iterdir())
