"""``mdof calibrate``: recovery of known parameters, intervals under noise, refusals, the output
files, and parameter-set files applied by scenarios.

Short runs: 4 s of banded white noise (the noise itself only 4 s long, so that the table filter
runs on 4 s of samples), 1 ms steps.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from orchestrator.cli.main import main
from orchestrator.cosim import master
from orchestrator.cosim import scenario as sc
from orchestrator.cosim.parameter_sets import read_set
from orchestrator.errors import MdofError
from orchestrator.study import calibration as cal
from orchestrator.sweep.batch import Batch

SCENARIO = "uncontrolled-whitenoise"
SHORT = ["experiment.stop=4.0", "ground.wn_duration=4.0", "frame.damping=modal",
         "ground.table_order=2"]
TRUTH = {"frame.modal_damping[2]": 0.02, "frame.modal_damping[3]": 0.012, "ground.table_cutoff": 12.0}
FITS = ["frame.modal_damping[2]=0.001:0.2", "frame.modal_damping[3]=0.001:0.2",
        "ground.table_cutoff=3:60"]
VARIABLES = [f"frame.{q}[{i}]" for q in ("x", "a") for i in (1, 2, 3)]


def _truth_targets() -> list[cal.Target]:
    res = master.run(SCENARIO, [*SHORT, *(f"{k}={v!r}" for k, v in TRUTH.items())])
    assert res.ok
    summ = res.summary()["variables"]
    return [cal.Target(v, m, summ[v][m]) for v in VARIABLES for m in ("peak", "rms")]


def _write_targets(path: Path, targets: list[cal.Target]) -> Path:
    path.write_text("# generated from the model\nvariable,metric,value,weight\n" + "".join(
        f"{t.variable},{t.metric},{t.value!r},{t.weight!r}\n" for t in targets))
    return path


@pytest.fixture(scope="module")
def targets(fmu_dir) -> list[cal.Target]:
    return _truth_targets()


@pytest.fixture(scope="module")
def exact(targets, tmp_path_factory) -> tuple[cal.Calibration, Path]:
    """The calibration against noise-free targets, from Table 5-I's damping and a 20 Hz table."""
    out = tmp_path_factory.mktemp("cal")
    return cal.calibrate(SCENARIO, targets, FITS, SHORT, out=out, progress=False), out


def test_recovers_the_well_identified_parameters(exact):
    c, _ = exact
    assert c.data["cost_before"] > 1e3 * c.data["cost_after"]
    well = [k for k, ok in c.identified.items() if ok]
    assert "frame.modal_damping[2]" in well  # the damping of mode 2 is seen by every target
    for k in well:
        assert c.fitted[k] == pytest.approx(TRUTH[k], rel=0.02), k
    for info in c.data["parameters"].values():
        assert info["identified"] == (not info["flags"]) == (not info["reasons"])
        if not info["identified"]:  # said so, with a rule of RULES
            assert set(info["flags"]) <= set(cal.RULES)


def test_intervals_cover_the_truth_under_noise(targets):
    rng = np.random.default_rng(7)
    noisy = [cal.Target(t.variable, t.metric, t.value * (1 + 0.01 * rng.standard_normal()))
             for t in targets]
    c = cal.calibrate(SCENARIO, noisy, FITS, SHORT, progress=False)
    assert c.data["dof"] == len(targets) - len(FITS)
    assert c.data["residual_variance"] > 0
    for k, info in c.data["parameters"].items():
        lo, hi = info["ci95"]
        assert lo < TRUTH[k] < hi, (k, info)
        assert info["std"] > 0


def test_calibration_json_shape(exact):
    c, out = exact
    d = json.loads((out / "calibration.json").read_text())
    names = [f.split("=")[0] for f in FITS]
    assert list(d["fitted"]) == names  # keyed by the --set names
    assert set(d["parameters"]) == set(names)
    for info in d["parameters"].values():
        assert {"value", "lo", "hi", "start", "std", "ci95", "max_elasticity", "identified",
                "flags", "reasons"} <= set(info)
    assert len(d["targets"]) == 12
    for t in d["targets"]:
        assert {"target", "value", "model_before", "model_after", "error_before", "error_after",
                "residual_before", "residual_after"} <= set(t)
    el = d["sensitivities"]["elasticity"]
    assert set(el) == {t["target"] for t in d["targets"]}
    assert all(set(row) == set(names) for row in el.values())
    for m in ("covariance", "correlation"):
        assert d[m]["parameters"] == names
        assert np.array(d[m]["matrix"], float).shape == (3, 3)
    corr = np.array(d["correlation"]["matrix"], float)
    assert np.allclose(np.diag(corr), 1.0)
    assert d["identifiability"]["rules"] == cal.RULES
    assert d["runs"] >= len(d["history"]) and d["history"][-1]["cost"] >= 0
    assert (out / "convergence.png").stat().st_size > 1000
    assert d["optimizer"]["evaluations"] >= 1


def test_written_parameter_sets_reproduce_the_fit(exact, tmp_path):
    """The parameter-set files the calibration writes, applied by a scenario, are the fit."""
    c, out = exact
    frame = read_set(str(out / "parameter-set-frame.toml"))
    assert frame["apply_to"] == ["frame"] and frame["values"]["damping"] == "modal"
    assert frame["values"]["modal_damping[2]"] == c.fitted["frame.modal_damping[2]"]
    ground = read_set(str(out / "parameter-set-ground.toml"))
    assert ground["values"] == {"wn_duration": 4.0, "table_order": 2,  # the calibration's --set
                                "table_cutoff": c.fitted["ground.table_cutoff"]}
    scn = tmp_path / "applied.toml"
    scn.write_text(f'extends = "{SCENARIO}"\n[parameter_sets.fitted_frame]\n'
                   f'file = "{out / "parameter-set-frame.toml"}"\n'
                   f'[parameter_sets.fitted_ground]\nfile = "{out / "parameter-set-ground.toml"}"\n')
    s = sc.load(scn, SHORT[:2])
    assert s.components["frame"].parameters["modal_damping[3]"] == c.fitted["frame.modal_damping[3]"]
    res = master.run(s)
    for t in c.data["targets"]:
        v = res.summary()["variables"][t["variable"]][t["metric"]]
        assert v == pytest.approx(t["model_after"], rel=1e-3)


# -- shipped parameter sets ------------------------------------------------------------------
def test_a_scenario_applying_the_shipped_calibrated_frame_runs_with_its_values():
    shipped = read_set("calibrated-frame")
    assert shipped["apply_to"] == ["frame"]
    s = sc.load("uncontrolled-calibrated", ["experiment.stop=2.0"])
    for k, v in shipped["values"].items():
        assert s.components["frame"].parameters[k] == v
    sets = [f"frame.{k}={v!r}" if not isinstance(v, str) else f"frame.{k}={v}"
            for k, v in shipped["values"].items()]
    a = master.run(s)
    b = master.run("uncontrolled", ["experiment.stop=2.0", *sets])
    assert np.array_equal(a["frame.a[1]"], b["frame.a[1]"])
    nominal = master.run("uncontrolled", ["experiment.stop=2.0"])
    assert not np.array_equal(a["frame.a[1]"], nominal["frame.a[1]"])  # the default is Table 5-I


def test_parameter_set_file_semantics(tmp_path):
    """The scenario's apply_to replaces the file's; its values (and --set) win key by key."""
    (tmp_path / "z.toml").write_text('apply_to = ["frame"]\n[values]\ndamping = "modal"\n'
                                     '"modal_damping[1]" = 0.03\n"modal_damping[2]" = 0.04\n')
    raw = {"extends": "ioc-closed-35ms",
           "parameter_sets": {"z": {"file": str(tmp_path / "z.toml"),
                                    "values": {"modal_damping[2]": 0.05}}}}
    s = sc.load(raw, ["z.modal_damping[1]=0.02"])
    assert s.components["frame"].parameters["modal_damping[1]"] == 0.02
    assert s.components["frame"].parameters["modal_damping[2]"] == 0.05
    assert "modal_damping[1]" not in s.components["controller"].parameters  # frame only
    raw["parameter_sets"]["z"]["apply_to"] = ["frame", "controller"]
    s = sc.load(raw)
    assert s.components["controller"].parameters["modal_damping[2]"] == 0.05
    assert "file" not in s.source["parameter_sets"]["z"]  # resolved data loads without the file
    assert sc.load(s.source).components["frame"].parameters == s.components["frame"].parameters
    with pytest.raises(MdofError, match="unknown parameter set 'nope'"):
        sc.load({"extends": "uncontrolled", "parameter_sets": {"x": {"file": "nope"}}})
    (tmp_path / "bad.toml").write_text('apply_to = ["frame"]\nvalue = {}\n')
    with pytest.raises(MdofError, match="unknown key"):
        sc.load({"extends": "uncontrolled",
                 "parameter_sets": {"x": {"file": str(tmp_path / "bad.toml")}}})


def test_shipped_targets_are_table_5_iii_in_si():
    from structure_fmu.report_numbers import TABLE_5_III

    ts = cal.read_targets(cal.TARGETS / "table-5-iii-uncontrolled.csv")
    rep = TABLE_5_III["uncontrolled"]
    assert len(ts) == 9 and all(t.metric == "peak" for t in ts)
    by = {t.variable: t for t in ts}
    for q, unit in (("x", 0.0254), ("drift", 0.0254), ("a", 9.80665)):
        for i in (1, 2, 3):
            assert by[f"frame.{q}[{i}]"].value == pytest.approx(rep[q][i - 1] * unit, rel=1e-9)
    assert by["frame.drift[1]"].weight == 0  # the same measurement as x[1]


# -- refusals --------------------------------------------------------------------------------
@pytest.fixture
def good_targets(tmp_path) -> Path:
    return _write_targets(tmp_path / "t.csv", [cal.Target("frame.a[1]", "peak", 1.5),
                                                cal.Target("frame.x[1]", "rms", 0.001)])


def _refused(capsys, args: list[str], match: str) -> None:
    rc = main(["calibrate", SCENARIO, *args, "--set", "experiment.stop=0.5",
               "--set", "ground.wn_duration=0.5", "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    assert len(err.splitlines()) == 1 and err.startswith("mdof: error:"), err
    assert match in err, err


@pytest.mark.parametrize("fit, sets, match", [
    ("frame.modal_damping[2]=0.001:1.5", ["frame.damping=modal"],
     "modal_damping[2] = 1.5 is outside its range [0, 0.99]"),
    ("frame.modal_damping[2]=0.01:0.001", ["frame.damping=modal"], "LO must be < HI"),
    ("frame.modal_damping[2]=0.01:0.01", ["frame.damping=modal"], "LO must be < HI"),
    ("frame.modal_damping[2]=0.001:0.1", [], "also set damping = 'modal'"),
    ("frame.nope=0:1", [], "has no parameter 'nope'"),
    ("frame.f[1]=1:3", [], "not a settable real-valued parameter"),
    ("ground.table_order=1:3", [], "not a settable real-valued parameter"),
    ("ground.table_cutoff=5:30", [], "has no effect with table_order = 0"),
    ("nocomp.x=0:1", [], "unknown component or parameter set 'nocomp'"),
    ("experiment.stop=1:2", [], "not a fittable parameter"),
    ("frame.modal_damping[2]=a:b", ["frame.damping=modal"], "expected a number"),
])
def test_bad_parameters_are_refused(capsys, good_targets, fit, sets, match, fmu_dir):
    extra = [x for s_ in sets for x in ("--set", s_)]
    _refused(capsys, ["--targets", str(good_targets), "--fit", fit, *extra], match)


@pytest.mark.parametrize("text, match", [
    ("", "empty"),
    ("# only a comment\n", "empty"),
    ("variable,metric,value,weight\n", "no targets"),
    ("variable,metric,value,weight\nframe.a[1],max,1.5,1\n", "metric 'max'"),
    ("variable,metric,value,weight\nframe.q[1],peak,1.5,1\n", "unknown variable 'frame.q[1]'"),
    ("variable,metric,value,weight\nframe.a[1],peak,0,1\n", "a target must be > 0"),
    ("variable,metric,value,weight\nframe.a[1],peak,1.5,-1\n", "must be >= 0"),
    ("variable,metric,value,weight\nframe.a[1],peak,1.5,0\n", "every weight is 0"),
    ("variable,value\nframe.a[1],1.5\n", "lacks metric"),
])
def test_bad_targets_are_refused(capsys, tmp_path, text, match, fmu_dir):
    p = tmp_path / "t.csv"
    p.write_text(text)
    _refused(capsys, ["--targets", str(p), "--fit", "frame.modal_damping[2]=0.001:0.1",
                      "--set", "frame.damping=modal"], match)


def test_missing_targets_file_is_refused(capsys, tmp_path):
    _refused(capsys, ["--targets", str(tmp_path / "none.csv"), "--fit", "frame.K[1,1]=1e6:1e7"],
             "file not found")


def test_batch_on_two_workers_equals_in_process(fmu_dir):
    runs = [(SCENARIO, ["experiment.stop=0.5", "ground.wn_duration=0.5",
                        f"ground.scale={s!r}"]) for s in (0.5, 1.0)]
    with Batch(1) as b:
        here = b.run(runs)
    with Batch(2) as b:
        there = b.run(runs)
        assert b.parallel and b.runs == 2
    for a, c in zip(here, there, strict=True):
        assert a["status"] == c["status"] == "ok"
        assert a["rms:frame.a[1]"] == c["rms:frame.a[1]"] and a["peak:frame.x[3]"] == c["peak:frame.x[3]"]


def test_the_command_writes_its_files_and_summary(capsys, tmp_path, fmu_dir):
    short = ["experiment.stop=1.0", "ground.wn_duration=1.0", "frame.damping=modal"]
    truth = master.run(SCENARIO, [*short, "frame.modal_damping[2]=0.01"]).summary()["variables"]
    t = _write_targets(tmp_path / "t.csv", [cal.Target(v, "rms", truth[v]["rms"])
                                            for v in ("frame.a[1]", "frame.a[2]", "frame.a[3]")])
    args = [x for s_ in short for x in ("--set", s_)]
    rc = main(["calibrate", SCENARIO, "--targets", str(t), "--fit",
               "frame.modal_damping[2]=0.001:0.2", *args, "--out", str(tmp_path / "out")])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert "calibrate: eval   1" in cap.err  # the progress lines
    assert "frame.modal_damping[2] = 0.01" in cap.out and "well identified" in cap.out
    d = json.loads((tmp_path / "out" / "calibration.json").read_text())
    assert d["fitted"]["frame.modal_damping[2]"] == pytest.approx(0.01, rel=1e-3)
