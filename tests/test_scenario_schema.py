"""Generated from the scenario schema (orchestrator.cosim.schema.TABLES): for every key of
every table, a typo is refused naming the key it meant, and a value of the wrong type or
structure is refused naming the key and the type expected; one line, exit code 2."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest

from orchestrator.cli.main import main
from orchestrator.cosim.schema import EXPECTED, TABLES

FULL = {
    "name": "full", "description": "every key of every table", "extends": "uncontrolled",
    "experiment": {"start": 0.0, "stop": 0.01, "step": 0.001, "output_interval": 0.002},
    "parameter_sets": {"s": {"file": "calibrated-frame", "apply_to": ["frame"],
                             "values": {"x0[1]": 0.0}}},
    "components": {"ground": {"fmu": "GroundMotion", "step_multiple": 1, "period": 0.001,
                              "interface": "cs", "rtol": 1e-6, "atol": 1e-9, "max_step": 1e-3,
                              "parameters": {"scale": 0.25}}},
    "connections": [{"from": "ground.ag", "to": "frame.ag", "delay": 0.0, "remove": False}],
    "record": {"variables": ["frame.x[1]"]},
    "guard": {"bound": 1e9, "bounds": {"frame.x[*]": 1.0}},
}
WRONG = {"string": 3, "number": "x", "integer": 1.5, "boolean": "x", "strings": "x",
         "scalars": "x", "numbers": {"a": "x"}}


def toml(v) -> str:
    """Inline TOML for the plain data of FULL (JSON strings are TOML basic strings)."""
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{json.dumps(k)} = {toml(x)}" for k, x in v.items()) + " }"
    if isinstance(v, list):
        return "[ " + ", ".join(toml(x) for x in v) + " ]"
    if isinstance(v, bool):
        return "true" if v else "false"
    return json.dumps(v)


def cases():
    """(id, edit of FULL, fragments of the message) for every key of every table."""
    out = []

    def walk(node, table, path, getter):
        for key, kind in TABLES[table].items():
            if key not in node:
                continue
            p = f"{path}.{key}" if path else key
            typo = key + key[-1]

            def rename(d, g=getter, k=key, t=typo):
                tab = g(d)
                tab[t] = tab.pop(k)
            out.append((f"typo:{p}", rename, [f"unknown key '{(path + '.' if path else '') + typo}'",
                                               f"did you mean '{key}'"]))
            form = kind[0] if isinstance(kind, tuple) else kind
            wrong = "x" if isinstance(kind, tuple) else WRONG[kind]

            def retype(d, g=getter, k=key, w=wrong):
                g(d)[k] = w
            out.append((f"type:{p}", retype, [f"{p}: expected {EXPECTED[form]}"]))
            if isinstance(kind, tuple):
                sub = kind[1]
                if form == "table":
                    walk(node[key], sub, p, lambda d, g=getter, k=key: g(d)[k])
                elif form == "tables":
                    name = next(iter(node[key]))
                    walk(node[key][name], sub, f"{p}.{name}",
                         lambda d, g=getter, k=key, n=name: g(d)[k][n])
                else:
                    walk(node[key][0], sub, f"{p}[0]", lambda d, g=getter, k=key: g(d)[k][0])

    walk(FULL, "scenario", "", lambda d: d)
    return out


CASES = cases()


def test_every_key_of_every_table_is_covered():
    keys = {c[0].split(":", 1)[1].split(".")[-1].split("[")[0] for c in CASES}
    assert keys == {k for t in TABLES.values() for k in t}


def _run(capsys, tmp_path: Path, data) -> tuple[int, str]:
    p = tmp_path / "s.toml"
    p.write_text("\n".join(f"{json.dumps(k)} = {toml(v)}" for k, v in data.items()) + "\n")
    code = main(["run", str(p), "--no-progress", "--out", str(tmp_path / "out")])
    return code, capsys.readouterr().err


def test_the_full_scenario_is_valid(capsys, tmp_path):
    code, err = _run(capsys, tmp_path, FULL)
    assert code == 0, err


@pytest.mark.parametrize("case, edit, fragments", CASES, ids=[c[0] for c in CASES])
def test_schema_refusal(capsys, tmp_path, case, edit, fragments):
    data = copy.deepcopy(FULL)
    edit(data)
    code, err = _run(capsys, tmp_path, data)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mdof: error:") and "Traceback" not in err
    for f in fragments:
        assert f in lines[0], (f, lines[0])


@pytest.mark.parametrize("override, fragment", [
    ("experiment.stpo=1", "unknown key 'experiment.stpo'; did you mean 'stop'"),
    ("guard.bund=1", "unknown key 'guard.bund'; did you mean 'bound'"),
    ("record.variabls=[]", "did you mean 'variables'"),
    ("experiment.stop=abc", "experiment.stop: expected a number"),
    ("frame.step_multiple=1.5", "step_multiple: expected an integer"),
    ("fram.x=1", "did you mean 'frame'"),
])
def test_set_keys_are_checked(capsys, override, fragment):
    code = main(["run", "uncontrolled", "--set", override, "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and fragment in err, err
