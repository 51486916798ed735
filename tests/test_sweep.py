"""``mdof sweep``: sweep files, the Dask engine, resume, failures, an external scheduler."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from orchestrator.cli.main import main
from orchestrator.cosim import master
from orchestrator.cosim.scenario import parse_value
from orchestrator.errors import MdofError
from orchestrator.sweep import engine as sw
from orchestrator.sweep import worker as sweep_worker


def _sweep_file(folder: Path, text: str, name: str = "s.toml") -> Path:
    p = folder / name
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def record(tmp_path_factory) -> Path:
    """A two-column CSV record (time s, acceleration g): a 0.1 g, 2.2 Hz burst."""
    d = tmp_path_factory.mktemp("rec")
    t = np.arange(0.0, 2.0, 0.01)
    ag = 0.1 * np.sin(2 * np.pi * 2.2 * t) * (t < 1.0)
    p = d / "burst.csv"
    p.write_text("time,ag\n" + "\n".join(f"{a:.3f},{b:.9f}" for a, b in zip(t, ag, strict=True)))
    return p


# -- sweep files ----------------------------------------------------------------------------

def test_grid_zip_ranges(tmp_path):
    s = sw.load(_sweep_file(tmp_path, """
scenario = "uncontrolled"
set = ["experiment.stop=1.0"]
zip = [["ground.scale", "frame.x0[1]"]]
[axes]
"delay.frame.ag" = { start = 0.0, stop = 0.004, step = 0.002 }
"ground.scale" = { start = 1e-3, stop = 1e-1, num = 3, log = true }
"frame.x0[1]" = [0.0, 0.001, 0.002]
"ground.step_multiple" = { start = 1, stop = 2, step = 1 }
"""))
    assert s.axes == ["delay.frame.ag", "ground.scale", "frame.x0[1]", "ground.step_multiple"]
    assert len(s.points) == 3 * 3 * 2  # the zipped pair counts once
    first, last = s.points[0], s.points[-1]
    assert first.values == {"delay.frame.ag": 0.0, "ground.scale": 0.001, "frame.x0[1]": 0.0,
                            "ground.step_multiple": 1}
    assert last.values == {"delay.frame.ag": 0.004, "ground.scale": 0.1, "frame.x0[1]": 0.002,
                           "ground.step_multiple": 2}
    assert [p.values["ground.scale"] for p in s.points[:6:2]] == [0.001, 0.01, 0.1]
    assert isinstance(last.values["ground.step_multiple"], int)
    assert first.overrides == ("experiment.stop=1.0", "delay.frame.ag=0.0", "ground.scale=0.001",
                               "frame.x0[1]=0.0", "ground.step_multiple=1")
    assert len({p.id for p in s.points}) == len(s.points)


def test_grids_are_concatenated_and_scenario_is_an_axis(tmp_path):
    s = sw.load(_sweep_file(tmp_path, """
[[grid]]
name = "a"
scenario = "uncontrolled"
axes = { "ground.scale" = [0.1, 0.2] }
[[grid]]
name = "b"
set = ["ground.scale=0.3"]
axes = { scenario = ["uncontrolled", "uncontrolled-whitenoise"] }
"""))
    assert [(p.grid, p.scenario) for p in s.points] == [
        ("a", "uncontrolled"), ("a", "uncontrolled"), ("b", "uncontrolled"),
        ("b", "uncontrolled-whitenoise")]
    assert s.points[3].overrides == ("ground.scale=0.3",)


@pytest.mark.parametrize("text, message", [
    ('scenario = "uncontrolled"\nzip = true\n[axes]\n"ground.scale" = [1, 2]\n'
     '"frame.x0[1]" = [0.0]\n', "differ in length"),
    ('scenario = "uncontrolled"\nzip = [["ground.x"]]\n[axes]\n"ground.scale" = [1]\n',
     "'ground.x' is not an axis"),
    ('scenario = "uncontrolled"\ntypo = 1\n[axes]\n"ground.scale" = [1]\n', "unknown key 'typo'"),
    ('scenario = "nosuch"\n[axes]\n"ground.scale" = [1]\n', "unknown scenario 'nosuch'"),
    ('scenario = "uncontrolled"\n[axes]\n"scale" = [1]\n', "an axis is a --set key"),
    ('scenario = "uncontrolled"\n[axes]\n"ground.scale" = { start = 0, stop = 1 }\n',
     "either 'step' or 'num'"),
    ('scenario = "uncontrolled"\n[axes]\n"ground.scale" = []\n', "non-empty list"),
    # (was: every point failed, exit 1) a parameter the model does not have, refused at once
    ('scenario = "ioc-closed-35ms"\n[axes]\n"controller.Q_over_RR" = [1, 2]\n',
     "controller.Q_over_RR: controller (IocClosedLoop) has no parameter 'Q_over_RR'; did you "
     "mean controller.Q_over_R?"),
    ('scenario = "uncontrolled"\nset = ["frame.nope=1"]\n[axes]\n"ground.scale" = [1]\n',
     "frame.nope: frame (Frame) has no parameter 'nope'"),
])
def test_bad_sweep_files(tmp_path, text, message):
    with pytest.raises(MdofError, match=message.replace("(", r"\(").replace(")", r"\)")):
        sw.load(_sweep_file(tmp_path, text))


@pytest.mark.parametrize("value", [0.1, 1e-05, 3, True, float("inf"), 'a\\b "q" é', 2.5e9])
def test_literal_round_trips_through_set_syntax(value):
    assert parse_value(sw.literal(value)) == value


def test_shipped_sweeps_resolve():
    assert "smoke" in sw.list_sweeps() and "ioc-fig5-11" in sw.list_sweeps()
    assert len(sw.load("smoke").points) <= 8
    for name in sw.list_sweeps():
        s = sw.load(name)
        tasks, unresolved, refs = sw.plan_tasks(s)
        assert not unresolved, unresolved
        assert len(refs) == len(s.points)


def test_worker_runs_from_its_own_copies_of_the_files(tmp_path, record, fmu_dir):
    """The task carries the record: the client's file may be gone when the worker runs it."""
    rec = tmp_path / "moved.csv"
    rec.write_bytes(record.read_bytes())
    task, _ = sw.prepare("uncontrolled", ["experiment.stop=1.0", f"ground.record={sw.literal(str(rec))}"])
    blobs = task.blobs
    rec.unlink()
    row = sweep_worker.run_task(sw._payload(task), blobs)
    rec.write_bytes(record.read_bytes())
    direct = master.run("uncontrolled", ["experiment.stop=1.0", f"ground.record={rec}"])
    assert row["status"] == "ok", row["error"]
    assert row["peak:frame.x[3]"] == direct.peak("frame.x[3]") > 0


def test_unresolvable_point_is_recorded_in_process(tmp_path, fmu_dir):
    f = _sweep_file(tmp_path, """
scenario = "uncontrolled"
set = ["experiment.stop=0.2"]
[axes]
"frame.fmu" = ["Frame", "no/such/Frame.fmu"]
""")
    res = sw.run(f, out=tmp_path / "out", workers=0, progress=False)
    assert list(res.table["status"]) == ["ok", "failed"]
    assert "FMU file not found: no/such/Frame.fmu" in res.table["error"][1]
    assert res.ran == 2  # the good point and its reference; the bad one never ran


def test_resume_reruns_a_point_whose_file_changed(tmp_path, record, fmu_dir):
    for n in ("a.csv", "b.csv"):
        (tmp_path / n).write_bytes(record.read_bytes())
    f = _sweep_file(tmp_path, """
scenario = "uncontrolled"
set = ["experiment.stop=0.3"]
[axes]
"ground.record" = ["a.csv", "b.csv"]
""")
    first = sw.run(f, out=tmp_path / "out", workers=0, progress=False)
    assert first.ran == 4  # two points, two references (the same bytes, other file names)
    (tmp_path / "b.csv").write_text(record.read_text() + "\n2.000,0.0\n")  # one more sample
    again = sw.run(f, out=tmp_path / "out", workers=0, resume=True, progress=False)
    assert again.ran == 2  # point b and its reference: their record changed
    assert again.table["status"].tolist() == ["ok", "ok"]


def test_shipped_ioc_sweep_is_the_study_grid():
    from orchestrator.study.ioc_study import study_points

    study = {(p["scenario"], tuple(p["overrides"])) for p in study_points()}
    assert study == {(p.scenario, p.overrides) for p in sw.load("ioc-fig5-11").points}


def test_study_ioc_runs_through_the_sweep_engine(tmp_path, fmu_dir):
    """run_study (the sweep engine) against efficiency_metrics (plain master runs)."""
    from orchestrator.study.ioc_study import efficiency_metrics, run_study, study_points

    sets = ["experiment.stop=2.0"]
    pts = study_points(qr=[5e4], beta=[0.5], algorithms=["closed"], sets=sets)
    df = run_study(pts, jobs=1, sets=sets, out=tmp_path / "sweep")
    assert (tmp_path / "sweep" / "points.jsonl").is_file()
    assert list(df["status"]) == ["ok", "ok"]
    for p, (_, row) in zip(pts, df.iterrows(), strict=True):
        direct = efficiency_metrics(p["scenario"], p["overrides"])
        for k, v in direct.items():
            if k.startswith("peak:"):
                assert row[k] == v, k
            elif k != "status" and k != "message":
                assert row[k] == pytest.approx(v, rel=1e-12, abs=1e-12), k
    assert df["efficiency_pct"].iloc[0] != df["efficiency_pct"].iloc[1]


def test_cli_lists_and_refuses(capsys):
    assert main(["sweep"]) == 0
    assert "smoke" in capsys.readouterr().out
    assert main(["sweep", "nosuch"]) == 2
    assert "unknown sweep 'nosuch'" in capsys.readouterr().err


# -- on Dask --------------------------------------------------------------------------------

def test_local_cluster_equals_sequential_runs_bit_for_bit(tmp_path, record, fmu_dir):
    shutil_copy = tmp_path / record.name
    shutil_copy.write_bytes(record.read_bytes())
    f = _sweep_file(tmp_path, f"""
name = "twelve"
scenario = "uncontrolled"
set = ["experiment.stop=1.0"]
[axes]
"ground.record" = ["elcentro", "{record.name}"]
"ground.scale" = [0.2, 0.3, 0.4]
"delay.frame.ag" = [0.0, 0.005]
""")
    s = sw.load(f)
    assert len(s.points) == 12
    res = sw.run(s, out=tmp_path / "out", workers=2, outputs=True, progress=False)
    t = res.table
    assert list(t["status"]) == ["ok"] * 12
    assert res.ran == 12 + 6  # and one reference run per (record, scale)
    assert t["worker"].nunique() == 2  # two worker processes
    assert t["reused"].sum() >= 12 - 2  # instances reused after each worker's first run
    for p in s.points:
        seq = master.run(p.scenario, list(p.overrides))  # the same run, in this process
        got = pd.read_parquet(res.out / "points" / f"{p.id}.parquet")
        assert list(got.columns) == ["time", *seq.names]
        assert np.array_equal(got["time"].to_numpy(), seq.time)
        assert np.array_equal(got[seq.names].to_numpy(), seq.data)  # bit for bit
        row = t.iloc[p.index]
        for name, v in seq.summary()["variables"].items():
            assert row[f"peak:{name}"] == v["peak"]
        if p.values["delay.frame.ag"] == 0.0:  # the point is its own reference
            assert row["efficiency_pct"] == 0.0 and row["red_pct:frame.x[1]"] == 0.0
    # reductions are measured against the uncontrolled run of the same record and scale
    assert t["reference"].nunique() == 6
    back = pd.read_parquet(res.out / "results.parquet")
    assert back["peak:frame.x[3]"].tolist() == t["peak:frame.x[3]"].tolist()
    assert len(pd.read_csv(res.out / "results.csv")) == 12


@pytest.fixture(scope="module")
def cluster():
    from dask.distributed import LocalCluster

    c = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    yield c.scheduler_address
    c.close()


def test_failed_point_is_recorded_and_the_others_complete(tmp_path, cluster, fmu_dir):
    (tmp_path / "bad.fmu").write_bytes(b"this is not a zip archive")
    fmus = ", ".join(['"Frame"'] * 11 + ['"bad.fmu"'])
    scales = ", ".join(f"{0.05 * (i + 1):.2f}" for i in range(12))
    f = _sweep_file(tmp_path, f"""
scenario = "uncontrolled"
set = ["experiment.stop=0.5"]
zip = true
[axes]
"ground.scale" = [{scales}]
"frame.fmu" = [{fmus}]
""")
    res = sw.run(f, out=tmp_path / "out", scheduler=cluster, progress=False)
    t = res.table
    assert (t["status"] == "ok").sum() == 11
    bad = t.iloc[11]
    assert bad["status"] == "failed" and "not a valid FMU" in bad["error"]
    assert bad["worker"]  # it failed on a worker, where the file travelled
    assert np.isnan(bad["efficiency_pct"])


def test_resume_runs_only_the_missing_points(tmp_path, cluster, fmu_dir):
    f = _sweep_file(tmp_path, """
scenario = "uncontrolled"
set = ["experiment.stop=0.5"]
[axes]
"ground.scale" = [0.1, 0.2, 0.3, 0.4]
""")
    s = sw.load(f)
    out = tmp_path / "out"
    first = sw.run(s, out=out, scheduler=cluster, progress=False)
    assert first.ran == 4 + 4
    log = out / "points.jsonl"
    rows = [json.loads(line) for line in log.read_text().splitlines()]
    ids = [p.id for p in s.points]
    keep = [r for r in rows if r["id"] not in ids[2:]]  # points 2 and 3 never finished
    for r in keep:
        if r["id"] == ids[1]:
            r["status"] = "failed"  # and point 1 failed: it runs again
    log.write_text("".join(json.dumps(r) + "\n" for r in keep) + '{"id": "cut')
    again = sw.run(s, out=out, scheduler=cluster, resume=True, progress=False)
    assert again.ran == 3
    new = [json.loads(line)["id"] for line in log.read_text().splitlines()[len(keep) + 1:]]
    assert sorted(new) == sorted(ids[1:])
    assert list(again.table["status"]) == ["ok"] * 4
    assert again.table["peak:frame.x[1]"].tolist() == first.table["peak:frame.x[1]"].tolist()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_scheduler_option_runs_on_an_external_cluster(tmp_path, fmu_dir):
    dask = str(Path(sys.executable).parent / "dask")
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, env=env, cwd=tmp_path)]
    try:
        procs.append(subprocess.Popen([dask, "worker", addr, "--nthreads", "1", "--no-nanny",
                                       "--no-dashboard", "--host", "127.0.0.1"],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                      env=env, cwd=tmp_path))
        out = tmp_path / "out"
        rc = main(["sweep", "smoke", "--scheduler", addr, "--out", str(out), "--no-progress",
                   "--set", "experiment.stop=1.0"])
        assert rc == 0
        t = pd.read_csv(out / "results.csv")
        assert list(t["status"]) == ["ok"] * 8
        assert {w.rsplit(":", 1)[1] for w in t["worker"]} == {str(procs[1].pid)}
        # the frame, sensors, filter and controllers are linear: doubling the ground motion
        # (exactly, in binary) doubles every signal of a point and of its reference alike
        red = [c for c in t.columns if c.startswith("red_pct:")]
        assert len(red) == 9 and (t["efficiency_pct"] > 5).all()
        half, full = t[t["ground.scale"] == 0.25], t[t["ground.scale"] == 0.5]
        assert np.allclose(half[red].to_numpy(), full[red].to_numpy(), rtol=1e-12, atol=1e-12)
        assert t["reference"].nunique() == 4
    finally:
        for p in reversed(procs):
            p.terminate()
        deadline = time.monotonic() + 20
        for p in procs:
            try:
                p.wait(timeout=max(deadline - time.monotonic(), 0.1))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def test_resume_reruns_points_whose_base_scenario_changed(tmp_path, fmu_dir):
    base = tmp_path / "base.toml"
    base.write_text('extends = "uncontrolled"\n[components.ground.parameters]\nscale = 0.25\n')
    f = _sweep_file(tmp_path, """
scenario = "base.toml"
set = ["experiment.stop=0.2"]
reference = false
[axes]
"ground.time_scale" = [1.0, 2.0]
""")
    out = tmp_path / "out"
    first = sw.run(f, out=out, workers=0, progress=False)
    assert first.ran == 2
    assert sw.run(f, out=out, workers=0, resume=True, progress=False).ran == 0
    base.write_text(base.read_text().replace("0.25", "0.5"))  # the base scenario's scale
    again = sw.run(f, out=out, workers=0, resume=True, progress=False)
    assert again.ran == 2
    peaks = again.table["peak:frame.x[3]"].to_numpy() / first.table["peak:frame.x[3]"].to_numpy()
    assert peaks == pytest.approx([2.0, 2.0], rel=1e-9)


def test_a_failed_reference_run_is_reported(tmp_path, fmu_dir, capsys):
    from orchestrator.cli.main import main

    f = _sweep_file(tmp_path, """
scenario = "uncontrolled"
set = ["experiment.stop=0.2"]
[reference]
scenario = "uncontrolled"
components = ["ground", "frame"]
[axes]
"frame.K[1,1]" = [2.7e6, -1e9]
""")
    # pythonfmu: the point resolves and its reference run fails when it runs (on the native
    # FMUs the design step refuses the point itself when it is resolved)
    code = main(["sweep", str(f), "--workers", "0", "--out", str(tmp_path / "o"), "--no-progress",
                 "--fmus", "pythonfmu"])
    out = capsys.readouterr().out
    assert code == 1
    assert "reference run" in out and "failed: points 1 have no reductions" in out


def test_a_task_that_raises_on_its_worker_is_a_failed_row():
    """A task that raises on its worker (as when the worker dies: the sweep's tasks
    themselves never raise) comes back from as_completed as (type, exception, traceback) and
    is recorded as a failed row naming the exception; a result is the row itself."""
    import operator
    import warnings

    from dask.distributed import Client, LocalCluster, as_completed

    t = sw.Task("p1", "point", {}, [], {})
    with warnings.catch_warnings():  # Dask's port notices, as in the sweep engine
        warnings.simplefilter("ignore")
        cluster = LocalCluster(n_workers=1, processes=False, dashboard_address=None)
    with cluster, Client(cluster) as client:
        futs = [client.submit(operator.truediv, 1, 0), client.submit(dict, id="p1", status="ok")]
        rows = {f.key: sw._row_of(t, f, res) for f, res in
                as_completed(futs, with_results=True, raise_errors=False)}
    bad, good = rows[futs[0].key], rows[futs[1].key]
    assert bad == {"id": "p1", "kind": "point", "status": "failed", "diverged": False,
                   "error": "ZeroDivisionError: division by zero"}
    assert good == {"id": "p1", "status": "ok"}
