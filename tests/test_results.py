"""`mdof run SCENARIO --out DIR`: the files it writes and what they hold."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import zipfile

import numpy as np
import pytest


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    cwd = tmp_path_factory.mktemp("cwd")
    r = subprocess.run([sys.executable, "-m", "orchestrator", "run", "uncontrolled", "--set",
                        "experiment.stop=3", "--set", "experiment.output_interval=0.002"],
                       capture_output=True, text=True, cwd=cwd, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stderr == ""  # no progress bar when stderr is not a terminal
    (out,) = (cwd / "results").iterdir()  # default: a timestamped folder under results/
    assert out.name.startswith("uncontrolled-")
    return out


def test_results_csv(run_dir):
    with open(run_dir / "results.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0][:3] == ["time", "ground.ag", "frame.x[1]"]
    data = np.array(rows[1:], dtype=float)
    assert data.shape[0] == 1501 and data[1, 0] == pytest.approx(0.002)


def test_summary_and_run_json(run_dir, fmu_dir):
    s = json.loads((run_dir / "summary.json").read_text())
    x3 = s["variables"]["frame.x[3]"]
    assert set(x3) == {"peak", "t_peak", "rms"} and x3["peak"] > 0
    assert s["diverged"] is False and s["steps"] == 3000 and s["wall_time_s"] > 0
    assert s["realtime_factor"] > 0
    info = json.loads((run_dir / "run.json").read_text())
    assert info["scenario"]["experiment"]["stop"] == 3.0
    assert info["scenario"]["components"]["ground"]["parameters"]["scale"] == 0.25
    with zipfile.ZipFile(fmu_dir / "Frame.fmu") as z:
        guid = z.read("modelDescription.xml").decode().split('guid="')[1].split('"')[0]
    assert info["fmus"]["frame"]["guid"] == guid and len(info["fmus"]["frame"]["sha256"]) == 64
    assert info["versions"]["fmpy"] and info["versions"]["numpy"]


def test_displacement_png(run_dir):
    png = (run_dir / "displacements.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_progress_bar_on_a_terminal(tmp_path):
    """Runs longer than 2 s draw a progress bar when stderr is a terminal (none otherwise,
    as the fixture above checks). Paced at 10x real time, the 30 s run takes 3 s on any
    machine (unpaced, a fast one ran 60 s of it in 2.26 s: too short to show the bar); the
    paced compiled engine writes its chunks on a writer thread, which draws the bar (it drew
    none before)."""
    import os
    import pty

    master, slave = pty.openpty()
    try:
        r = subprocess.run([sys.executable, "-m", "orchestrator", "run",
                            "lqr-3modes-35ms-whitenoise", "--set", "experiment.stop=30",
                            "--realtime", "10",
                            "--out", str(tmp_path / "o")], stdout=subprocess.PIPE,
                           stderr=slave, timeout=300)
        os.close(slave)
        chunks = []
        while True:
            try:
                data = os.read(master, 65536)
            except OSError:
                break
            if not data:
                break
            chunks.append(data)
    finally:
        os.close(master)
    assert r.returncode == 0
    wall = float(r.stdout.decode().split(" steps in ")[1].split(" s")[0])
    text = b"".join(chunks).decode(errors="replace")
    assert wall > 2.5, f"the run took {wall} s: too short to show a bar, lengthen it"
    assert "[" in text and "%" in text and "eta" in text, text[-500:]
