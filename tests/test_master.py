"""The master against exact discrete-time references, delays, multi-rate, feedback, guard."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as sig

import orchestrator
from fmu_kit.units import G0, INCH
from structure_fmu.ground import load_record
from structure_fmu.report_numbers import TABLE_5_III
from structure_fmu.structure import Structure


def exact_frame(ag: np.ndarray, force: callable | None, h: float) -> np.ndarray:
    """Monolithic reference: scipy's ZOH discretization, z_(k+1) = Ad z_k + Bd [ag_k, F_k]."""
    s = Structure()
    a, b, w = s.state_space
    ad, bd, *_ = sig.cont2discrete((a, np.column_stack([w, b]), np.eye(6), np.zeros((6, 4))), h,
                                   method="zoh")
    z = np.zeros((len(ag), 6))
    for k in range(len(ag) - 1):
        f = force(k, z) if force else np.zeros(3)
        z[k + 1] = ad @ z[k] + bd @ np.concatenate([[ag[k]], f])
    return z


@pytest.fixture(scope="module")
def uncontrolled():
    return orchestrator.run("uncontrolled")


def test_uncontrolled_equals_exact_discrete_reference(uncontrolled):
    r = uncontrolled
    ec = load_record("elcentro")
    ag = 0.25 * G0 * np.interp(r.time, ec.t, ec.ag)
    np.testing.assert_allclose(r["ground.ag"], ag, rtol=0, atol=1e-12 * np.abs(ag).max())
    z = exact_frame(ag, None, 0.001)
    for i in range(3):
        err = np.max(np.abs(r[f"frame.x[{i + 1}]"] - z[:, i])) / np.max(np.abs(z[:, i]))
        assert err < 1e-9, (i, err)


def test_uncontrolled_peaks_near_table_5_3(uncontrolled):
    report = TABLE_5_III["uncontrolled"]["x"]  # in
    for i in range(3):
        peak = uncontrolled.peak(f"frame.x[{i + 1}]") / INCH
        assert abs(peak / report[i] - 1) < 0.15, (i, peak)


def _chain(tmp_path, record: list[tuple[float, float]], h: float, delays: list[float],
           multiples: list[int] | None = None, cfmu=None) -> orchestrator.cosim.results.Result:
    """ground -> tendon1 -> tendon2 -> ... (ideal tendons pass the stroke through); the
    record's acceleration (m/s2) reaches the first stroke command (m) through the C test
    FMU's unitless feedthrough u -> u_copy (a connection m/s2 -> m is refused)."""
    p = tmp_path / "rec.csv"
    p.write_text("time,acc\n" + "\n".join(f"{t!r},{a / G0!r}" for t, a in record))
    comps = {"ground": {"fmu": "GroundMotion", "parameters": {"record": str(p)}},
             "signal": {"fmu": str(cfmu("Types2"))}}
    conns = [{"from": "ground.ag", "to": "signal.u"}]
    src = "signal.u_copy"
    for i, d in enumerate(delays, 1):
        comps[f"t{i}"] = {"fmu": "ActiveTendon",
                          "step_multiple": (multiples or [1] * len(delays))[i - 1]}
        conns.append({"from": src, "to": f"t{i}.stroke_cmd", "delay": d})
        src = f"t{i}.stroke"
    return orchestrator.run({"name": "chain", "experiment": {"stop": 0.5, "step": h},
                             "components": comps, "connections": conns})


@pytest.mark.parametrize("h, delays, steps", [
    (0.001, [0.035], 35), (0.001, [0.035, 0.053], 88), (0.005, [0.035], 7), (0.001, [0.0], 0)])
def test_delay_is_exactly_n_steps_for_step_and_impulse(tmp_path, h, delays, steps, cfmu):
    k0 = int(round(0.1 / h))
    step = [(0.0, 0.0), ((k0 - 1) * h, 0.0), (k0 * h, 1.0), (1.0, 1.0)]
    r = _chain(tmp_path, step, h, delays, cfmu=cfmu)
    out = r[f"t{len(delays)}.stroke"]
    first = int(np.flatnonzero(out > 0.5)[0])
    assert first == k0 + steps
    assert np.all(out[:first] == 0) and np.all(out[first:] == 1.0)
    impulse = [(0.0, 0.0), ((k0 - 1) * h, 0.0), (k0 * h, 1.0), ((k0 + 1) * h, 0.0), (1.0, 0.0)]
    out = _chain(tmp_path, impulse, h, delays, cfmu=cfmu)[f"t{len(delays)}.stroke"]
    assert np.flatnonzero(out).tolist() == [k0 + steps]


def test_multirate_component_holds_its_output(tmp_path, cfmu):
    rec = [(0.0, 0.0), (1.0, 1.0)]  # a ramp: a 1 ms component would change every step
    r = _chain(tmp_path, rec, 0.001, [0.0, 0.0], multiples=[1, 5], cfmu=cfmu)
    fast, slow = r["t1.stroke"], r["t2.stroke"]
    changes = np.flatnonzero(np.diff(slow)) + 1
    assert changes.size > 50 and np.all(changes % 5 == 0)
    # sampled at its own instants (zero-delay feedthrough): equal to the source there
    np.testing.assert_array_equal(slow[::5], fast[::5])
    assert np.flatnonzero(np.diff(fast)).size > 400


def test_algebraic_loop_is_refused_and_a_delay_breaks_it():
    loop = {"name": "loop", "experiment": {"stop": 0.01},
            "components": {"a": {"fmu": "ActiveTendon"}, "b": {"fmu": "ActiveTendon"}},
            "connections": [{"from": "a.stroke", "to": "b.stroke_cmd"},
                            {"from": "b.stroke", "to": "a.stroke_cmd"}]}
    with pytest.raises(orchestrator.errors.MdofError, match="algebraic loop"):
        orchestrator.run(loop)
    loop["connections"][1]["delay"] = 0.001
    assert orchestrator.run(loop).ok


FEEDBACK = {
    "name": "feedback", "extends": "uncontrolled", "experiment": {"stop": 8.0},
    "components": {
        "sensors": {"fmu": "Sensors"},
        "controller": {"fmu": "VelocityFeedback", "parameters": {"g[1]": 0.004}},
        "tendon": {"fmu": "ActiveTendon"}},
    "connections": (
        [{"from": f"frame.{q}[{i}]", "to": f"sensors.{q}[{i}]"} for q in "xva" for i in (1, 2, 3)]
        + [{"from": f"sensors.drift_velocity[{i}]", "to": f"controller.drift_velocity[{i}]"}
           for i in (1, 2, 3)]
        + [{"from": "controller.u", "to": "tendon.stroke_cmd", "delay": 0.035},
           {"from": "tendon.F", "to": "frame.F[1]"}])}


@pytest.mark.parametrize("delay", [0.035, 0.0])
def test_feedback_loop_equals_monolithic_reference(delay):
    scenario = {**FEEDBACK, "connections": [dict(c) for c in FEEDBACK["connections"]]}
    scenario["connections"][-2]["delay"] = delay
    r = orchestrator.run(scenario)
    assert r.ok, r.message
    s = Structure()
    n = int(round(delay / 0.001))
    g = 0.004 * s.tendon_gain  # N per m/s of story-1 drift velocity
    hist: list[float] = []

    def force(k, z):
        hist.append(-g * z[k, 3])  # story-1 drift velocity = v1
        return np.array([hist[k - n] if k >= n else 0.0, 0.0, 0.0])

    z = exact_frame(r["ground.ag"], force, 0.001)
    for i in range(3):
        err = np.max(np.abs(r[f"frame.x[{i + 1}]"] - z[:, i])) / np.max(np.abs(z[:, i]))
        assert err < 1e-9, (i, err)
    # the feedback is active: it changes the response by more than 5 %
    unc = orchestrator.run("uncontrolled", ["experiment.stop=8"])
    assert r.peak("frame.x[3]") < 0.95 * unc.peak("frame.x[3]")


def test_divergence_guard_stops_and_keeps_results():
    r = orchestrator.run("uncontrolled", ["experiment.stop=10"],)
    full = len(r.time)
    g = orchestrator.run({"extends": "uncontrolled", "experiment": {"stop": 10.0},
                          "guard": {"bounds": {"frame.x[3]": 0.005}}})
    assert g.diverged and not g.ok
    assert "frame.x[3]" in g.message and "exceeds the bound 0.005" in g.message
    t_hit = g.time[-1]
    assert f"t = {t_hit:.6g} s" in g.message and len(g.time) < full
    assert abs(g["frame.x[3]"][-1]) > 0.005 and np.all(np.abs(g["frame.x[3]"][:-1]) <= 0.005)
    np.testing.assert_array_equal(g["frame.x[1]"], r["frame.x[1]"][:len(g.time)])


def test_tripped_interlock_ends_the_run_cleanly(cfmu):
    # the acceleration (m/s2) as a stroke command (m) through a unitless feedthrough
    d = {"experiment": {"stop": 5.0}, "components": {
        "ground": {"fmu": "GroundMotion", "parameters": {"scale": 0.25}},
        "signal": {"fmu": str(cfmu("Types2"))},
        "tendon": {"fmu": "ActiveTendon",
                   "parameters": {"stroke_limit": 0.3, "trip_on_limit": True}}},
         "connections": [{"from": "ground.ag", "to": "signal.u"},
                         {"from": "signal.u_copy", "to": "tendon.stroke_cmd"}]}
    r = orchestrator.run(d)
    assert r.ok and r.error is None and not r.diverged
    assert r.status == "terminated by tendon at t = 1.318 s"
    assert "interlock" in r.message
    assert len(r.time) == 1319 and r.time[-1] == pytest.approx(1.318)


def test_api_frame_and_summary(uncontrolled):
    df = uncontrolled.frame()
    assert list(df.columns[:2]) == ["time", "ground.ag"] and len(df) == 31181
    s = uncontrolled.summary()
    v = s["variables"]["frame.x[3]"]
    assert v["peak"] == pytest.approx(np.abs(df["frame.x[3]"]).max())
    assert df["time"][np.abs(df["frame.x[3]"]).argmax()] == v["t_peak"]
    assert s["steps"] == 31180 and not s["diverged"] and s["realtime_factor"] > 0


def test_loop_without_feedthrough_is_jacobi_and_exact():
    """frame -> VelocityFeedback -> filter (no feedthrough) -> tendon -> frame.F[1], no delay:
    the filter's input at t_k comes from the frame's output at t_k (Gauss-Seidel through the
    feedthrough controller), its output at t_k is its state, and all step from t_k together."""
    from fmu_kit.lti import zoh
    from structure_fmu.butterworth import analog_ss

    scenario = {"extends": "uncontrolled", "experiment": {"stop": 5.0},
                "components": {"controller": {"fmu": "VelocityFeedback",
                                              "parameters": {"g[1]": 0.004}},
                               "filter": {"fmu": "Butterworth"},
                               "tendon": {"fmu": "ActiveTendon"}},
                "connections": [{"from": "frame.drift_velocity[1]",
                                 "to": "controller.drift_velocity[1]"},
                                {"from": "controller.u", "to": "filter.u[1]"},
                                {"from": "filter.y[1]", "to": "tendon.stroke_cmd"},
                                {"from": "tendon.F", "to": "frame.F[1]"}]}
    r = orchestrator.run(scenario)
    assert r.ok, r.message
    gain = Structure().tendon_gain
    fa, fb, fc, _ = analog_ss(3, 5.0)
    fad, fbd = zoh(fa, fb, 0.001)
    xf = np.zeros((3, 1))

    def force(k, z):
        nonlocal xf
        f = gain * (fc @ xf)[0, 0]  # filter output at t_k (its state)
        xf = fad @ xf + fbd * (-0.004 * z[k, 3])  # filter input at t_k: -g v1(t_k)
        return np.array([f, 0.0, 0.0])

    z = exact_frame(r["ground.ag"], force, 0.001)
    for i in range(3):
        err = np.max(np.abs(r[f"frame.x[{i + 1}]"] - z[:, i])) / np.max(np.abs(z[:, i]))
        assert err < 1e-9, (i, err)
    assert np.max(np.abs(r["tendon.F"])) > 100.0  # the loop acts (N)
