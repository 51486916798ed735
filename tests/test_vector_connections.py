"""Vector connections (docs/scenarios.md): ``frame.x -> sensors.x`` for every element and 1-based
inclusive ranges, expanded against the FMUs' variable lists, in the written order."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from orchestrator.cosim import scenario as sc
from orchestrator.cosim.master import run
from orchestrator.cosim.scenario import Connection
from orchestrator.errors import MdofError
from orchestrator.host.archive import model_description

ROOT = Path(__file__).resolve().parents[1]

#: lqr-3modes-35ms's connections as main wrote them, one by one, before the vector forms
OLD_LQR_3MODES = [
    ("ground.ag", "frame.ag", 0.0),
    *[(f"frame.{v}[{i}]", f"sensors.{v}[{i}]", 0.0) for v in "xva" for i in (1, 2, 3)],
    *[(f"sensors.{v}[{i}]", f"controller.{v}[{i}]", 0.0) for v in ("drift", "drift_velocity")
      for i in (1, 2, 3)],
    ("controller.u", "tendon.stroke_cmd", 0.035),
    ("tendon.F", "frame.F[1]", 0.0),
    ("frame.x[1]", "tendon.x1", 0.0),
]


def _conns(s: sc.Scenario) -> list[tuple[str, str, float]]:
    return [(f"{c.src}.{c.src_var}", f"{c.dst}.{c.dst_var}", c.delay) for c in s.connections]


def _frame_sensors(*conns: dict, **extra) -> dict:
    """A small scenario: a Frame and its Sensors (the FMUs are not needed to load it)."""
    return {"name": "vec", "components": {"frame": {"fmu": "Frame"},
                                           "sensors": {"fmu": "Sensors"}},
            "connections": list(conns), **extra}


def test_the_vector_scenario_expands_to_the_old_explicit_list_in_its_order():
    text = (ROOT / "orchestrator/scenarios/lqr-3modes-35ms.toml").read_text()
    assert 'from = "frame.x"' in text and 'from = "frame.x[1]"\nto = "sensors.x[1]"' not in text
    assert _conns(sc.load("lqr-3modes-35ms")) == OLD_LQR_3MODES


def test_the_vector_scenario_runs_bit_identical_to_the_explicit_list():
    # the same scenario with the old explicit connections, as Connection objects: every value
    # of every recorded column, bit for bit (the schedule sees the same list in the same order)
    s = sc.load("lqr-3modes-35ms", ["experiment.stop=2"])
    old = [Connection(*a.split(".", 1), *b.split(".", 1), d) for a, b, d in OLD_LQR_3MODES]
    explicit = dataclasses.replace(s, connections=old)
    got, want = run(s).frame(), run(explicit).frame()
    assert list(got.columns) == list(want.columns)
    for col in want.columns:
        assert np.array_equal(got[col].to_numpy(), want[col].to_numpy()), col


def test_a_range_is_one_based_and_inclusive():
    s = sc.load(_frame_sensors({"from": "frame.x[2:3]", "to": "sensors.x[1:2]"},
                               {"from": "frame.v", "to": "sensors.v"}))
    assert _conns(s) == [("frame.x[2]", "sensors.x[1]", 0.0), ("frame.x[3]", "sensors.x[2]", 0.0),
                         *[(f"frame.v[{i}]", f"sensors.v[{i}]", 0.0) for i in (1, 2, 3)]]
    # a scalar element stays itself; a scalar variable too
    s = sc.load(_frame_sensors({"from": "frame.x[3]", "to": "sensors.x[1]"}))
    assert _conns(s) == [("frame.x[3]", "sensors.x[1]", 0.0)]


@pytest.mark.parametrize("src,dst,fragments", [
    ("frame.x[2:4]", "sensors.x[1:3]", ["frame.x[2:4]", "out of bounds", "3 elements"]),
    ("frame.x[0:2]", "sensors.x[1:3]", ["frame.x[0:2]", "out of bounds"]),
    ("frame.x[3:2]", "sensors.x[1:1]", ["frame.x[3:2]", "first <= last"]),
    ("frame.x", "sensors.x[1:2]", ["frame.x (3 elements) -> sensors.x[1:2] (2 elements)",
                                   "sizes differ"]),
    ("frame.x[1]", "sensors.x", ["frame.x[1] (1 element) -> sensors.x (3 elements)"]),
    ("frame.nothing[1:2]", "sensors.x[1:2]", ["frame has no vector 'nothing'"]),
    ("frame.x[2:]", "sensors.x[1:2]", ["frame.x[2:]: not a range"]),
])
def test_bad_vectors_are_refused_in_one_line(src, dst, fragments):
    with pytest.raises(MdofError) as e:
        sc.load(_frame_sensors({"from": src, "to": dst}))
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("vec: connections[0]: ")
    for f in fragments:
        assert f in msg, msg


def test_a_size_mismatch_exits_2_in_one_line_on_the_command_line(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('[components.frame]\nfmu = "Frame"\n[components.sensors]\nfmu = "Sensors"\n'
                 '[[connections]]\nfrom = "frame.a"\nto = "sensors.a[2:3]"\n')
    r = subprocess.run([sys.executable, "-m", "orchestrator", "scenarios", "--show", str(p)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0
    assert "frame.a (3 elements) -> sensors.a[2:3] (2 elements): the sizes differ" in r.stderr


def test_show_prints_the_expanded_connections():
    r = subprocess.run([sys.executable, "-m", "orchestrator", "scenarios", "--show",
                        "lqr-3modes-35ms", "--set", "delay.sensors.v[2]=0.001"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert f"connections ({len(OLD_LQR_3MODES)}):" in lines
    shown = [ln.strip() for ln in lines[lines.index(f"connections ({len(OLD_LQR_3MODES)}):") + 1:]]
    want = [f"{a} -> {b}" + (f"  (delay {d:g} s)" if d else "") for a, b, d in OLD_LQR_3MODES]
    want[want.index("frame.v[2] -> sensors.v[2]")] += "  (delay 0.001 s)"
    assert shown == want


def test_a_delay_override_reaches_an_element_or_the_whole_vector():
    s = sc.load("lqr-3modes-35ms", ["delay.sensors.x[2]=0.001"])
    assert [c.delay for c in s.connections if c.dst == "sensors" and c.dst_var.startswith("x")] \
        == [0.0, 0.001, 0.0]
    s = sc.load("lqr-3modes-35ms", ["delay.sensors.x=0.002"])
    assert [c.delay for c in s.connections if c.dst == "sensors" and c.dst_var.startswith("x")] \
        == [0.002] * 3
    with pytest.raises(MdofError, match=r"no connection feeds 'sensors.x\[4\]'"):
        sc.load("lqr-3modes-35ms", ["delay.sensors.x[4]=0.001"])
    with pytest.raises(MdofError, match="not a multiple of the step"):
        sc.load("lqr-3modes-35ms", ["delay.sensors.x[2]=0.0015"])


def _toml(path: Path, extends: str | None, conns: list[dict]) -> Path:
    lines = [f'extends = "{extends}"'] if extends else [
        '[components.frame]\nfmu = "Frame"\n[components.sensors]\nfmu = "Sensors"']
    for c in conns:
        lines.append("[[connections]]\n" + "\n".join(
            f"{k} = {str(v).lower() if isinstance(v, bool) else repr(v)}"
            for k, v in c.items()).replace("'", '"'))
    path.write_text("\n".join(lines) + "\n")
    return path


def test_the_source_a_sweep_sends_its_workers_holds_the_scalar_connections():
    # Scenario.source is what sweep workers load: the expansion and an element's --set delay
    # must be in it (else a worker would run without that delay)
    s = sc.load("lqr-3modes-35ms", ["delay.sensors.x[2]=0.001"])
    assert _conns(sc.load(s.source)) == _conns(s)
    assert [c.delay for c in s.connections if c.label == "frame.x[2] -> sensors.x[2]"] == [0.001]
    # and, without overrides, the very data the explicit file had
    want = [{"from": a, "to": b, **({"delay": d} if d else {})} for a, b, d in OLD_LQR_3MODES]
    assert sc.load("lqr-3modes-35ms").source["connections"] == want
    # a scenario without vector forms keeps its data as written
    assert sc.load("uncontrolled").source["connections"] == [{"from": "ground.ag",
                                                              "to": "frame.ag"}]


def test_extends_remove_takes_vector_and_element_forms(tmp_path):
    x = [(f"frame.x[{i}]", f"sensors.x[{i}]", 0.0) for i in (1, 2, 3)]
    v = [(f"frame.v[{i}]", f"sensors.v[{i}]", 0.0) for i in (1, 2, 3)]
    vector = _toml(tmp_path / "vector.toml", None, [{"from": "frame.x", "to": "sensors.x"},
                                                    {"from": "frame.v", "to": "sensors.v"}])
    explicit = _toml(tmp_path / "explicit.toml", None, [
        {"from": a, "to": b} for a, b, _ in x + v])
    for parent in (vector, explicit):
        assert _conns(sc.load(parent)) == x + v
        # the vector form removes every element, whichever form the parent wrote
        child = _toml(tmp_path / "c1.toml", parent.name, [{"to": "sensors.x", "remove": True}])
        assert _conns(sc.load(child)) == v
        # one element of it, and re-fed from elsewhere after its removal
        child = _toml(tmp_path / "c2.toml", parent.name, [
            {"to": "sensors.x[2]", "remove": True},
            {"from": "frame.v[1]", "to": "sensors.x[2]"}])
        assert _conns(sc.load(child)) == [x[0], x[2], *v, ("frame.v[1]", "sensors.x[2]", 0.0)]
        # a grandchild adding a connection to a removed input: not taken for a removal
        grand = _toml(tmp_path / "g.toml", "c1.toml", [{"from": "frame.a", "to": "sensors.x"}])
        assert _conns(sc.load(grand)) == v + [
            (f"frame.a[{i}]", f"sensors.x[{i}]", 0.0) for i in (1, 2, 3)]


def test_an_input_fed_by_a_vector_and_a_scalar_is_fed_twice():
    with pytest.raises(MdofError, match=r"input sensors.x\[2\] is fed twice"):
        sc.load(_frame_sensors({"from": "frame.x", "to": "sensors.x"},
                               {"from": "frame.v[1]", "to": "sensors.x[2]"}))


def _types3(cfmu, *conns: dict) -> dict:
    f = str(cfmu("Types3"))
    return {"name": "t3", "experiment": {"start": 0.0, "stop": 1.0, "step": 0.125},
            "components": {n: {"fmu": f} for n in "abc"}, "connections": list(conns)}


def test_an_fmi3_array_and_scalars_named_like_elements_are_kept_apart(cfmu):
    # Types3: the array vec_in / vec_out (3) and the scalars el_in[1..3] / el_out[1..3]
    data = _types3(cfmu, {"from": "a.vec_out", "to": "b.el_in"},
                   {"from": "b.el_out", "to": "c.vec_in"})
    data["record"] = [f"c.vec_out[{i}]" for i in (1, 2, 3)] + ["c.counter"]
    s = sc.load(data)
    assert _conns(s) == [(f"a.vec_out[{i}]", f"b.el_in[{i}]", 0.0) for i in (1, 2, 3)] + [
        (f"b.el_out[{i}]", f"c.vec_in[{i}]", 0.0) for i in (1, 2, 3)]
    # run: vec_out[i] = vec_in[i] + i k (k: steps done), el_out[i] = 10 el_in[i], a.vec_in = i
    # so c.vec_out[i] = 10 (i + i k) + i k = i (10 + 11 k)
    df = run(s).frame()
    k = df["c.counter"].to_numpy()
    assert k.tolist() == list(range(len(df)))
    for i in (1, 2, 3):
        assert np.array_equal(df[f"c.vec_out[{i}]"].to_numpy(), i * (10.0 + 11.0 * k))
    # the array's size against the scalars': refused, naming both
    with pytest.raises(MdofError, match=r"a.vec_out \(3 elements\) -> b.el_in\[1:2\] "
                                        r"\(2 elements\)"):
        sc.load(_types3(cfmu, {"from": "a.vec_out", "to": "b.el_in[1:2]"}))


def _md_only_fmu(path: Path, variables: str) -> Path:
    md = ('<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="3.0" '
          'modelName="Clash" instantiationToken="{x}"><CoSimulation modelIdentifier="Clash"/>'
          f'<ModelVariables><Float64 name="time" valueReference="0" causality="independent" '
          f'variability="continuous"/>{variables}</ModelVariables>'
          '<ModelStructure/></fmiModelDescription>\n')
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("modelDescription.xml", md)
    return path


def test_a_scalar_named_like_an_element_of_its_own_array_is_refused(tmp_path):
    from orchestrator.host.fmi3 import variable_shapes

    f = _md_only_fmu(tmp_path / "clash.fmu",
                     '<Float64 name="x" valueReference="1" causality="input" start="0 0 0">'
                     '<Dimension start="3"/></Float64>'
                     '<Float64 name="x[2]" valueReference="2" causality="input" start="0"/>')
    why = "variable 'x[2]' has the name of an element of array 'x' (x[2])"
    with pytest.raises(MdofError, match=why.replace("[", r"\[").replace("(", r"\(")
                       .replace(")", r"\)").replace("]", r"\]")):
        variable_shapes(model_description(f), f)  # the FMI 3 host's check (Instance3)
    with pytest.raises(MdofError, match="could not tell them apart"):
        sc.load({"name": "clash", "components": {"frame": {"fmu": "Frame"},
                                                 "c": {"fmu": str(f)}},
                 "connections": [{"from": "frame.x", "to": "c.x"}]})


def test_ssp_export_writes_the_expanded_scalar_connections(tmp_path):
    from orchestrator.interop.ssp import export_ssp

    ex = export_ssp("lqr-3modes-35ms", tmp_path / "l.ssp", ["experiment.stop=1"])
    for a, b, d in OLD_LQR_3MODES:
        if not d:
            (sc_, sv), (dc, dv) = a.split(".", 1), b.split(".", 1)
            assert (sc_, sv, dc, dv) in ex.connections, (a, b)
    with zipfile.ZipFile(ex.path) as z:
        ssd = z.read("SystemStructure.ssd").decode()
    assert 'startConnector="x[2]"' in ssd and 'startConnector="x"' not in ssd
