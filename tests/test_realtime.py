"""Real-time pacing (``mdof run --realtime``): the absolute schedule and its statistics."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest

import orchestrator
from orchestrator.cosim.realtime import Pacer


def test_the_pacer_keeps_an_absolute_schedule_without_catch_up_ahead():
    p = Pacer(0.002, 1.0, 30)
    t0 = time.perf_counter()
    starts = []
    for k in range(30):
        p.wait(k)
        starts.append(time.perf_counter() - t0)
        if k == 10:
            time.sleep(0.010)  # a slow step: the next points are overdue
    p.finish()
    s = p.summary()
    for k, t in enumerate(starts):
        assert t >= k * 0.002 - 1e-4  # never ahead of its due time
    assert p.late[11] > 0.007  # overdue after the slow step, run at once
    assert s["missed_deadlines"] >= 1 and s["points"] == 30
    assert s["lateness_max_ms"] >= 7.0 and s["achieved_factor"] == pytest.approx(1.0, rel=0.3)
    with pytest.raises(ValueError, match="> 0"):
        Pacer(0.001, 0.0, 1)


def test_a_paced_run_with_delays_and_multirate():
    # the delayed feedback loop of the LQR scenario, a controller at 5 ms, 0.5 s at factor 5
    r = orchestrator.run("lqr-3modes-35ms", ["experiment.stop=0.5",
                                             "controller.step_multiple=5"], realtime=5.0)
    rt = r.summary()["realtime"]
    assert r.ok and rt["points"] == 501 and rt["factor"] == 5.0
    assert r.wall_time_s >= 0.1 - 1e-3  # 0.5 simulated s at 5x
    assert rt["achieved_factor"] <= 5.0 * 1.01
    assert set(rt) >= {"lateness_mean_ms", "lateness_p99_ms", "lateness_max_ms",
                       "missed_deadlines", "achieved_factor"}
    unpaced = orchestrator.run("lqr-3modes-35ms", ["experiment.stop=0.5",
                                                   "controller.step_multiple=5"])
    assert (unpaced.data == r.data).all()  # pacing changes timing only


def test_cli_realtime(tmp_path):
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "orchestrator", "run", "uncontrolled",
                        "--set", "experiment.stop=0.2", "--realtime", "4", "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "paced at 4: lateness mean" in r.stdout
    s = json.loads((out / "summary.json").read_text())
    assert s["realtime"]["factor"] == 4.0 and s["realtime"]["points"] == 201
    bad = subprocess.run([sys.executable, "-m", "orchestrator", "run", "uncontrolled",
                          "--realtime", "0", "--out", str(tmp_path / "x")],
                         capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "--realtime: 0: expected a number >= 1e-06" in bad.stderr


def test_a_paced_c_run_writes_off_thread_and_equals_the_python_loop(tmp_path):
    """3001 points at factor 20: full chunks go to the writer thread (double buffer) while C
    steps on; the streamed file equals the unpaced Python loop's, byte for byte."""
    from orchestrator.cosim import master
    from orchestrator.cosim.output import CsvSink

    files = {}
    for engine, factor in (("c", 20.0), ("python", None)):
        out = tmp_path / engine
        out.mkdir()
        r = master.run("uncontrolled", ["experiment.stop=3"], sink=CsvSink(out),
                       realtime=factor, engine=engine)
        assert r.ok and r.engine == engine
        files[engine] = (out / "results.csv").read_bytes()
        if factor:
            rt = r.realtime
            assert rt["points"] == 3001 and rt["achieved_factor"] <= 20.0 * 1.01
            assert r.wall_time_s >= 3.0 / 20.0 - 1e-3
    assert files["c"] == files["python"] and files["c"].count(b"\n") == 3002


def test_realtime_priority_refused_says_so_in_one_line(tmp_path):
    """Without CAP_SYS_NICE / CAP_IPC_LOCK and with zero RLIMIT_RTPRIO: one line, the run
    goes on at normal priority."""
    import shutil

    if not (shutil.which("setpriv") and shutil.which("prlimit")):
        pytest.skip("needs setpriv and prlimit (util-linux)")
    drop = "-sys_nice,-ipc_lock"
    r = subprocess.run(["setpriv", f"--inh-caps={drop}", f"--bounding-set={drop}", "prlimit",
                        "--rtprio=0", "--memlock=65536", "--", sys.executable, "-m",
                        "orchestrator", "run", "uncontrolled", "--set", "experiment.stop=0.1",
                        "--realtime", "1", "--realtime-priority", "--out", str(tmp_path / "o"),
                        "--no-progress"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if "--realtime-priority" in ln]
    assert len(lines) == 1 and "SCHED_FIFO" in lines[0] and "refused" in lines[0]
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["realtime"]["points"] == 101
    bad = subprocess.run([sys.executable, "-m", "orchestrator", "run", "uncontrolled",
                          "--realtime-priority"], capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "--realtime-priority needs --realtime" in bad.stderr


def test_realtime_priority_with_the_python_loop_says_it_is_not_applied(tmp_path):
    """(was: silently ignored) --realtime-priority where the Python loop runs (--engine
    python): one line, as for a refused priority, and the run goes on; with the compiled
    engine no such line."""
    lines = {}
    for engine in ("python", "c"):
        r = subprocess.run([sys.executable, "-m", "orchestrator", "run", "uncontrolled", "--set",
                            "experiment.stop=0.05", "--realtime", "1", "--realtime-priority",
                            "--engine", engine, "--out", str(tmp_path / engine), "--no-progress"],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        lines[engine] = [ln for ln in r.stderr.splitlines() if "--realtime-priority" in ln]
    assert len(lines["python"]) == 1 and "not applied" in lines["python"][0] \
        and "Python loop" in lines["python"][0], lines
    assert not [ln for ln in lines["c"] if "not applied" in ln], lines


def test_the_paced_loop_takes_no_page_fault_with_realtime_priority(tmp_path):
    """summary.json's realtime counts the stepping thread's page faults in the paced loop
    (getrusage RUSAGE_THREAD, inside the compiled engine): none with --realtime-priority
    (mlockall: every page resident before the first deadline). Without the flag the count is
    the allocator's luck (0 to 49 here: pages of the per-point arrays touched first in the
    loop), so only its presence is checked. Needs SCHED_FIFO and mlockall granted (root, or
    CAP_SYS_NICE and CAP_IPC_LOCK)."""
    got = {}
    for flag in ([], ["--realtime-priority"]):
        out = tmp_path / ("prio" if flag else "plain")
        r = subprocess.run([sys.executable, "-m", "orchestrator", "run", "lqr-3modes-35ms",
                            "--set", "experiment.stop=30", "--realtime", "100", *flag, "--out",
                            str(out), "--no-progress"], capture_output=True, text=True,
                           timeout=300)
        assert r.returncode == 0, r.stderr
        if "refused" in r.stderr:
            pytest.skip("SCHED_FIFO / mlockall not granted here")
        got[bool(flag)] = json.loads((out / "summary.json").read_text())["realtime"]
    assert got[True]["minor_faults"] == 0 and got[True]["major_faults"] == 0, got
    assert isinstance(got[False]["minor_faults"], int), got


def test_a_paced_run_whose_writer_fails_stops_with_the_rows_written(tmp_path):
    """The writer thread's second chunk fails (a full disk, injected into the sink): C is
    told (mdof_chunk_abort), returns R_ABORTED at its next hand-off, and the run ends in one
    MdofError naming the rows written, which stay in the .part file; no row is lost or
    written twice."""
    import errno

    from orchestrator.cosim import master
    from orchestrator.cosim.output import CsvSink
    from orchestrator.cosim.recorder import CHUNK
    from orchestrator.errors import MdofError

    class Full(CsvSink):
        def _write(self, t, rows, trows):
            if self.n >= CHUNK:
                raise OSError(errno.ENOSPC, "No space left on device")
            super()._write(t, rows, trows)

    sink = Full(tmp_path)
    with pytest.raises(MdofError, match=f"failed after {CHUNK} rows: .*No space left"):
        master.run("uncontrolled", ["experiment.stop=5"], sink=sink, realtime=5.0,
                   engine="c")
    rows = (tmp_path / ".results.csv.part").read_text().splitlines()
    assert rows[0].startswith("time,") and len(rows) == 1 + CHUNK
    assert [float(r.split(",")[0]) for r in rows[1:]] == pytest.approx(
        [k * 1e-3 for k in range(CHUNK)], abs=1e-12)
    assert not (tmp_path / "results.csv").exists()
