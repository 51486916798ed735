"""Initialization mode: the exchange along zero-delay connections in the order of the
InitialUnknowns dependencies, delayed inputs' prehistory, and our FMUs' true initial outputs.

The C test FMU Types2's ``init_out = 2*u + 1`` follows ``u`` only in initialization mode and is
frozen at its end, so it shows what its input held there (tests/cfmus/README.md).
"""

from __future__ import annotations

import fmpy
import pytest
from fmpy.fmi2 import FMU2Slave

import orchestrator
from orchestrator.errors import MdofError

H = 0.125


def _scenario(fmu, comps: dict, conns: list, record: list, stop: float = 0.5) -> dict:
    return {"name": "init", "experiment": {"stop": stop, "step": H},
            "components": {n: {"fmu": str(fmu), **c} for n, c in comps.items()},
            "connections": conns, "record": record}


def test_initial_values_flow_along_the_initial_dependencies(cfmu, tmp_path):
    log = tmp_path / "b.log"
    t2 = cfmu("Types2")
    r = orchestrator.run(_scenario(
        t2, {"a": {"parameters": {"u": 5.0}}, "b": {"parameters": {"logfile": str(log)}},
             "c": {}},
        [{"from": "a.u_copy", "to": "b.u"},  # a.u_copy = a.u in initialization mode
         {"from": "b.init_out", "to": "c.u"}],  # b.init_out depends on b.u there
        ["a.init_out", "b.init_out", "c.init_out"]))
    assert r.ok
    assert set(r["a.init_out"]) == {11.0}  # 2*5 + 1
    assert set(r["b.init_out"]) == {11.0}  # b.u = a.u_copy = 5 before b.init_out was read
    assert set(r["c.init_out"]) == {23.0}  # c.u = b.init_out = 11
    lines = log.read_text().splitlines()
    assert not any(ln.startswith("FORBIDDEN") for ln in lines)
    enter = lines.index("fmi2EnterInitializationMode OK")
    leave = lines.index("fmi2ExitInitializationMode OK")
    assert any(ln.startswith("fmi2SetReal OK vr=3") for ln in lines[enter:leave])


def test_an_initialization_loop_is_refused_naming_it(cfmu):
    # no loop after initialization (init_out does not depend on u then), one in it
    s = _scenario(cfmu("Types2"), {"a": {}, "b": {}},
                  [{"from": "a.init_out", "to": "b.u"}, {"from": "b.init_out", "to": "a.u"}],
                  ["a.y"])
    with pytest.raises(MdofError, match=r"initialization loop: .*a\.init_out, a\.u, "
                                        r"b\.init_out, b\.u"):
        orchestrator.run(s)
    s["connections"][1]["delay"] = H  # a delay breaks it
    assert orchestrator.run(s).ok


@pytest.mark.parametrize("value, init", [(7.0, 15.0), (None, 1.0)])
def test_a_delayed_input_holds_its_prehistory_in_and_after_initialization(cfmu, value, init):
    b = {"parameters": {"u": value}} if value is not None else {}
    r = orchestrator.run(_scenario(cfmu("Types2"), {"a": {}, "b": b},
                                   [{"from": "a.y", "to": "b.u", "delay": 2 * H}],
                                   ["a.y", "b.u", "b.init_out"]))
    pre = value if value is not None else 0.0
    assert set(r["b.init_out"]) == {init}  # 2 * prehistory + 1
    assert list(r["b.u"][:2]) == [pre, pre]  # until start + delay
    assert list(r["b.u"][2:]) == list(r["a.y"][:-2])


def test_the_ssp_delay_starts_at_the_prehistory(cfmu):
    from orchestrator.cosim import scenario as sc
    from orchestrator.interop.ssp import plan_export

    s = sc.load(_scenario(cfmu("Types2"), {"a": {}, "b": {"parameters": {"u": 7.0}}},
                          [{"from": "a.y", "to": "b.u", "delay": 2 * H}], ["a.y"]))
    comps = plan_export(s)[0]
    delay = next(c for c in comps if c.name.startswith("delay_"))
    assert delay.parameters == {"delay": 2 * H, "y0": 7.0}


def test_our_fmu_gives_its_true_initial_outputs_in_initialization_mode(fmu_dir):
    d = fmpy.extract(str(fmu_dir / "Frame.fmu"))
    md = fmpy.read_model_description(d)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=d,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="f")
    fmu.instantiate()
    fmu.setReal([vr["x0[1]"]], [0.01])
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    x, f1 = fmu.getReal([vr["x[1]"], vr["f[1]"]])
    assert x == 0.01 and f1 == pytest.approx(2.237, abs=1e-3)  # not the start values
    fmu.setReal([vr["x0[1]"]], [0.02])  # a parameter set after a read: made again
    assert fmu.getReal([vr["x[1]"]]) == [0.02]
    fmu.exitInitializationMode()
    assert fmu.getReal([vr["x[1]"]]) == [0.02]
    fmu.doStep(0.0, 0.001)
    fmu.terminate()
    fmu.freeInstance()


def test_our_fmus_declare_their_initial_dependencies(fmu_dir):
    md = fmpy.read_model_description(str(fmu_dir / "Frame.fmu"))
    init = {u.variable.name: {d.name for d in u.dependencies} for u in md.initialUnknowns}
    out = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}
    params = {v.name for v in md.modelVariables if v.causality == "parameter"}
    assert init["x[1]"] == params  # a state: the parameters only
    assert init["a[1]"] == out["a[1]"] | params  # feedthrough: also the inputs
    assert "F[1]" in init["a[1]"] and init["f[1]"] == params


def test_the_master_reads_our_initial_outputs_in_initialization_mode(cfmu):
    r = orchestrator.run({"name": "x0", "experiment": {"stop": 0.01, "step": 0.001},
                          "components": {"frame": {"fmu": "Frame",
                                                   "parameters": {"x0[1]": 0.25}},
                                         "probe": {"fmu": str(cfmu("Types2"))}},
                          "connections": [{"from": "frame.x[1]", "to": "probe.u"}],
                          "record": ["probe.init_out"]})
    assert set(r["probe.init_out"]) == {1.5}  # 2 * 0.25 + 1
