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
import time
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


def _sigint_at(point: str, argv: list[str]) -> str:
    """Run ``mdof ARGV`` with the test hook at ``point``, SIGINT it there; its stderr, after
    checking exit 130 and no traceback."""
    env = {**os.environ, "MDOF_TEST_HOOK": point}
    p = subprocess.Popen([sys.executable, "-m", "orchestrator", *argv],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    seen = []
    for line in p.stderr:  # progress lines may come first
        seen.append(line)
        if line.strip() == f"mdof-test-hook: {point}":
            break
    else:
        raise AssertionError("".join(seen))
    p.send_signal(signal.SIGINT)
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode == 130, stderr
    assert "Traceback" not in stderr + stdout
    return stderr



@pytest.mark.parametrize("argv, words", [
    (["sweep", "smoke", "--workers", "0"], "points done, table in {out}/results.csv (--resume "
                                            "runs the rest)"),
    (["study", "ioc", "--qr", "5e4", "--beta", "0", "--jobs", "1"],
     "study points done (their table in {out}/sweep/results.csv); the study was not written"),
    (["run"], "the report was not written; 1 of 22 runs done, their files in {out}/runs"),
])
def test_interrupted_batch_jobs_say_what_is_kept(tmp_path, argv, words):
    """SIGINT after a batch job's first row (hook ``sweep``): exit 130 and one line that says
    what is kept in the job's own terms (only mdof sweep has --resume), the table on disk."""
    out = tmp_path / "out"
    stderr = _sigint_at("sweep", [*argv, "--out", str(out)])
    last = stderr.strip().splitlines()[-1]
    assert last.startswith("mdof: interrupted by SIGINT: ") and words.format(out=out) in last, \
        stderr
    table = out / "runs" if argv[0] == "run" else out / "sweep" if argv[0] == "study" else out
    assert len((table / "points.jsonl").read_text().splitlines()) >= 1


def test_interrupted_robust_stops_and_writes_what_it_evaluated(tmp_path):
    """(was: mdof robust went on through every phase after Ctrl-C, then exited 130) SIGINT
    after the first chunk of samples (hook ``robust``): the evaluation stops, the later phases
    do not run, the files hold the samples evaluated, marked, and the exit is 130."""
    import pandas as pd

    out = tmp_path / "out"
    stderr = _sigint_at("robust", ["robust", "lqr-3modes-35ms", "--vary", "frame.K=normal:0.1",
                                   "--samples", "600", "--workers", "0", "--out", str(out)])
    assert stderr.strip().splitlines()[-1] == (
        "mdof: interrupted by SIGINT after the samples' evaluation: 250 of 600 samples "
        f"evaluated, written to {out} (robust.json: interrupted); what came after it did not "
        "run")
    doc = json.loads((out / "robust.json").read_text())
    assert doc["interrupted"] == {"signal": "SIGINT", "after": "the samples' evaluation",
                                  "not_evaluated": 350}
    lev = doc["summary"][0]
    assert lev["not_evaluated"] == 350 and lev["evaluated"] + lev["refused"] == 250
    assert "worst_case" not in doc and doc["worst_samples"] == []
    df = pd.read_parquet(out / "samples.parquet")
    assert len(df) == 600 and (df["error"] == "not evaluated: interrupted").sum() == 350


def test_interrupted_calibration_keeps_its_evaluations(tmp_path):
    """(was: `interrupted by SIGINT` and nothing kept: the --out folder removed) SIGINT in the
    first run of a fit (hook ``step``): exit 130, one line naming what is kept, the
    evaluations so far in interrupted.json, no parameter set (the fit did not finish)."""
    out = tmp_path / "out"
    stderr = _sigint_at("step", ["calibrate", "uncontrolled", "--targets",
                                 "table-5-iii-uncontrolled", "--set", "frame.damping=modal",
                                 "--fit", "frame.modal_damping[1]=0.002:0.2", "--no-progress",
                                 "--out", str(out)])
    assert stderr.strip().splitlines() == [
        "mdof: interrupted by SIGINT after 0 evaluations (1 runs): the evaluations so far in "
        f"{out / 'interrupted.json'}; no parameter set written (the fit did not finish)"]
    rec = json.loads((out / "interrupted.json").read_text())
    assert rec["interrupted"] == "SIGINT" and rec["runs"] == 1 and rec["history"] == []
    assert rec["fits"] == ["frame.modal_damping[1]"] and rec["best_so_far"] is None
    assert sorted(f.name for f in out.iterdir()) == ["interrupted.json"]


def test_interrupted_beyond_yield_study_writes_its_runs(tmp_path):
    """(was: an internal error, ZeroDivisionError: the interrupted base run's peak drift is 0
    and the next runs went on) SIGINT in the first run (hook ``step``): exit 130, one line,
    beyond_yield.json with the runs so far and the signal."""
    out = tmp_path / "out"
    stderr = _sigint_at("step", ["study", "beyond-yield", "--stop", "2", "--out", str(out)])
    assert stderr.strip().splitlines()[-1] == (
        "mdof: interrupted by SIGINT: 1 of 22 runs done (the last one cut short), in "
        f"{out / 'beyond_yield.json'}; the tables and the figure not written")
    doc = json.loads((out / "beyond_yield.json").read_text())
    assert doc["interrupted"] == "SIGINT" and [r["status"] for r in doc["runs"]] == ["interrupted"]
    assert sorted(f.name for f in out.iterdir()) == ["beyond_yield.json"]


#: every Dask-backed job, small, on an embedded LocalCluster of 2 worker processes; the hook
#: point where its first result is in (the report, the study and calibrate run batches of runs)
_DASK_JOBS = {
    "report": (["run", "--no-progress"], "sweep"),
    "study": (["study", "ioc", "--qr", "5e4", "--beta", "0", "--jobs", "2", "--stop", "1"],
              "sweep"),
    "sweep": (["sweep", "smoke", "--workers", "2", "--set", "experiment.stop=1"], "sweep"),
    "robust": (["robust", "lqr-3modes-35ms", "--vary", "frame.K=normal:0.1", "--samples", "750",
                "--workers", "2"], "robust"),
    "calibrate": (["calibrate", "uncontrolled", "--targets", "table-5-iii-uncontrolled", "--set",
                   "frame.damping=modal", "--set", "experiment.stop=1", "--fit",
                   "frame.modal_damping[1]=0.002:0.2", "--workers", "2", "--no-progress"],
                  "sweep"),
}
#: runs of the whole set: the teardown race behind the Dask traceback showed in about one run
#: of six, so the signal after the first result, mid-run, is sent twice in every run of the
#: suite; MDOF_TEST_REPEAT=N repeats the set N times (one set of 40: about 3 min on 2 cores at
#: load 4, 3-9 s a case)
REPEAT = int(os.environ.get("MDOF_TEST_REPEAT", "1"))
_QUIET = [pytest.param(job, when, sig, n, id=f"{job}-{when}-{sig.name}-{n}")
          for job in _DASK_JOBS for when in ("pool", "result", "close")
          for sig in (signal.SIGINT, signal.SIGTERM)
          for n in range(REPEAT * (2 if when == "result" else 1))]


@pytest.mark.parametrize("job, when, sig, rep", _QUIET)
def test_interrupted_dask_jobs_are_quiet(tmp_path, job, when, sig, rep):
    """(was: a Ctrl-C of the report printed the worker processes' KeyboardInterrupt tracebacks
    and the scheduler's lost-worker lines: the terminal signals the whole process group) The
    signal sent to the process group, as a terminal's Ctrl-C is, with the cluster up and idle
    (``pool``), after the first result (``result``), and again in the teardown after that
    (``close``, a second signal): exit 130 / 143, one ``mdof: interrupted by`` line last, no
    traceback and no ``distributed.`` log line, and no process of the group left behind."""
    argv, first = _DASK_JOBS[job]
    points = {"pool": ["pool"], "result": [first], "close": [first, "close"]}[when]
    env = {**os.environ, "MDOF_TEST_HOOK": ",".join(points)}
    p = subprocess.Popen([sys.executable, "-m", "orchestrator", *argv, "--out",
                          str(tmp_path / "out")], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, env=env, start_new_session=True)
    seen: list[str] = []
    try:
        for point in points:
            for line in p.stderr:
                seen.append(line)
                if line.strip() == f"mdof-test-hook: {point}":
                    os.killpg(p.pid, sig)
                    break
            else:
                raise AssertionError(f"no hook {point}: " + "".join(seen))
        stdout, stderr = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    stderr = "".join(seen) + stderr
    assert p.returncode == 128 + sig, stderr
    assert "Traceback" not in stderr + stdout, stderr
    assert not [ln for ln in stderr.splitlines() if "distributed." in ln], stderr
    assert stderr.strip().splitlines()[-1].startswith(f"mdof: interrupted by {sig.name}"), stderr
    for _ in range(100):  # the workers and the resource tracker go with their parent
        try:
            os.killpg(p.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        raise AssertionError(f"processes of group {p.pid} left behind")
