"""Disk pre-flight: a run whose results.csv cannot fit is refused before it steps."""

from __future__ import annotations

import subprocess
import sys

from orchestrator.cosim import master
from orchestrator.cosim.output import CsvSink, estimate_bytes
from orchestrator.cosim.recorder import Columns


def test_a_run_that_cannot_fit_on_disk_is_refused_in_one_line(tmp_path):
    out = tmp_path / "big"
    r = subprocess.run([sys.executable, "-m", "orchestrator", "run", "uncontrolled", "--set",
                        "experiment.stop=1e9", "--out", str(out), "--no-progress"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "results.csv would take about" in lines[0]
    for fix in ("experiment.output_interval", "experiment.stop", "record"):
        assert fix in lines[0]
    assert "1000000000002 rows" in lines[0] and not (out / "results.csv").exists()


def test_the_estimate_is_near_the_real_size(tmp_path):
    r = master.run("uncontrolled", ["experiment.stop=2"], sink=CsvSink(tmp_path))
    size = (tmp_path / "results.csv").stat().st_size
    est = estimate_bytes(Columns(list(r.names)), len(r.time))
    assert size <= est <= 1.3 * size  # an upper estimate, not a wild one
