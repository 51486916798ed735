"""Generated from the command registry (orchestrator.cli.registry.COMMANDS), as
test_scenario_schema.py is from the scenario schema: every option and positional of every
``mdof`` command, with every bad value its kind (orchestrator.cli.arguments) admits, is refused
with exit code 2 and one line starting with ``mdof``, no traceback, and no file left behind
(no temporary file, no folder made, nothing in the bad destination's folder).

A new command is covered as soon as it registers: its options' kinds say what a bad value is,
and each kind's ``example`` builds the valid rest of its command line. An option without a kind
fails ``test_every_option_has_a_kind``.

The same from the environment registry (orchestrator.environment.REGISTRY): every registered
variable with each of its bad values, for representative commands (:data:`ENV_COMMANDS`), is
one line naming it, exit 2, no traceback and no output (``env_cases``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from orchestrator.cli import arguments as k
from orchestrator.cli.main import main, parser

NUMBERS = ["0", "-1", "1e-300", "1e300", "inf", "-inf", "nan", "abc", ""]

#: a command's options that only mean something beside others (applied before the bad one)
CONTEXT = {("build", "--scenario"): ["--native"],
           ("build", "--set"): ["--native", "--scenario", "uncontrolled"],
           ("export-ssp", "--set"): [], }
#: flags whose kinds are not values
FLAGS = (argparse._StoreTrueAction, argparse._StoreFalseAction, argparse._HelpAction,
         argparse._SubParsersAction)

LATIN1 = 'name = "caf\xe9"\n'.encode("latin-1")


FILES = {
    "file.txt": "a file, not a folder",
    "empty.toml": "",
    "latin1.toml": LATIN1,
    "bom-only.toml": "\ufeff",
    "not-toml.toml": "name = \n[[broken",
    "nan-stop.toml": 'extends = "uncontrolled"\n[experiment]\nstop = nan\n',
    "inf-stop.toml": 'extends = "uncontrolled"\n[experiment]\nstop = inf\n',
    "negative-stop.toml": 'extends = "uncontrolled"\n[experiment]\nstop = -1.0\n',
    "empty.csv": "",
    "latin1.csv": "variable,metric,value,weight\nframe.x[1],peak,1.0,1\n# caf\xe9\n"
                  .encode("latin-1"),
    "bom-header-only.csv": "\ufeffvariable,metric,value,weight\n",
    "long-row.csv": "variable,metric,value,weight\nframe.x[1],peak,0.01,1,extra\n",
    "short-row.csv": "variable,metric,value,weight\nframe.x[1],peak\n",
    "nan.csv": "variable,metric,value,weight\nframe.x[1],peak,nan,1\n",
    "inf.csv": "variable,metric,value,weight\nframe.x[1],peak,inf,1\n",
    "negative.csv": "variable,metric,value,weight\nframe.x[1],peak,-0.01,1\n",
    "negative-weight.csv": "variable,metric,value,weight\nframe.x[1],peak,0.01,-1\n",
    "not-zip.fmu": b"PK\x03\x04 not a zip",
    "latin1-set.toml": 'description = "caf\xe9"\napply_to = ["frame"]\n'.encode("latin-1"),
    "uses-latin1-set.toml": 'extends = "uncontrolled"\n[parameter_sets.p]\nfile = "latin1-set.toml"\n',
    "empty-set.toml": "",
    "uses-empty-set.toml": 'extends = "uncontrolled"\n[parameter_sets.p]\nfile = "empty-set.toml"\n',
    "nan-axis.toml": 'scenario = "uncontrolled"\n[axes]\n"ground.scale" = [0.5, nan]\n',
    "bom-sweep.toml": '\ufeffscenario = "uncontrolled"\n[axes]\n"ground.scale" = ["x"]\n'
                      '"nosuch" = [1]\n',
}


def _make_files(d: Path) -> None:
    """The hostile files of :data:`FILES` in ``d``, and the folder ``a-folder.toml``."""
    for name, data in FILES.items():
        (d / name).write_bytes(data if isinstance(data, bytes) else data.encode())
    (d / "a-folder.toml").mkdir()


def _f(name: str) -> str:
    return "{files}/" + name


def bad_values(kind: object) -> list[str]:
    """Every bad value of ``kind`` (an argparse ``type``), as command-line text (``{files}``:
    the folder of :data:`FILES`)."""
    file, folder, missing = _f("file.txt"), _f("a-folder.toml"), _f("missing.toml")
    if isinstance(kind, k.Numbers):
        return [v for v in NUMBERS + ["1,abc", ",", "1,,inf"] if _refused(kind, v)]
    if isinstance(kind, k.Number):
        return [v for v in NUMBERS if _refused(kind, v)]
    if isinstance(kind, k.Items):
        return ["bogus", ",", ""]
    if isinstance(kind, k.Folder):
        return [file, file + "/sub", "/proc/mdof-hostile/out", "{files}/" + "x" * 300]
    if isinstance(kind, k.OutputFile):
        return [file + "/x.ssp", folder, "/proc/mdof-hostile.ssp"]
    if isinstance(kind, k.Scenario | k.SweepFile):
        own = (["uses-latin1-set.toml", "uses-empty-set.toml"] if isinstance(kind, k.Scenario)
               else ["nan-axis.toml", "bom-sweep.toml"])
        return [_f(n) for n in ("empty.toml", "latin1.toml", "bom-only.toml", "not-toml.toml",
                                "nan-stop.toml", "inf-stop.toml", "negative-stop.toml",
                                "a-folder.toml", *own)] + [missing, "no-such-name"]
    if isinstance(kind, k.BuildingFile):
        return [_f(n) for n in ("empty.toml", "latin1.toml", "bom-only.toml", "not-toml.toml",
                                "nan-stop.toml", "a-folder.toml")] + [missing, "no-such-name"]
    if isinstance(kind, k.Targets):
        return [_f(n) for n in ("empty.csv", "latin1.csv", "bom-header-only.csv", "long-row.csv",
                                "short-row.csv", "nan.csv", "inf.csv", "negative.csv",
                                "negative-weight.csv")] + [folder, missing, "no-such-targets"]
    if isinstance(kind, k.Fmu):
        return [_f("not-zip.fmu"), folder, missing, "NoSuchFmu"]
    if isinstance(kind, k.Model):
        return ["NoSuchModel"]
    if isinstance(kind, k.Assignment):
        return ["novalue", "=1", "nosuch.x=1", "frame.nope=1", "experiment.stop=nan",
                "experiment.stop=inf", "experiment.stop=-1", "experiment.stop=1e300",
                "experiment.step=1e-300", "experiment.step=0", "frame.K[1,1]=1e300",
                "ground.scale=nan"]
    if isinstance(kind, k.Fit):
        return ["x", "frame.K[1,1]=2e6:1e6", "frame.K[1,1=1:2", "frame.K[1,1]]=1:2",
                "frame.K[1,1]=nan:1e7", "frame.K[1,1]=1e6:inf", ",=1:2", "frame.K[1,1]=-1:1",
                "frame.nope=1:2", "experiment.stop=1:2"]
    if isinstance(kind, k.Variation):
        return ["novalue", "frame.K=bogus:1", "frame.K=uniform:2:1", "frame.nope=normal:0.1",
                "ground.scale=uniform:0.5:1", "frame.K=normal:nan", "frame.K=normal:inf",
                "frame.modal_damping[1]=uniform:0.002:0.02",
                "delay.tendon.stroke_cmd=grid:0.0305:0.040"]
    if isinstance(kind, k.Address):
        return ["localhost", "tcp://", "tcp://host:99999", "http://host:8786"]
    raise AssertionError(f"no bad values for the kind {kind!r}: add them here")


def _refused(kind, text: str) -> bool:
    try:
        kind(text)
    except argparse.ArgumentTypeError:
        return True
    return False


def _commands() -> dict[str, argparse.ArgumentParser]:
    p, _ = parser()
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def _options(sp: argparse.ArgumentParser) -> list[argparse.Action]:
    return [a for a in sp._actions if not isinstance(a, FLAGS)]


def _valid_line(name: str, sp: argparse.ArgumentParser, skip: argparse.Action,
                tmp: Path) -> list[str]:
    """The command with its required positionals and options at their kinds' examples."""
    line = [name]
    for a in sp._actions:
        if a is skip or isinstance(a, FLAGS):
            continue
        if a.option_strings and not a.required:
            continue
        if not a.option_strings and a.nargs in ("?", "*"):
            continue
        ex = a.choices[0] if a.choices else a.type.example.format(tmp=tmp)
        line += ([a.option_strings[0]] if a.option_strings else []) + [str(ex)]
    return line


def cases():
    out = []
    for name, sp in _commands().items():
        for a in _options(sp):
            opt = a.option_strings[0] if a.option_strings else a.dest
            if a.choices is not None:
                out.append((name, opt, "bogus"))
                if isinstance(a.type, type) and a.type is int:
                    out.append((name, opt, "x"))
                continue
            if isinstance(a.type, k.Kind):
                out += [(name, opt, v) for v in bad_values(a.type)]
    return out


CASES = cases()


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("hostile-files")
    _make_files(d)
    return d


def test_every_number_option_refuses_what_no_command_can_use():
    """The general rule of numeric options: inf, nan, huge and text are refused everywhere;
    0, negative and tiny wherever the range starts above 0."""
    for name, sp in _commands().items():
        for a in _options(sp):
            if not isinstance(a.type, k.Number):
                continue
            refused = {v for v in NUMBERS if _refused(a.type, v)}
            assert {"inf", "-inf", "nan", "1e300", "abc", ""} <= refused, (name, a.dest)
            if a.type.lo > 0:
                assert {"0", "-1", "1e-300"} <= refused, (name, a.dest)
            elif a.type.above:
                assert {"0", "-1"} <= refused, (name, a.dest)
            else:
                assert "-1" in refused or a.type.lo < 0, (name, a.dest)


def test_every_option_has_a_kind():
    """Every value-taking option of every command has a kind (or choices), so a bad value is
    refused when the line is parsed and the suite below knows what a bad value is."""
    bare = [(name, a.option_strings or [a.dest]) for name, sp in _commands().items()
            for a in _options(sp) if a.choices is None and not isinstance(a.type, k.Kind)]
    assert not bare, f"options without a kind (orchestrator/cli/arguments.py): {bare}"


def test_every_command_is_covered():
    covered = {c[0] for c in CASES}
    takes_values = {n for n, sp in _commands().items() if _options(sp)}
    assert takes_values <= covered and len(CASES) > 200


@pytest.mark.parametrize("cmd, opt, value", CASES, ids=[f"{c}:{o}={v[-40:]}" for c, o, v in CASES])
def test_bad_value_is_one_line_exit_2(capsys, tmp_path, monkeypatch, files, fmu_dir, cmd, opt,
                                     value):
    tmp, cwd = tmp_path / "tmp", tmp_path / "cwd"
    tmp.mkdir()
    cwd.mkdir()
    monkeypatch.chdir(cwd)  # a default output folder (results/...) would appear here
    monkeypatch.setenv("TMPDIR", str(tmp))
    monkeypatch.setattr("tempfile.tempdir", str(tmp))
    value = value.format(files=files)
    before = sorted(p.name for p in files.iterdir())
    sp = _commands()[cmd]
    action = next(a for a in _options(sp) if (a.option_strings or [a.dest])[0] == opt)
    line = _valid_line(cmd, sp, action, tmp_path)
    bad = [opt, value] if action.option_strings else [value]
    if not action.option_strings and action.nargs == "*":
        bad = [value]
    line = line[:1] + CONTEXT.get((cmd, opt), []) + bad + line[1:]
    code = main(line)
    cap = capsys.readouterr()
    err = cap.err.strip()
    assert code == 2, (line, code, cap.out[-500:], err)
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("mdof"), (line, err)
    assert "Traceback" not in cap.out + cap.err
    assert "internal error" not in err
    assert not list(tmp.iterdir()), list(tmp.iterdir())  # no temporary file left
    assert sorted(p.name for p in files.iterdir()) == before
    assert not list(cwd.iterdir()), list(cwd.iterdir())  # no default output folder made
    assert not [p for p in tmp_path.iterdir() if p.name not in ("tmp", "cwd")]


def test_every_help_listed_option_is_walked():
    """What ``mdof COMMAND --help`` lists is what the suite walks: every option shown with a
    value (``--out OUT``) and every positional has bad-value cases above."""
    import re

    walked = {(c, o) for c, o, _ in CASES}
    for name, sp in _commands().items():
        text = sp.format_help()
        for a in _options(sp):
            if a.option_strings:
                shown = [s for s in a.option_strings if re.search(rf"(?<![\w-]){s} \S", text)]
                assert shown, (name, a.option_strings, "not in --help with a value")
                assert (name, a.option_strings[0]) in walked, (name, a.option_strings)
            else:
                assert a.dest in text and (name, a.dest) in walked, (name, a.dest)
        # and nothing in --help takes a value that the registry walk missed
        for opt in re.findall(r"^\s+(?:-\w \S+, )?(--[\w-]+) \S", text, re.M):
            assert (name, opt) in walked or any(
                opt in a.option_strings and (name, a.option_strings[0]) in walked
                for a in sp._actions), (name, opt)


# -- environment variables: generated from orchestrator.environment.REGISTRY -------------------
#: representative commands (each would write output under {out}): a run, a sweep, the
#: calibration and the IOC study, which before blamed a parameter or a scenario for a bad variable
ENV_COMMANDS = {
    "run": ["run", "uncontrolled", "--set", "experiment.stop=0.05", "--out", "{out}"],
    "sweep": ["sweep", "smoke", "--workers", "0", "--out", "{out}"],
    "calibrate": ["calibrate", "uncontrolled", "--targets", "table-5-iii-uncontrolled",
                  "--set", "frame.damping=modal", "--fit", "frame.modal_damping[1]=0.002:0.2",
                  "--set", "experiment.stop=0.05", "--out", "{out}"],
    "study": ["study", "ioc", "--table", "--out", "{out}"],
}


def env_cases() -> list[tuple[str, str, str]]:
    """(command, variable, bad value): every bad value of every registered variable."""
    from orchestrator.environment import REGISTRY

    return [(cmd, v.name, bad) for v in REGISTRY.values() for bad in v.bad
            for cmd in ENV_COMMANDS]


ENV_CASES = env_cases()


def test_every_registered_variable_is_walked():
    from orchestrator.environment import REGISTRY

    assert {c[1] for c in ENV_CASES} == set(REGISTRY)


@pytest.mark.parametrize("cmd, name, value", ENV_CASES,
                         ids=[f"{c}:{n}={v[-30:]}" for c, n, v in ENV_CASES])
def test_bad_environment_variable_is_one_line_exit_2(capsys, tmp_path, monkeypatch, files,
                                                    fmu_dir, cmd, name, value):
    """Before: a bad MDOF_ENGINE failed every point of a sweep, calibrate and study blamed a
    parameter or a scenario, ``mdof run`` left a .part file, a bad CC ran silently without a
    compiler, a file as MDOF_CACHE_DIR was an internal error."""
    tmp, cwd, out = tmp_path / "tmp", tmp_path / "cwd", tmp_path / "out"
    tmp.mkdir()
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    monkeypatch.setenv("TMPDIR", str(tmp))
    monkeypatch.setattr("tempfile.tempdir", str(tmp))
    before = sorted(p.name for p in files.iterdir())
    monkeypatch.setenv(name, value.format(files=files))
    code = main([a.format(out=out) for a in ENV_COMMANDS[cmd]])
    cap = capsys.readouterr()
    err = cap.err.strip()
    assert code == 2, (cmd, name, value, code, err[-500:])
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"mdof: error: environment variable {name}="), err
    assert "Traceback" not in cap.out + cap.err
    assert not out.exists() and not list(tmp.iterdir()) and not list(cwd.iterdir())
    assert sorted(p.name for p in files.iterdir()) == before


# -- generated from the ports' physical ranges (fmu_kit.ports.Port.min / max) ----------------
#: components of the cores no shipped scenario runs, beside the uncontrolled frame
EXTRA_CORES = ('extends = "uncontrolled"\n[components.lag]\nfmu = "Delay"\n'
               '[components.vf]\nfmu = "VelocityFeedback"\n[components.filter6]\nfmu = "Butterworth6"\n')


def _range_targets() -> dict[str, tuple[str, str]]:
    """model -> (scenario, component): the first shipped scenario with a component of each
    core, else the extra-cores scenario (``{files}``: written by the test)."""
    from orchestrator.cosim import scenario as sc
    from orchestrator.cosim.resolve import model_of

    out: dict[str, tuple[str, str]] = {}
    for name in sc.list_scenarios():
        for comp_name, comp in sc.load(name, []).components.items():
            out.setdefault(model_of(comp.fmu), (name, comp_name))
    for comp_name, model in (("lag", "Delay"), ("vf", "VelocityFeedback"),
                             ("filter6", "Butterworth6")):
        out.setdefault(model, ("{files}/extra-cores.toml", comp_name))
    return out


def _just_outside(p) -> list[str]:
    """The values just outside each end of a port's range, as --set text."""
    import math

    out = []
    for end, way in ((p.min, -math.inf), (p.max, math.inf)):
        if end is not None:
            out.append(str(int(end) + (1 if way > 0 else -1)) if p.type == "Integer"
                       else repr(math.nextafter(end, way)))
    return out


def range_cases() -> list[tuple[str, str, str]]:
    """(scenario, COMPONENT.PARAMETER, value) for every bounded parameter of every core, just
    outside each end of its range."""
    from orchestrator.export.models import all_cores

    targets = _range_targets()
    return [(targets[c.MODEL][0], f"{targets[c.MODEL][1]}.{p.name}", v)
            for c in all_cores() for p in c.ports()
            if p.causality == "parameter" and p.bounded for v in _just_outside(p)]


RANGE_CASES = range_cases()
#: parameters the scenario layer takes only beside another (applied before the bad one)
RANGE_CONTEXT = {"modal_damping": "damping=modal"}


def test_every_core_has_range_cases():
    from orchestrator.export.models import all_cores

    targets = _range_targets()
    assert {c.MODEL for c in all_cores()} <= set(targets)
    assert len(RANGE_CASES) > 300


def test_out_of_range_parameters_are_one_line_exit_2(capsys, tmp_path, monkeypatch, fmu_dir):
    """Every bounded parameter of every core, just outside each end of its range, through
    ``mdof run SCENARIO --set comp.param=value`` (one process, every case): one line naming
    the parameter, its value and its range, exit 2, no traceback, no output folder."""
    (tmp_path / "extra-cores.toml").write_text(EXTRA_CORES)
    monkeypatch.chdir(tmp_path)
    for scenario, key, value in RANGE_CASES:
        comp, param = key.split(".", 1)
        context = [x for base, sets in RANGE_CONTEXT.items() if param.startswith(base)
                   for x in ("--set", f"{comp}.{sets}")]
        line = ["run", scenario.format(files=tmp_path), *context, "--set", f"{key}={value}",
                "--out", str(tmp_path / "out")]
        code = main(line)
        cap = capsys.readouterr()
        err = cap.err.strip()
        assert code == 2, (line, code, err)
        assert len(err.splitlines()) == 1 and "Traceback" not in cap.out + cap.err, (line, err)
        assert f"{key} = " in err and "is outside its range [" in err, (line, err)
        assert not (tmp_path / "out").exists(), line
