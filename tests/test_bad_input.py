"""Bad input: one line naming the file, key or variable; exit code 2; no traceback."""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from orchestrator.cli.main import main

UNC = """
name = "t"
[experiment]
stop = 0.1
[components.ground]
fmu = "GroundMotion"
[components.frame]
fmu = "Frame"
[[connections]]
from = "ground.ag"
to = "frame.ag"
"""


def run_cli(capsys, *args: str) -> tuple[int, str]:
    code = main(["run", *args, "--no-progress"])
    err = capsys.readouterr().err
    return code, err


def scenario(tmp_path: Path, text: str) -> str:
    p = tmp_path / "s.toml"
    p.write_text(text)
    return str(p)


def expect_error(capsys, args, *fragments):
    code, err = run_cli(capsys, *args)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mdof: error:"), err
    for f in fragments:
        assert f in lines[0], (f, lines[0])


def test_missing_scenario(capsys):
    expect_error(capsys, ["no-such-scenario"], "unknown scenario 'no-such-scenario'")
    expect_error(capsys, ["/tmp/does/not/exist.toml"], "not found", "exist.toml")


def test_toml_syntax_error(capsys, tmp_path):
    p = scenario(tmp_path, "name = \n[[broken")
    expect_error(capsys, [p], p, "TOML syntax error")


@pytest.mark.parametrize("edit, fragments", [
    (lambda s: s.replace('to = "frame.ag"', 'to = "nope.ag"'), ["unknown component 'nope'"]),
    (lambda s: s.replace('to = "frame.ag"', 'to = "frame.zz"'), ["frame", "no variable 'zz'"]),
    (lambda s: s + '\n[components.frame.parameters]\n"Q[1,1]" = 1.0\n',
     ["frame.Q[1,1]: frame (Frame) has no parameter 'Q[1,1]'"]),
    (lambda s: s.replace('fmu = "Frame"', 'fmu = "Framee"'), ["unknown FMU 'Framee'"]),
    (lambda s: s.replace('to = "frame.ag"', 'to = "frame.x[1]"'),
     ["frame.x[1] is a output", "output connected to an output"]),
    (lambda s: s + '\n[[connections]]\nfrom = "ground.ag"\nto = "frame.ag"\n',
     ["input frame.ag is fed twice"]),
    (lambda s: s.replace("[components.ground]", '[components.ground]\nparameters = { wn_seed = 1.5 }'),
     ["ground.wn_seed is Integer, got 1.5"]),
    (lambda s: s.replace("[components.ground]", '[components.ground]\nparameters = { record = 3 }'),
     ["ground.record is String, got 3"]),
    (lambda s: s.replace("stop = 0.1", "stop = 0.1\nstep = 0.0"), ["experiment.step must be > 0"]),
    (lambda s: s.replace("stop = 0.1", "stop = -1.0"), ["stop (-1.0) must be > start"]),
    (lambda s: s.replace('to = "frame.ag"', 'to = "frame.ag"\ndelay = -0.01'), ["negative delay"]),
    (lambda s: s.replace('to = "frame.ag"', 'to = "frame.ag"\ndelay = 0.0035'),
     ["delay 0.0035 s is not a multiple of the step 0.001 s"]),
    (lambda s: s.replace('fmu = "Frame"', 'fmu = "Frame"\nstep_multiple = 0'),
     ["step_multiple must be an integer >= 1"]),
    (lambda s: s.replace('fmu = "Frame"', 'fmu = "Frame"\nperiod = 0.0025'),
     ["period 0.0025 s is not a multiple of the step"]),
])
def test_bad_scenarios(capsys, tmp_path, edit, fragments):
    expect_error(capsys, [scenario(tmp_path, edit(UNC))], *fragments)


def test_bad_set_override(capsys):
    expect_error(capsys, ["uncontrolled", "--set", "nosuch.x=1"], "unknown component")
    expect_error(capsys, ["uncontrolled", "--set", "frame.K[1,1]"], "expected KEY=VALUE")


def _zip(path: Path, members: dict[str, bytes]) -> str:
    with zipfile.ZipFile(path, "w") as z:
        for n, data in members.items():
            z.writestr(n, data)
    return str(path)


@pytest.mark.parametrize("kind, fragment", [
    ("corrupt", "not a valid FMU (zip) archive"),
    ("nofmu", "not an FMU: no modelDescription.xml"),
    ("slip", "escapes the FMU folder"),
])
def test_bad_fmu_archives_are_refused(capsys, tmp_path, kind, fragment):
    fmu = tmp_path / "bad.fmu"
    if kind == "corrupt":
        fmu.write_bytes(b"PK\x03\x04 this is not a zip")
    elif kind == "nofmu":
        _zip(fmu, {"hello.txt": b"hi"})
    else:
        _zip(fmu, {"modelDescription.xml": b"<x/>", "../../evil.sh": b"echo"})
    p = scenario(tmp_path, UNC.replace('fmu = "Frame"', f'fmu = "{fmu}"'))
    expect_error(capsys, [p], str(fmu), fragment)
    assert not (tmp_path.parent / "evil.sh").exists()


def test_tripped_interlock_is_a_clean_reported_stop(tmp_path, cfmu):
    # the acceleration (m/s2) as a stroke command (m) through a unitless feedthrough
    text = UNC.replace("stop = 0.1", "stop = 3.0") + f"""
[components.ground.parameters]
scale = 0.25
[components.signal]
fmu = "{cfmu("Types2")}"
[components.tendon]
fmu = "ActiveTendon"
parameters = {{ stroke_limit = 0.3, trip_on_limit = true }}
[[connections]]
from = "ground.ag"
to = "signal.u"
[[connections]]
from = "signal.u_copy"
to = "tendon.stroke_cmd"
"""
    p = scenario(tmp_path, text)
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "orchestrator", "run", p, "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and "Traceback" not in r.stderr
    line = r.stderr.strip().splitlines()[-1]
    assert "terminated by tendon at t = 1.318 s" in line and "interlock tripped" in line
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "terminated by tendon at t = 1.318 s"
    assert summary["error"] is None and not summary["diverged"] and summary["steps"] == 1318
    rows = (out / "results.csv").read_text().splitlines()
    assert len(rows) == 1 + 1319


def test_parameter_set_named_like_a_component_is_refused(capsys, tmp_path):
    text = UNC + '\n[parameter_sets.frame]\napply_to = ["frame"]\nvalues = {}\n'
    expect_error(capsys, [scenario(tmp_path, text)], "parameter set 'frame'", "ambiguous")


def test_internal_error_is_one_line_exit_3_with_the_traceback_in_a_file(capsys, monkeypatch,
                                                                          tmp_path):
    from orchestrator.cosim import scenario as sc

    def boom(*_a, **_k):
        raise ValueError("an unexpected bug")

    monkeypatch.setattr(sc, "load", boom)
    tmp_path.joinpath("out").mkdir()
    code = main(["run", "uncontrolled", "--out", str(tmp_path / "out"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 3, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "internal error: ValueError: an unexpected bug" in lines[0]
    tb = tmp_path / "out" / "mdof_traceback.txt"
    assert str(tb) in lines[0] and "Traceback" in tb.read_text() and "Traceback" not in err


def expect_cli(capsys, argv, code, *fragments):
    """``mdof ARGV`` exits with ``code`` and prints one line holding ``fragments``, no traceback."""
    got = main(list(argv))
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert got == code, cap.err
    assert len(lines) == 1 and "Traceback" not in cap.err + cap.out, cap.err
    for f in fragments:
        assert f in lines[0], (f, lines[0])
    return lines[0]


SWEEP = 'scenario = "uncontrolled"\nset = ["experiment.stop=0.01"]\n'


@pytest.mark.parametrize("text, fragments", [
    (SWEEP + 'grid = "x"\n', ["[[grid]] must be a non-empty array of tables"]),
    (SWEEP + 'grid = ["x"]\n', ["grid[0]: expected a table"]),
    (SWEEP + 'axs = 1\n', ["unknown key 'axs'; did you mean 'axes'?"]),
    (SWEEP + 'metrics = "x"\n[axes]\n"ground.scale" = [1]\n', ["metrics: expected a table"]),
    (SWEEP + '[axes]\n"ground.scale" = { start = 0, stop = 1, num = 2, log = "x" }\n',
     ["log must be true or false"]),
    (SWEEP + '[axes]\n"ground.scale" = { start = 0, stop = 1e6, step = 1e-3 }\n',
     ["1000000001 values, more than the limit of 100000", "--max-points"]),
    (SWEEP + '[axes]\n"ground.scale" = { start = 0, stop = 1, num = 400 }\n'
     '"ground.wn_seed" = { start = 0, stop = 399, step = 1 }\n',
     ["160000 points, more than the limit of 100000"]),
    ('name = "\xff"\n', ["not UTF-8"]),
])
def test_bad_sweep_files(capsys, tmp_path, text, fragments):
    p = tmp_path / "sw.toml"
    p.write_bytes(text.encode("utf-8", "surrogateescape") if "\xff" not in text
                  else text.encode("latin-1"))
    expect_cli(capsys, ["sweep", str(p), "--workers", "0", "--out", str(tmp_path / "o")], 2,
               *fragments)


def test_max_points_raises_the_limit(capsys, tmp_path):
    from orchestrator.sweep.file import load

    p = tmp_path / "sw.toml"
    p.write_text(SWEEP + '[axes]\n"ground.scale" = { start = 0, stop = 1, num = 100001 }\n')
    assert len(load(p, max_points=200_000).points) == 100_001


@pytest.mark.parametrize("address", ["foo:bar", "tcp://x:y", "tcp://host:99999", "tcp://"])
def test_malformed_scheduler(capsys, tmp_path, address):
    p = tmp_path / "sw.toml"
    p.write_text(SWEEP + '[axes]\n"ground.scale" = [1]\n')
    expect_cli(capsys, ["sweep", str(p), "--scheduler", address, "--out", str(tmp_path / "o")],
               2, f"--scheduler: {address!r}: expected tcp://HOST:PORT")


def test_scenario_files_that_cannot_be_read(capsys, tmp_path):
    (tmp_path / "d").mkdir()
    loop = tmp_path / "d" / "loop.toml"
    loop.write_text('extends = "../d/loop.toml"\n')
    expect_cli(capsys, ["run", str(loop)], 2, "'extends' cycle")
    a, b = tmp_path / "a.toml", tmp_path / "d" / "b.toml"
    a.write_text('extends = "d/b.toml"\n')
    b.write_text('extends = "../a.toml"\n')
    expect_cli(capsys, ["run", str(a)], 2, "'extends' cycle")
    bad = tmp_path / "latin1.toml"
    bad.write_bytes('description = "d\xe9placement"\n'.encode("latin-1"))
    expect_cli(capsys, ["run", str(bad)], 2, "not UTF-8")
    noext = tmp_path / "myscenario"
    noext.write_text(UNC)
    expect_cli(capsys, ["run", str(noext)], 2, "unknown scenario", "(a path must end in .toml)")


def test_fmu_without_a_binary_for_this_platform(capsys, tmp_path):
    from orchestrator.cosim.resolve import resolve_fmu

    src = zipfile.ZipFile(resolve_fmu("Frame"))
    fmu = _zip(tmp_path / "nobin.fmu", {n: src.read(n) for n in src.namelist()
                                         if not n.startswith("binaries/linux64")})
    p = scenario(tmp_path, UNC.replace('fmu = "Frame"', f'fmu = "{fmu}"'))
    expect_cli(capsys, ["run", p, "--no-progress"], 2, "no binary for this platform",
               "binaries/linux64/Frame.so is missing")


def test_export_ssp_destination(capsys, tmp_path):
    expect_cli(capsys, ["export-ssp", "uncontrolled", "-o", str(tmp_path)], 2, "is a folder")
    f = tmp_path / "file.txt"
    f.write_text("x")
    expect_cli(capsys, ["export-ssp", "uncontrolled", "-o", str(f / "x.ssp")], 2,
               f"{f} is a file, not a folder")
    expect_cli(capsys, ["export-ssp", "uncontrolled", "-o", "/proc/x.ssp"], 2,
               "cannot write /proc/x.ssp")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt"]  # no temporary file left


@pytest.mark.parametrize("edit, fragments", [
    (lambda s: s.replace("stop = 0.1", "stop = 0.1005"),
     ["stop - start = 0.1005 s must be a whole number (>= 1) of steps of 0.001 s"]),
    (lambda s: s.replace("stop = 0.1", "stop = 0.1\nstep = 0.5"), ["the step is longer than the run"]),
    (lambda s: s.replace('fmu = "Frame"', 'fmu = "Frame"\nstep_multiple = 3'),
     ["components.frame steps every 3 steps", "must be a multiple of its step multiple"]),
    (lambda s: s.replace('fmu = "Frame"', 'fmu = "Frame"\nperiod = 0.03'),
     ["components.frame steps every 30 steps"]),
])
def test_time_grid_is_checked_before_the_run(capsys, tmp_path, edit, fragments):
    expect_error(capsys, [scenario(tmp_path, edit(UNC))], *fragments)


@pytest.mark.parametrize("override, fragments", [
    ("ground.scale=nan", ["ground.scale = nan: a parameter must be a finite number"]),
    ("ground.scale=inf", ["a parameter must be a finite number"]),
    # beyond an FMI Integer: refused by the port's range, before the FMU's 32 bits
    ("ground.wn_seed=4294967296", ["ground.wn_seed = 4294967296 is outside its range "
                                   "[0, 2147483647]"]),
    ("ground.wn_seed=-2147483649", ["ground.wn_seed = -2147483649 is outside its range"]),
    ("frame.K[1,1]=-1e9", ["frame.K[1,1] = -1000000000.0 is outside its range [100, 1e+11] N/m"]),
    # inside the entries' ranges, but not a stiffness or a damping matrix
    ("frame.K[1,1]=100", ["K (stiffness) must be positive definite"]),
    ("frame.C[1,1]=0", ["C (damping) must be positive semi-definite"]),
])
def test_values_the_fmu_cannot_hold_are_refused(capsys, override, fragments):
    expect_error(capsys, ["uncontrolled", "--set", override, "--set", "experiment.stop=0.1"],
                 *fragments)


@pytest.mark.parametrize("override, fragment", [
    ("ground.wn_duration=0", "ground.wn_duration = 0 is outside its range [0.01, 600] s"),
    ("ground.wn_dt=0", "ground.wn_dt = 0 is outside its range [0.0001, 0.1] s"),
])
def test_white_noise_settings_are_validated(capsys, override, fragment):
    expect_error(capsys, ["uncontrolled-whitenoise", "--set", override], fragment)


def test_guard_checks_outputs_that_are_not_recorded(capsys, tmp_path):
    code, err = run_cli(capsys, "lqr-1mode-floor1-only", "--set", 'record.variables=["frame.x[1]"]',
                        "--set", "guard.bound=1e3", "--out", str(tmp_path / "o"))
    # the tendon's force or tension (its load-cell output, issue 23), neither one recorded
    assert code == 1 and ("tendon.F = " in err or "tendon.tension = " in err), err
    assert "exceeds the bound 1000" in err, err
    assert "diverged: diverged" not in err


def test_a_nan_is_named_by_component_and_output():
    import numpy as np

    from orchestrator.cosim.master import _divergence

    class S:
        out_names = ["frame.x[1]", "tendon.F"]

    out = np.array([0.0, np.nan])
    msg = _divergence(S, out, np.array([1.0, 1.0]), np.empty(2, dtype=bool), 1.5)
    assert msg == "a NaN from component tendon's output F at t = 1.5 s"


def test_output_destination_is_checked_before_the_run(capsys, tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    expect_error(capsys, ["uncontrolled", "--out", str(f)], "is a file, not a folder")
    expect_error(capsys, ["uncontrolled", "--out", str(f / "sub")], f"{f} is a file, not a folder")
    expect_error(capsys, ["uncontrolled", "--out", str(tmp_path / ("x" * 300))],
                 "a name is too long")
    expect_error(capsys, ["uncontrolled", "--out", "/proc/mdof-out"], "cannot create the folder")


def test_a_second_writer_is_refused_and_a_stale_lock_taken_over(capsys, tmp_path):
    import os

    out = tmp_path / "o"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (out / ".mdof.lock").write_text(f"{holder.pid}\n")
        expect_error(capsys, ["uncontrolled", "--set", "experiment.stop=0.01", "--out", str(out)],
                     f"another run (pid {holder.pid}) is writing there")
    finally:
        holder.kill()
        holder.wait()
    code, err = run_cli(capsys, "uncontrolled", "--set", "experiment.stop=0.01", "--out", str(out))
    assert code == 0, err  # the lock of a process that is gone is stale
    assert not (out / ".mdof.lock").exists() and (out / "results.csv").is_file()
    assert not [p for p in os.listdir(out) if p.endswith(".part")]


@pytest.mark.parametrize("study, option", [
    ("beyond-yield", ["--qr", "5e4"]), ("beyond-yield", ["--beta", "0"]),
    ("beyond-yield", ["--dt", "0.02"]), ("beyond-yield", ["--jobs", "0"]),
    ("beyond-yield", ["--scheduler", "tcp://localhost:8786"]),
    ("beyond-yield", ["--algorithms", "open,open-closed,closed"]),
    ("beyond-yield", ["--table"]), ("beyond-yield", ["--fmus", "native"]),
    ("beyond-yield", ["--native"]),
    ("ioc", ["--scales", "1"]), ("ioc", ["--yield-drifts", "0.008"]),
])
def test_a_study_refuses_the_options_of_another(capsys, tmp_path, study, option):
    """Each study reads its own options (cli.study.OPTIONS); another study's is refused in
    one line before any work (beyond-yield ran, ignoring them), even at its default value."""
    out = tmp_path / "out"
    code = main(["study", study, *option, "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    other = "ioc" if study == "beyond-yield" else "beyond-yield"
    assert f"{option[0]} is an option of mdof study {other}, not of {study}" in err, err
    assert not out.exists()
