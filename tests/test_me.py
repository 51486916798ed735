"""Model Exchange components in the master (orchestrator/host/me.py), against closed forms,
against fmpy's own ME simulation (``simulate_fmu(fmi_type="ModelExchange")``, CVode) and
against the FMUs' call logs (tests/cfmus: LinearOde, Ball, Stair, Feedthrough, FMI 2 and 3).

Tolerances: rtol = 1e-10 and agreement within 100 rtol of the peak (issue 21's rule for short
runs); event times within 1e-6 s.
"""

from __future__ import annotations

import json
import math
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import fmpy
import numpy as np
import pytest

from orchestrator.cli.main import main
from orchestrator.cosim import scenario as sc
from orchestrator.cosim.master import build_plan, execute, reset_plan, run
from orchestrator.errors import MdofError

RTOL = 1e-10
V = (2, 3)


def lin_exact(t: np.ndarray, omega=2 * math.pi, zeta=0.05, x0=1.0) -> np.ndarray:
    wd = omega * math.sqrt(1 - zeta**2)
    return x0 * np.exp(-zeta * omega * t) * (np.cos(wd * t) + zeta * omega / wd * np.sin(wd * t))


def ball_impacts(g=9.81, e=0.7, h0=1.0, v_min=0.5) -> tuple[list[float], int]:
    """Impact times of the ball dropped from h0, and the impact that ends the run."""
    t, v, out = math.sqrt(2 * h0 / g), math.sqrt(2 * g * h0), []
    while True:
        out.append(t)
        v *= e
        if v < v_min:
            return out, len(out)
        t += 2 * v / g


def no_forbidden(log: Path) -> str:
    text = log.read_text()
    assert "FORBIDDEN" not in text, [ln for ln in text.splitlines() if "FORBIDDEN" in ln]
    assert "Instantiate" in text.splitlines()[0]
    return text


def scenario(comps: dict, stop: float, step: float, record: list[str], conns=()) -> dict:
    return {"name": "me", "experiment": {"stop": stop, "step": step}, "components": comps,
            "connections": [{"from": a, "to": b} for a, b in conns], "record": record}


# ------------------------------------------------------------------ the linear ODE
@pytest.mark.parametrize("v", V)
def test_linear_ode_matches_analytic_and_fmpy(cfmu, tmp_path, v):
    fmu = cfmu(f"LinearOde{v}")
    log = tmp_path / "calls.log"
    r = run(scenario({"ode": {"fmu": str(fmu), "rtol": RTOL,
                              "parameters": {"logfile": str(log)}}}, 2.0, 1e-3,
                     ["ode.x", "ode.v"]))
    assert r.status == "finished"
    exact = lin_exact(r.time)
    err = np.abs(r["ode.x"] - exact).max()
    assert err < 100 * RTOL * np.abs(exact).max()
    ref = fmpy.simulate_fmu(str(fmu), fmi_type="ModelExchange", relative_tolerance=RTOL,
                            stop_time=2.0, output_interval=1e-3, output=["x"])
    assert np.allclose(ref["time"], r.time, atol=1e-12, rtol=0)
    assert np.abs(ref["x"] - r["ode.x"]).max() < 100 * RTOL
    text = no_forbidden(log)
    assert f"fmi{v}EnterContinuousTimeMode" in text
    me = r.model_exchange["ode"]
    assert me["events"] == {"time": 0, "state": 0, "step": 0, "input": 0}
    assert me["rhs_evaluations"] >= me["steps"] > 0 and me["rtol"] == RTOL


def test_rtol_decides_the_error(cfmu):
    """A looser rtol gives a larger error (the setting reaches CVode), still near rtol."""
    errs = []
    for rtol in (1e-4, 1e-8):
        r = run(scenario({"ode": {"fmu": str(cfmu("LinearOde2")), "rtol": rtol}}, 2.0, 1e-2,
                         ["ode.x"]))
        errs.append(np.abs(r["ode.x"] - lin_exact(r.time)).max())
    assert errs[0] > 10 * errs[1] and errs[0] < 1e-3 and errs[1] < 100 * 1e-8


@pytest.mark.parametrize("key, value", [("rtol", 1e-300), ("rtol", 1e-15), ("rtol", 0.5),
                                        ("atol", 1e-200), ("atol", 1e101)])
def test_tolerances_outside_their_range_are_refused(cfmu, key, value):
    """rtol in [100 eps, 0.1], atol in [1e-100, 1e100] (scenario.TOLERANCES): outside, one
    line naming the range (rtol = 1e-300 or atol = 1e-200 used to run into a NaN reported as a
    divergence, rtol = 0.5 to run without error control)."""
    data = scenario({"ode": {"fmu": str(cfmu("LinearOde2")), key: value}}, 0.1, 1e-2, ["ode.x"])
    with pytest.raises(MdofError, match=rf"ode\.{key} must be in \[") as exc:
        sc.load(data)
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize("key, value", [("rtol", 100 * np.finfo(float).eps), ("rtol", 0.1),
                                        ("atol", 1e-100), ("atol", 1e100)])
def test_tolerances_at_their_bounds_run(cfmu, key, value):
    """The range's ends run, finite; the tightest rtol meets the closed form to 1e-9."""
    r = run(scenario({"ode": {"fmu": str(cfmu("LinearOde2")), key: value}}, 1.0, 1e-2,
                     ["ode.x"]))
    assert r.status == "finished" and np.isfinite(r["ode.x"]).all()
    err = np.abs(r["ode.x"] - lin_exact(r.time)).max()
    assert err < (1e-9 if key == "rtol" and value < 1e-10 else 1.0)


def test_max_step_bounds_the_internal_step(cfmu):
    r = run(scenario({"ode": {"fmu": str(cfmu("LinearOde2")), "rtol": 1e-4,
                              "max_step": 1e-3}}, 1.0, 0.1, ["ode.x"]))
    assert r.model_exchange["ode"]["steps"] >= 1000
    assert r.model_exchange["ode"]["max_step"] == 1e-3


# ------------------------------------------------------------------ the bouncing ball
@pytest.mark.parametrize("v", V)
def test_ball_impacts_and_terminate(cfmu, tmp_path, v):
    fmu = cfmu(f"Ball{v}")
    log = tmp_path / "calls.log"
    r = run(scenario({"b": {"fmu": str(fmu), "rtol": RTOL,
                            "parameters": {"logfile": str(log)}}}, 3.0, 1e-3,
                     ["b.h", "b.t_impact", "b.bounces"]))
    impacts, last = ball_impacts()
    assert r.status.startswith("terminated by b")
    assert r.terminated.startswith(f"terminated by b at t = {impacts[-1]:.6g} s")
    seen = sorted(set(r["b.t_impact"]) - {-1.0})
    assert len(seen) == last - 1  # the last impact ends the run before its row
    assert np.abs(np.array(seen) - impacts[:-1]).max() < 1e-6
    assert r.model_exchange["b"]["events"]["state"] == last
    assert r.time[-1] < impacts[-1] <= r.time[-1] + 1e-3
    assert np.all(r["b.h"] > -1e-9)  # never below the floor at a communication point
    ref = fmpy.simulate_fmu(str(fmu), fmi_type="ModelExchange", relative_tolerance=RTOL,
                            stop_time=3.0, output_interval=1e-3, output=["t_impact"])
    ref_impacts = sorted(set(ref["t_impact"]) - {-1.0})
    assert np.abs(np.array(ref_impacts) - seen).max() < 1e-6
    assert f"fmi{v}Terminate" in no_forbidden(log)


# ------------------------------------------------------------------ the time-event stair
@pytest.mark.parametrize("v", V)
@pytest.mark.parametrize("t_first", [0.1, 0.1005])
def test_stair_steps_at_their_times(cfmu, tmp_path, v, t_first):
    """Rises at t_first + i 0.3, each in 2 event iterations; 0.1 falls on a communication
    point (the output there is the risen one), 0.1005 inside a step."""
    log = tmp_path / "calls.log"
    r = run(scenario({"s": {"fmu": str(cfmu(f"Stair{v}")),
                            "parameters": {"logfile": str(log), "t_first": t_first}}},
                     1.0, 1e-3, ["s.y", "s.t_step", "s.area", "s.steps"]))
    times = [t_first + i * 0.3 for i in range(4) if t_first + i * 0.3 <= 1.0 + 1e-12]
    assert sorted(set(r["s.t_step"]) - {-1.0}) == pytest.approx(times, abs=1e-12, rel=0)
    expect = np.array([sum(1.0 for ti in times if ti <= t + 1e-12) for t in r.time])
    assert np.array_equal(r["s.y"], expect)
    area = sum(max(1.0 - ti, 0.0) for ti in times)  # integral of y over [0, 1]
    assert r["s.area"][-1] == pytest.approx(area, abs=1e-9)
    me = r.model_exchange["s"]
    assert me["events"]["time"] == len(times) and me["event_iterations"] >= 2 * len(times)
    update = "fmi2NewDiscreteStates" if v == 2 else "fmi3UpdateDiscreteStates"
    assert no_forbidden(log).count(update) >= 2 * len(times)
    if t_first == 0.1:
        ref = fmpy.simulate_fmu(str(cfmu(f"Stair{v}")), fmi_type="ModelExchange",
                                stop_time=1.0, output_interval=1e-3, output=["y"])
        last = {round(t, 9): y for t, y in zip(ref["time"], ref["y"], strict=True)}
        assert np.array_equal([last[round(t, 9)] for t in r.time], r["s.y"])


@pytest.mark.parametrize("v", V)
def test_step_event_and_terminate_from_completed_integrator_step(cfmu, tmp_path, v):
    """The Stair asks for an event at its first completed integrator step at or after
    0.2505 s (the communication point 0.251: CVode stops at every point) and to terminate
    at the first at or after 0.8 s."""
    log = tmp_path / "calls.log"
    fmu = cfmu(f"Stair{v}")
    r = run(scenario({"s": {"fmu": str(fmu), "parameters": {
        "logfile": str(log), "step_event_at": 0.2505, "stop_at": 0.8}}}, 1.0, 1e-3,
        ["s.t_step_event", "s.y"]))
    assert r.terminated.startswith("terminated by s at t = 0.8 s")
    # a stop at a communication point records that point's row (docs/master.md, the rule of
    # CS components too); fmpy's own ME loop ends one row earlier: compared where both have rows
    assert r.time[-1] == pytest.approx(0.8, abs=1e-12)
    assert sorted(set(r["s.t_step_event"])) == pytest.approx([-1.0, 0.251], abs=1e-12)
    assert r["s.t_step_event"][250] == -1.0 and r["s.t_step_event"][251] == pytest.approx(0.251)
    assert r.model_exchange["s"]["events"]["step"] == 1
    text = no_forbidden(log)
    assert f"fmi{v}CompletedIntegratorStep OK t=0.80" in text
    ref = fmpy.simulate_fmu(str(fmu), fmi_type="ModelExchange", stop_time=1.0,
                            output_interval=1e-3, output=["t_step_event"],
                            start_values={"step_event_at": 0.2505, "stop_at": 0.8})
    assert ref["time"][-1] == pytest.approx(r.time[-2], abs=1e-12)
    assert ref["t_step_event"][-1] == pytest.approx(0.251, abs=1e-12)


# ------------------------------------------------------------------ direct feedthrough
@pytest.mark.parametrize("v", V)
def test_feedthrough_held_inputs_and_discrete_input(cfmu, tmp_path, v):
    """u from Types2's ramp y = 1 + 2 t (held over each step of 0.125 s), offset from its
    Integer counter (a discrete input: Event Mode before each set). Exact: x_{k+1} = e^{-ah}
    x_k + (1 - e^{-ah}) b u_k / a, and y_k = k u_k + x_k + offset_k at the same instant."""
    log = tmp_path / "calls.log"
    h = 0.125
    r = run(scenario({"src": {"fmu": str(cfmu("Types2"))},
                      "f": {"fmu": str(cfmu(f"Feedthrough{v}")), "rtol": RTOL, "atol": 1e-14,
                            "parameters": {"logfile": str(log)}}}, 2.0, h,
                     ["f.x", "f.y", "src.y", "src.counter"],
                     [("src.y", "f.u"), ("src.counter", "f.offset")]))
    assert r.status == "finished"
    a, b, k = 2.0, 1.0, 0.5
    u, off = r["src.y"], r["src.counter"].astype(float)
    x = np.zeros(len(u))
    for i in range(len(u) - 1):
        x[i + 1] = math.exp(-a * h) * x[i] + (1 - math.exp(-a * h)) * b * u[i] / a
    assert np.abs(r["f.x"] - x).max() < 100 * RTOL * np.abs(x).max()
    assert np.abs(r["f.y"] - (k * u + x + off)).max() < 100 * RTOL * np.abs(x).max()
    me = r.model_exchange["f"]
    assert me["events"]["input"] == len(u) - 1  # the counter changes every step
    text = no_forbidden(log)
    assert f"fmi{v}EnterEventMode" in text


def test_me_in_a_loop_with_our_cs_frame(fmu_dir, cfmu):
    """A mixed loop: the CS Frame (pythonfmu, exact ZOH) in free vibration, its x[1] into the
    ME Feedthrough2 (a first-order lag with feedthrough) whose y is the force F[1]. Reference:
    the same loop stepped by hand, the frame by its ZOH matrices (Structure.discrete), the lag
    by its exact discretization for the held input."""
    from structure_fmu.structure import Structure

    h, a, b, k = 1e-3, 30.0, -3e5, -2e4
    r = run(scenario({"frame": {"fmu": "Frame", "parameters": {"x0[1]": 0.01}},
                      "f": {"fmu": str(cfmu("Feedthrough2")), "rtol": RTOL, "atol": 1e-14,
                            "parameters": {"a": a, "b": b, "k": k}}}, 2.0, h,
                     ["frame.x[1]", "frame.x[3]", "f.y"],
                     [("frame.x[1]", "f.u"), ("f.y", "frame.F[1]")]))
    assert r.status == "finished"
    ad, bd = Structure().discrete(h)
    z, xf = np.zeros(6), 0.0
    z[0] = 0.01
    ea = math.exp(-a * h)
    ref = []
    for _ in r.time:
        u = z[0]
        y = k * u + xf
        ref.append((z[0], z[2], y))
        z = ad @ z + bd @ np.array([0.0, y, 0.0, 0.0])
        xf = ea * xf + (1 - ea) * b * u / a
    ref = np.array(ref)
    for j, name in enumerate(["frame.x[1]", "frame.x[3]", "f.y"]):
        peak = np.abs(ref[:, j]).max()
        assert np.abs(r[name] - ref[:, j]).max() < 100 * RTOL * peak, name
    assert np.abs(ref[-1, 0]) < 0.5 * np.abs(ref[:, 0]).max()  # the loop does act


# ------------------------------------------------------------------ the guard, reuse, CLI
def test_nan_derivative_is_a_divergence(cfmu, tmp_path):
    p = tmp_path / "nan.toml"
    p.write_text(f'name = "nan"\nexperiment = {{ stop = 1.0, step = 0.01 }}\n'
                 f'[components.ode]\nfmu = "{cfmu("LinearOde2")}"\n'
                 'parameters = { nan_at = 0.5 }\n')
    assert main(["run", str(p), "--no-progress", "--out", str(tmp_path / "o")]) == 1
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["status"] == "diverged"
    assert "a NaN in component ode's derivative der(v) at t = 0.5" in s["message"]


def test_summary_json_counts_events(cfmu, tmp_path):
    p = tmp_path / "ball.toml"
    p.write_text(f'name = "ball"\nexperiment = {{ stop = 3.0, step = 0.01 }}\n'
                 f'[components.b]\nfmu = "{cfmu("Ball3")}"\nrtol = 1e-8\nmax_step = 0.05\n')
    assert main(["run", str(p), "--no-progress", "--out", str(tmp_path / "o")]) == 0
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    me = s["model_exchange"]["b"]
    assert me["interface"] == "ModelExchange" and me["rtol"] == 1e-8
    assert me["events"]["state"] == ball_impacts()[1] and me["max_step"] == 0.05
    run_json = json.loads((tmp_path / "o" / "run.json").read_text())
    assert run_json["scenario"]["components"]["b"]["rtol"] == 1e-8


@pytest.mark.parametrize("v", V)
def test_reset_reuse(cfmu, v):
    """fmi2Reset / fmi3Reset reuse (sweeps): other parameters and solver settings on the same
    instances, then back: each run equals a fresh one bit for bit (events counted anew)."""
    fmu = str(cfmu(f"Ball{v}"))
    s1 = sc.load(scenario({"b": {"fmu": fmu, "rtol": RTOL}}, 3.0, 1e-3, ["b.h", "b.v"]))
    s2 = sc.load(scenario({"b": {"fmu": fmu, "rtol": 1e-8, "parameters": {"e": 0.5}}}, 3.0,
                          1e-3, ["b.h", "b.v"]))
    plan = build_plan(s1)
    try:
        r1 = execute(s1, plan)
        plan = reset_plan(s2, plan)
        r2 = execute(s2, plan)
        plan = reset_plan(s1, plan)
        r1b = execute(s1, plan)
    finally:
        for i in plan.instances.values():
            i.free()
    fresh2 = run(s2)
    assert np.array_equal(r2.data, fresh2.data) and r2.terminated == fresh2.terminated
    assert np.array_equal(r1b.data, r1.data)
    assert r1b.model_exchange == r1.model_exchange
    assert r2.model_exchange["b"]["rtol"] == 1e-8
    assert r2.model_exchange["b"]["events"]["state"] == ball_impacts(e=0.5)[1]


def test_analyze_refuses_a_foreign_me_fmu(cfmu, tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_text(f'name = "s"\nexperiment = {{ stop = 1.0, step = 0.001 }}\n'
                 f'[components.ode]\nfmu = "{cfmu("LinearOde2")}"\n')
    assert main(["analyze", str(p)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "a foreign FMU" in err[0]


@pytest.mark.parametrize("fmu, iface, msg", [
    ("LinearOde2", "cs", "the FMU offers no co-simulation interface"),
    ("Types2", "me", "the FMU offers no model exchange interface"),
])
def test_interface_refusals(cfmu, tmp_path, capsys, fmu, iface, msg):
    p = tmp_path / "s.toml"
    p.write_text(f'name = "s"\nexperiment = {{ stop = 1.0, step = 0.125 }}\n'
                 f'[components.c]\nfmu = "{cfmu(fmu)}"\ninterface = "{iface}"\n')
    assert main(["run", str(p), "--no-progress", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and msg in err[0] and "components.c.interface" in err[0]


def test_bad_interface_value(tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_text('name = "s"\n[components.c]\nfmu = "Frame"\ninterface = "model-exchange"\n')
    assert main(["run", str(p), "--no-progress", "--out", str(tmp_path / "o")]) == 2
    assert 'interface: expected "cs" or "me"' in capsys.readouterr().err


def test_ssp_names_the_me_interface(cfmu, tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(f'name = "s"\nexperiment = {{ stop = 1.0, step = 0.125 }}\n'
                 f'[components.ode]\nfmu = "{cfmu("LinearOde2")}"\n'
                 f'[components.src]\nfmu = "{cfmu("Types2")}"\n')
    out = tmp_path / "s.ssp"
    assert main(["export-ssp", str(p), "-o", str(out)]) == 0
    ssd = ET.fromstring(zipfile.ZipFile(out).read("SystemStructure.ssd"))
    impl = {c.get("name"): c.get("implementation")
            for c in ssd.iter("{http://ssp-standard.org/SSP1/SystemStructureDescription}Component")}
    assert impl["ode"] == "ModelExchange" and impl["src"] in (None, "CoSimulation")


@pytest.mark.parametrize("v", V)
def test_both_engines_step_me_components_alike(cfmu, v):
    """The compiled engine steps an ME component through thunks into its Python methods
    (host/me.py, MeStepper.c_step): the same rows, events and stop as the Python loop, for the
    ball (state events, terminate) and the feedthrough (held and discrete inputs)."""
    cases = [
        (scenario({"b": {"fmu": str(cfmu(f"Ball{v}")), "rtol": 1e-8}}, 3.0, 1e-3,
                  ["b.h", "b.t_impact", "b.bounces"]), "b"),
        (scenario({"src": {"fmu": str(cfmu("Types2"))},
                   "f": {"fmu": str(cfmu(f"Feedthrough{v}")), "rtol": 1e-8}}, 2.0, 0.125,
                  ["f.x", "f.y", "src.y", "src.counter"],
                  [("src.y", "f.u"), ("src.counter", "f.offset")]), "f"),
    ]
    for data, me in cases:
        r = {e: run(data, engine=e) for e in ("c", "python")}
        assert (r["c"].engine, r["python"].engine) == ("c", "python")  # no silent fallback
        assert r["c"].status == r["python"].status and r["c"].terminated == r["python"].terminated
        assert np.array_equal(r["c"].time, r["python"].time)
        for name in data["record"]:
            assert np.array_equal(r["c"][name], r["python"][name]), name
        assert r["c"].model_exchange[me]["events"] == r["python"].model_exchange[me]["events"]


def test_sweep_over_an_me_component(cfmu, tmp_path):
    """mdof sweep (in process, instances reused by reset): the ball's restitution and rtol as
    axes; each point ends at its analytic time of rest."""
    from orchestrator.sweep import engine as sw

    scen = tmp_path / "ball.toml"
    scen.write_text(f'name = "ball"\nexperiment = {{ stop = 3.0, step = 0.01 }}\n'
                    f'record = ["b.h", "b.bounces"]\n[components.b]\nfmu = "{cfmu("Ball2")}"\n')
    f = tmp_path / "s.toml"
    f.write_text(f'scenario = "{scen}"\n[axes]\n"b.e" = [0.5, 0.7, 0.8]\n'
                 '"b.rtol" = [1e-8]\n')
    res = sw.run(f, out=tmp_path / "out", workers=0, progress=False)
    t = res.table
    assert list(t["status"]) == ["ok"] * 3 and t["reused"].iloc[1:].all()
    for e, msg in zip(t["b.e"], t["error"], strict=True):
        impacts, _ = ball_impacts(e=e)
        if impacts[-1] < 3.0:  # the ball comes to rest (terminate) within the run
            assert msg == f"terminated by b at t = {impacts[-1]:.6g} s"
        else:
            assert not isinstance(msg, str)
