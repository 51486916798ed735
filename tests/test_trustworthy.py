"""The findings of the hostile pass over the newer commands (issue 25), one test each: the
silent wrong results, the tracebacks on user mistakes and the misleading answers, through the
command line (``main`` in this process, or a subprocess where signals or exit codes of the
process matter) and the Python API. Each failed on the code before its fix."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

import orchestrator
from orchestrator.cli.main import main
from orchestrator.cosim import scenario as sc
from orchestrator.cosim.realtime import Pacer
from orchestrator.errors import MdofError
from orchestrator.files import NON_FINITE, json_text
from orchestrator.study import calibration as cal
from structure_fmu.structure import C_SI, K_SI, M_SI, Structure

SHORT = ["experiment.stop=0.2"]


def _strict(text: str):
    """JSON as a strict parser reads it: NaN, Infinity and -Infinity are errors."""
    def bad(name):
        raise ValueError(f"not strict JSON: {name}")
    return json.loads(text, parse_constant=bad)


def _one_line(capsys, argv: list[str], code: int = 2) -> str:
    rc = main(argv)
    cap = capsys.readouterr()
    err = cap.err.strip()
    assert rc == code, (rc, err, cap.out[-300:])
    assert len(err.splitlines()) == 1 and err.startswith("mdof"), err
    assert "Traceback" not in cap.out + cap.err
    return err


# -- silent wrong results -----------------------------------------------------------------------
def test_a_parameter_set_that_reaches_no_component_is_refused(capsys, tmp_path, fmu_dir):
    (tmp_path / "stiff.toml").write_text('description = "x"\n[values]\n"K[1,1]" = 1e7\n')
    for apply in ("", "apply_to = []\n"):
        (tmp_path / "s.toml").write_text(
            'extends = "uncontrolled"\n[experiment]\nstop = 0.1\n'
            f'[parameter_sets.stiff]\nfile = "stiff.toml"\n{apply}')
        err = _one_line(capsys, ["run", str(tmp_path / "s.toml"), "--out", str(tmp_path / "o")])
        assert "parameter set 'stiff' reaches no component" in err
        assert not (tmp_path / "o").exists()


def test_the_api_applies_overrides_or_refuses_them(fmu_dir):
    s = sc.load("uncontrolled", SHORT)
    with pytest.raises(MdofError, match="a resolved Scenario takes no overrides"):
        orchestrator.run(s, ["ground.scale=0.5"])
    double = orchestrator.run("uncontrolled", [*SHORT, "ground.scale=0.5"])  # 0.25 in the file
    base = orchestrator.run(s)
    assert double.peak("frame.x[3]") == pytest.approx(2 * base.peak("frame.x[3]"), rel=1e-9)
    for bad in ("ground.scale=0.5", [1.0], (x for x in ["a=1"])):
        with pytest.raises(MdofError, match="overrides: expected a list"):
            orchestrator.run("uncontrolled", bad)
    for bad in (3, None, b"uncontrolled", True):
        with pytest.raises(MdofError, match="scenario: expected"):
            orchestrator.run(bad)
    for bad in (0, -1.0, float("inf"), float("nan"), 1e-300, "fast"):
        with pytest.raises(MdofError, match="realtime"):
            orchestrator.run("uncontrolled", SHORT, realtime=bad)


def test_build_native_set_without_scenario_is_refused(tmp_path):
    r = subprocess.run([sys.executable, "-m", "orchestrator", "build", "--native", "--set",
                        "frame.K[1,1]=1e7", "--dest", str(tmp_path / "n")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and r.stdout == "", r.stdout
    assert r.stderr.count("\n") == 1 and "--set frame.K[1,1]=1e7: needs --scenario" in r.stderr
    assert not (tmp_path / "n").exists()  # refused before anything is built


# -- tracebacks on user mistakes ----------------------------------------------------------------
TARGETS = "variable,metric,value,weight\n"
FIT = ["--fit", "frame.modal_damping[1]=0.002:0.2", "--set", "frame.damping=modal"]


@pytest.mark.parametrize("name, data, fragment", [
    ("long.csv", TARGETS + "frame.x[1],peak,0.01,1,9\n", "row 1: 5 fields, the header has 4"),
    ("short.csv", TARGETS + "frame.x[1],peak\n", "row 1: 2 fields, the header has 4"),
    ("latin1.csv", (TARGETS + "frame.x[1],peak,0.01,1 # caf\xe9\n").encode("latin-1"),
     "not UTF-8 text"),
    ("negative.csv", TARGETS + "frame.x[1],peak,-0.005,1\n", "a target must be > 0"),
    ("nan.csv", TARGETS + "frame.x[1],peak,nan,1\n", "value"),
])
def test_bad_targets_files_are_one_line(capsys, tmp_path, fmu_dir, name, data, fragment):
    p = tmp_path / name
    p.write_bytes(data if isinstance(data, bytes) else data.encode())
    err = _one_line(capsys, ["calibrate", "uncontrolled", "--targets", str(p), *FIT,
                             "--out", str(tmp_path / "o")])
    assert fragment in err and str(p) in err


def test_a_targets_header_with_a_bom_is_read():
    text = "\ufeffvariable,metric,value,weight\nframe.x[1],peak,0.0054,1\n"
    p = Path(os.environ.get("TMPDIR", "/tmp")) / f"bom-{os.getpid()}.csv"
    p.write_text(text, encoding="utf-8")
    try:
        (t,) = cal.read_targets(p)
    finally:
        p.unlink()
    assert (t.variable, t.metric, t.value, t.weight) == ("frame.x[1]", "peak", 0.0054, 1.0)


def test_a_parameter_set_file_that_is_not_utf8_is_one_line(capsys, tmp_path, fmu_dir):
    (tmp_path / "set.toml").write_bytes('description = "caf\xe9"\n[values]\n'.encode("latin-1"))
    (tmp_path / "s.toml").write_text('extends = "uncontrolled"\n[parameter_sets.p]\n'
                                     'file = "set.toml"\napply_to = ["frame"]\n')
    for cmd in (["run", str(tmp_path / "s.toml")], ["analyze", str(tmp_path / "s.toml")],
                ["export-ssp", str(tmp_path / "s.toml"), "-o", str(tmp_path / "x.ssp")]):
        err = _one_line(capsys, cmd)
        assert "set.toml: not UTF-8 text (byte 18)" in err


@pytest.mark.parametrize("value", ["1e-300", "1e300", "inf", "nan", "0", "-1"])
def test_extreme_realtime_factors_are_one_line(capsys, value):
    err = _one_line(capsys, ["run", "uncontrolled", "--realtime", value])
    assert f"argument --realtime: {value}: expected a number >= 1e-06 and <= 1e+06" in err


@pytest.mark.parametrize("argv", [
    ["analyze", "uncontrolled", "--out"], ["calibrate", "uncontrolled", "--targets",
                                           "table-5-iii-uncontrolled", *FIT, "--out"],
    ["sweep", "smoke", "--out"], ["build", "--dest"], ["build3", "--dest"],
    ["study", "ioc", "--out"], ["run", "uncontrolled", "--out"]])
def test_every_destination_under_a_file_is_one_line(capsys, tmp_path, fmu_dir, argv):
    f = tmp_path / "file.txt"
    f.write_text("x")
    assert f"{argv[-1]} {f}: is a file, not a folder" in _one_line(capsys, [*argv, str(f)])
    assert f"{f} is a file, not a folder" in _one_line(capsys, [*argv, str(f / "sub")])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt"]


# -- misleading or unusable answers -------------------------------------------------------------
def test_fit_keys_split_at_commas_outside_brackets():
    assert cal.parse_fit("frame.K[1,1]=1e6:1e7").keys == ["frame.K[1,1]"]
    assert cal.parse_fit("frame.K[1,2], frame.K[2,1]=-1e6:0").keys == ["frame.K[1,2]",
                                                                      "frame.K[2,1]"]
    assert cal.parse_fit("frame.modal_damping[2],frame.modal_damping[3]=0.001:0.3").keys == [
        "frame.modal_damping[2]", "frame.modal_damping[3]"]
    for bad in ("frame.K[1,1=1:2", "frame.K[1,1]]=1:2", "a,,b=1:2", ",a=1:2"):
        with pytest.raises(MdofError, match="--fit"):
            cal.parse_fit(bad)


def test_stiffness_is_calibrated_and_the_structure_set_file_is_usable(capsys, tmp_path, fmu_dir):
    """frame.K[1,1] fitted through the structure set (apply_to = ["frame"] in uncontrolled):
    the fit recovers the truth, and the written file applies to the frame as it is."""
    sets = ["experiment.stop=1.0"]
    k11 = float(1.1 * K_SI[0, 0])
    truth = orchestrator.run("uncontrolled", [*sets, f"frame.K[1,1]={k11!r}"])
    t = tmp_path / "t.csv"
    t.write_text("variable,metric,value,weight\n" + "".join(
        f"frame.{q}[{i}],peak,{truth.peak(f'frame.{q}[{i}]')!r},1\n"
        for q in ("x", "a") for i in (1, 2, 3)))
    out = tmp_path / "cal"
    rc = main(["calibrate", "uncontrolled", "--targets", str(t), "--no-progress",
               "--fit", f"structure.K[1,1]={float(0.9 * K_SI[0, 0])!r}:{float(1.3 * K_SI[0, 0])!r}",
               *(x for s in sets for x in ("--set", s)), "--max-evaluations", "30",
               "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    c = _strict((out / "calibration.json").read_text())
    assert c["fitted"]["structure.K[1,1]"] == pytest.approx(k11, rel=1e-4)
    (f,) = out.glob("parameter-set-*.toml")
    data = tomllib.loads(f.read_text())
    assert data["apply_to"] == ["frame"]
    (tmp_path / "use.toml").write_text(f'extends = "uncontrolled"\n[parameter_sets.fitted]\n'
                                       f'file = "{f}"\n')
    used = orchestrator.run(str(tmp_path / "use.toml"), sets)
    assert used.peak("frame.x[3]") == pytest.approx(truth.peak("frame.x[3]"), rel=1e-3)


def _classical_c(zeta: np.ndarray) -> np.ndarray:
    """C = M Phi diag(2 zeta omega) Phi^T M, written here from the definition (any zeta)."""
    w2, phi = sla.eigh(K_SI, M_SI)
    return M_SI @ phi @ np.diag(2 * zeta * np.sqrt(w2)) @ phi.T @ M_SI


def test_the_frame_core_reports_an_overdamped_mode():
    """Classical damping with mode 2 overdamped: each mode keeps its undamped frequency and
    its own damping ratio (the definition), mode 2 with two real poles."""
    zeta = np.array([0.02, 1.5, 0.05])
    m = Structure(C=_classical_c(zeta)).modal
    w = np.sqrt(sla.eigh(K_SI, M_SI, eigvals_only=True))
    np.testing.assert_allclose(m.damping, zeta, rtol=1e-9)
    np.testing.assert_allclose(m.frequency_hz, w / (2 * np.pi), rtol=1e-9)
    assert list(m.overdamped) == [False, True, False]
    assert np.all(m.poles[1].imag == 0) and np.all(m.poles[[0, 2], 0].imag > 0)
    # the analytic pair of an overdamped mode: -zeta w +- w sqrt(zeta^2 - 1)
    r = w[1] * np.sqrt(zeta[1] ** 2 - 1)
    np.testing.assert_allclose(sorted(m.poles[1].real), [-zeta[1] * w[1] - r, -zeta[1] * w[1] + r])
    base = Structure().modal  # Table 5-I: 2.24, 6.80, 11.49 Hz as before
    np.testing.assert_allclose(base.frequency_hz, [2.2366812, 6.8039506, 11.4867567], rtol=1e-7)


def test_run_and_analyze_agree_on_the_heavily_damped_frame(capsys, tmp_path, fmu_dir):
    c = C_SI.copy()
    c[0, 0] = 1e5
    ref = Structure(C=c).modal
    assert list(ref.overdamped) == [False, True, False]
    over = ["frame.C[1,1]=1e5"]
    rc = main(["run", "uncontrolled", *(x for s in [*SHORT, *over] for x in ("--set", s)),
               "--out", str(tmp_path / "o"), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 0 and "index" not in err, err
    summ = _strict((tmp_path / "o" / "summary.json").read_text())
    assert summ["status"] == "finished" and summ["stability"]["predicted"] == "stable"
    assert main(["analyze", "uncontrolled", "--set", over[0], "--json", "--no-margins"]) == 0
    r = _strict(capsys.readouterr().out)
    assert [m["mode"] for m in r["modes"]] == [1, 2, 3]
    assert r["modes"][1]["frequency_hz"] is None and "overdamped" in r["modes"][1]["note"]
    for i in (0, 2):
        assert r["modes"][i]["frequency_hz"] == pytest.approx(ref.frequency_hz[i], rel=1e-6)


def test_least_decaying_is_the_pole_of_largest_magnitude(capsys, fmu_dir):
    assert main(["analyze", "lqr-3modes-35ms", "--json", "--no-margins"]) == 0
    r = _strict(capsys.readouterr().out)
    assert "fastest" not in r
    rates = [p["rate_per_s"] for p in r["modes"] + r["other_poles"] if p["rate_per_s"] is not None]
    assert r["least_decaying"]["rate_per_s"] == pytest.approx(max(rates), abs=1e-9)


def test_a_sweep_set_names_files_relative_to_the_sweep_file(tmp_path):
    (tmp_path / "rec.csv").write_text("t,ag\n0,0\n")
    (tmp_path / "sw.toml").write_text('scenario = "uncontrolled"\nset = ["ground.record=rec.csv",'
                                      ' "ground.scale=0.5"]\n[axes]\n"ground.record" = ["rec.csv"]\n')
    from orchestrator.sweep.file import load

    (pt,) = load(tmp_path / "sw.toml").points
    want = json.dumps(str((tmp_path / "rec.csv").resolve()))
    assert pt.overrides[0] == f"ground.record={want}"  # the set's, as the axis'
    assert pt.overrides[-1] == f"ground.record={want}" and "ground.scale=0.5" in pt.overrides


def test_json_is_strict_with_a_note_for_non_finite_values():
    text = json_text({"a": float("inf"), "b": [1.0, float("nan")], "c": {"d": -np.inf}})
    d = _strict(text)
    assert d["a"] is None and d["b"] == [1.0, None] and d["c"]["d"] is None
    assert d[NON_FINITE]["values"] == {"/a": "inf", "/b/1": "nan", "/c/d": "-inf"}
    assert "null" in d[NON_FINITE]["note"]
    assert NON_FINITE not in _strict(json_text({"a": 1.0}))


def test_every_json_file_a_command_writes_is_strict(capsys, tmp_path, fmu_dir):
    assert main(["run", "uncontrolled", "--set", "experiment.stop=0.05", "--realtime", "1e6",
                 "--out", str(tmp_path / "run"), "--no-progress"]) == 0
    assert main(["analyze", "lqr-3modes-35ms", "--out", str(tmp_path / "an")]) == 0
    files = list(tmp_path.rglob("*.json"))
    assert {p.name for p in files} >= {"summary.json", "run.json", "analysis.json",
                                       "closed_loop.json"}
    for p in files:
        _strict(p.read_text())
    capsys.readouterr()


# -- interrupts during a paced wait -------------------------------------------------------------
def test_a_paced_wait_returns_within_50_ms_of_a_signal():
    flag: list[int] = []
    p = Pacer(10.0, 1.0, 3, flag)  # point 1 due 10 s after point 0
    p.wait(0)
    set_at = []
    threading.Timer(0.1, lambda: (set_at.append(time.perf_counter()), flag.append(15))).start()
    p.wait(1)
    assert time.perf_counter() - set_at[0] < 0.05
    assert p.late[1] == 0.0 and p.n == 2


def _paced_run(tmp_path: Path, signals: int) -> tuple[subprocess.Popen, Path, float]:
    """``mdof run`` paced so that every step waits 100 s, signalled once it is in the wait."""
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "orchestrator", "run", "uncontrolled",
                          "--realtime", "1e-5", "--out", str(out), "--no-progress"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.monotonic()
    while not (out / ".results.csv.part").exists():
        assert p.poll() is None and time.monotonic() - t0 < 120, p.stderr.read()
        time.sleep(0.05)
    time.sleep(1.0)  # in the wait for point 1
    t_sig = time.monotonic()
    for _ in range(signals):
        p.send_signal(signal.SIGTERM)
        time.sleep(0.01)
    p.wait(timeout=60)  # (before: up to 100 s, the wait for the next point)
    return p, out, time.monotonic() - t_sig


@pytest.mark.parametrize("signals", [1, 2])
def test_sigterm_during_a_long_paced_wait_is_honoured_and_keeps_the_results(tmp_path, signals):
    p, out, took = _paced_run(tmp_path, signals)
    err = p.stderr.read()
    assert p.returncode == 143 and "Traceback" not in err, err
    assert took < 30.0, took
    summ = _strict((out / "summary.json").read_text())
    assert summ["status"] == "interrupted" and summ["rows"] >= 1
    rows = (out / "results.csv").read_text().splitlines()
    assert len(rows) == 1 + summ["rows"]


def test_record_files_are_read_strictly(capsys, tmp_path, fmu_dir):
    """A ground-motion record (the other CSV the tool reads): a row with another number of
    columns is refused (was: the extra column dropped in silence), a BOM before the first
    sample keeps that sample (was: taken for a header and dropped), not UTF-8 is named."""
    from structure_fmu.ground import RecordError, read_csv

    (tmp_path / "bom.csv").write_bytes("\ufeff0,0.0\n0.01,0.1\n0.02,0.0\n".encode())
    r = read_csv(tmp_path / "bom.csv")
    np.testing.assert_array_equal(r.t, [0.0, 0.01, 0.02])
    (tmp_path / "l1.csv").write_bytes("t,ag\n0,0\n0.01,caf\xe9\n".encode("latin-1"))
    with pytest.raises(RecordError, match="not UTF-8 text"):
        read_csv(tmp_path / "l1.csv")
    (tmp_path / "cols.csv").write_text("t,ag\n0,0,1\n0.01,1\n0.02,0\n")
    err = _one_line(capsys, ["run", "uncontrolled", "--set", f"ground.record={tmp_path}/cols.csv",
                             "--set", "experiment.stop=0.02", "--out", str(tmp_path / "o")])
    assert "cols.csv:2: 3 columns, expected 2" in err


def test_the_public_api_refuses_malformed_arguments_in_one_line(tmp_path, fmu_dir):
    """Every public entry point: a wrong type or value is an MdofError (exit 2 from the command
    line), never a TypeError, an AttributeError or a Dask timeout."""
    from orchestrator.interop.ssp import export_ssp
    from orchestrator.sweep import engine as sw

    out = tmp_path / "o"
    fit = ["frame.modal_damping[1]=0.002:0.2"]
    calls = {
        "sweep workers -1": lambda: sw.run("smoke", out=out, workers=-1),
        "sweep workers 'x'": lambda: sw.run("smoke", out=out, workers="x"),
        "sweep overrides str": lambda: sw.run("smoke", overrides="a=1", out=out),
        "sweep 3": lambda: sw.run(3),
        "calibrate workers 0": lambda: cal.calibrate("uncontrolled", "t.csv", fit, workers=0),
        "calibrate targets 3": lambda: cal.calibrate("uncontrolled", 3, fit),
        "calibrate fits [3]": lambda: cal.calibrate("uncontrolled", "t.csv", [3]),
        "calibrate sets str": lambda: cal.calibrate("uncontrolled", "t.csv", fit, "a=1"),
        "export_ssp 3": lambda: export_ssp(3, tmp_path / "x.ssp"),
        "export_ssp sets str": lambda: export_ssp("uncontrolled", tmp_path / "x.ssp", "a=1"),
        "load overrides str": lambda: sc.load("uncontrolled", "ground.scale=1"),
        "load 3.0": lambda: sc.load(3.0),
    }
    for name, call in calls.items():
        with pytest.raises(MdofError) as e:
            call()
        assert "\n" not in str(e.value), name
    assert not out.exists() and not (tmp_path / "x.ssp").exists()


@pytest.mark.parametrize("value", ["frame.C[1,1]=1e300", "frame.K[1,1]=1e300",
                                   "frame.M[1,1]=1e-300"])
def test_run_and_analyze_refuse_an_uncomputable_frame_with_the_same_rule(capsys, tmp_path,
                                                                         fmu_dir, value):
    """Finite but huge matrices (was: an internal LinAlgError, exit 3, from run's preflight):
    refused in one line by the entry's physical range, for the run and the analysis alike;
    the core's own rule (beyond 1e100) stays for a Structure made directly."""
    rule = "is outside its range ["
    run = _one_line(capsys, ["run", "uncontrolled", "--set", value, "--set", "experiment.stop=0.1",
                             "--out", str(tmp_path / "o"), "--no-progress"])
    ana = _one_line(capsys, ["analyze", "uncontrolled", "--set", value])
    assert rule in run and run == ana
    with pytest.raises(ValueError, match="beyond 1e"):
        Structure(C=np.diag([1e300, 1.0, 1.0]))


@pytest.mark.parametrize("value, fragment", [
    ("experiment.stop=1e300", "1e+303 steps of 0.001 s, more than the 1e+12 a run can take"),
    ("experiment.step=1e-300", "experiment.step 1e-300 s is below 1e-09 s"),
])
def test_time_grids_no_run_can_take_are_refused(capsys, value, fragment):
    """(was: a run of 1e303 steps started; analyze printed a rate of 1e300 1/s)"""
    for cmd in ("run", "analyze"):
        assert fragment in _one_line(capsys, [cmd, "uncontrolled", "--set", value])


@pytest.mark.parametrize("argv, fragment", [
    (["run", "--realtime", "2"], "--realtime needs a scenario"),
    (["study", "ioc", "--table", "--qr", "5e4"], "--qr is for the Fig. 5-11 study, not --table"),
    (["sweep", "--out", "x"], "--out needs a sweep"),
    # the same words on either build
    (["study", "ioc", "--fmus", "pythonfmu", "--set", "frame.nope=1"],
     "--set frame.nope=1: ioc-open-35ms: frame.nope: frame (Frame) has no parameter 'nope'"),
    (["study", "ioc", "--native", "--set", "frame.nope=1"],
     "--set frame.nope=1: ioc-open-35ms: frame.nope: frame (Frame) has no parameter 'nope'"),
    # the probe runs the build the study will run (native here), and the pythonfmu one
    (["study", "ioc", "--set", "controller.beta=-3"],
     "controller.beta = -3 is outside its range [0, 100]"),
    (["study", "ioc", "--fmus", "pythonfmu", "--set", "controller.beta=-3"],
     "controller.beta = -3 is outside its range [0, 100]"),
])
def test_options_a_mode_would_ignore_are_refused(capsys, tmp_path, monkeypatch, fmu_dir, argv,
                                                 fragment):
    """(were: ignored in silence; the study ran every point into a failure, exit 0)"""
    monkeypatch.chdir(tmp_path)
    assert fragment in _one_line(capsys, argv)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("argv", [
    ["run", "uncontrolled", "--native"],
    ["analyze", "uncontrolled"],
    ["robust", "uncontrolled", "--vary", "frame.K=normal:0.1"],
    ["calibrate", "uncontrolled", "--targets", "table-5-iii-uncontrolled", "--fit",
     "frame.K[1,1]=1e6:3e6"],
    ["export-ssp", "uncontrolled"],
    ["build", "--native", "--scenario", "uncontrolled"],
])
def test_a_parameter_the_model_lacks_is_named_alike_by_every_command(capsys, tmp_path,
                                                                    monkeypatch, argv):
    """(were: "Frame: unknown parameter 'nope'" without the component; '"Frame: unknown
    parameter 'nope'"' in quotes; calibrate blamed the bound: "the model refuses
    frame.K[1,1]=1e+06") one line naming the component, the model and the parameter."""
    monkeypatch.chdir(tmp_path)
    out = ["--dest", str(tmp_path / "d")] if argv[0] == "build" else [
        "--out", str(tmp_path / ("o.ssp" if argv[0] == "export-ssp" else "o"))]
    err = _one_line(capsys, [*argv, "--set", "frame.nope=1", *out])
    assert err == "mdof: error: uncontrolled: frame.nope: frame (Frame) has no parameter 'nope'"
