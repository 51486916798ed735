"""Every core's description, executed by the Python evaluator, equals the core itself."""

from __future__ import annotations

import numpy as np
import pytest

from controller_fmu.ioc import IocClosedLoopCore, IocOpenClosedLoopCore, IocOpenLoopCore
from controller_fmu.lqr import LqrControllerCore
from controller_fmu.velocity_feedback import VelocityFeedbackCore
from fmu_kit.description import (
    Clamp,
    Description,
    Lti,
    NotDescribable,
    Runner,
    Sampled,
    Sequence,
    Table,
    TripError,
    lift,
    linearize,
    linearize_periodic,
    simulate_description,
)
from fmu_kit.sampling import SampleClock
from fmu_kit.terminate import Terminate
from structure_fmu.butterworth import Butterworth6Core, ButterworthCore
from structure_fmu.delay import DelayCore
from structure_fmu.frame import FrameCore
from structure_fmu.ground import GroundMotionCore
from structure_fmu.sensors import SensorsCore
from structure_fmu.tendon import ActiveTendonCore

H = 0.001
N = 400
#: max error relative to each signal's peak, per case (printed with -rP)
ERRORS: dict[str, float] = {}

# typical input amplitudes per port prefix (SI)
AMP = {"ag": 2.0, "F": 500.0, "x": 5e-3, "v": 0.05, "a": 2.0, "drift": 3e-3,
       "drift_velocity": 0.05, "stroke_cmd": 2e-3, "u": 1.0, "x1": 5e-3}


def _inputs(core, n: int, seed: int = 0, smooth: bool = False) -> np.ndarray:
    rng = np.random.default_rng(seed)
    amp = np.array([AMP[name.split("[")[0]] for name in core.input_names])
    u = rng.standard_normal((n, len(amp)))
    if smooth:  # a band-limited signal (a controller's inputs are sensor signals)
        u = np.cumsum(u, axis=0) / np.sqrt(n)
    return u * amp


def _compare(key: str, make, h: float = H, n: int = N, stop: float | None = None,
             seed: int = 0, u: np.ndarray | None = None, smooth: bool = False) -> float:
    core = make()
    desc = core.describe(h, stop)
    assert isinstance(desc, Description)
    assert desc.inputs == core.input_names and desc.outputs == core.output_names
    u = _inputs(core, n, seed, smooth) if u is None else u
    want = core.simulate(u, h)
    got = simulate_description(desc, u, h)
    peak = np.maximum(np.abs(want).max(axis=0), 1e-300)
    err = float((np.abs(got - want) / peak).max())
    ERRORS[key] = err
    print(f"{key}: max error / peak {err:.2e}")
    assert err <= 1e-12, key
    return err


def _default(cls, **p):
    return lambda: cls(p)


CASES = {
    "Frame": _default(FrameCore),
    "Frame x0 v0 K": _default(FrameCore, **{"x0[2]": 1e-3, "v0[3]": -0.02, "K[1,1]": 3.0e6,
                                            "C[2,2]": 800.0}),
    "GroundMotion elcentro": _default(GroundMotionCore),
    "GroundMotion elcentro-nga scale time_scale": _default(
        GroundMotionCore, record="elcentro-nga", scale=0.37, time_scale=0.73),
    "GroundMotion whitenoise": _default(GroundMotionCore, record="whitenoise", wn_seed=7,
                                        wn_f_low=1.0, wn_f_high=15.0, wn_duration=2.0,
                                        wn_dt=0.002, scale=1.3),
    "ActiveTendon": _default(ActiveTendonCore),
    "ActiveTendon servo limits": _default(ActiveTendonCore, servo_bandwidth=12.0,
                                          stroke_limit=1.5e-3, force_limit=1500.0),
    "ActiveTendon ideal limits": _default(ActiveTendonCore, stroke_limit=1.0e-3,
                                          force_limit=1000.0),
    "ActiveTendon hydraulic": _default(ActiveTendonCore, actuator="hydraulic"),
    "ActiveTendon hydraulic soft leaky limits": _default(
        ActiveTendonCore, actuator="hydraulic", servo_gain=40.0, bulk_modulus=1e8,
        leakage=5e-12, stroke_limit=1.5e-3, force_limit=1500.0),
    "Sensors": _default(SensorsCore),
    "Sensors differentiator": _default(SensorsCore, differentiator_bandwidth=25.0,
                                       **{"measured[2]": False}),
    "Butterworth": _default(ButterworthCore),
    "Butterworth6 order 5": _default(Butterworth6Core, order=5, cutoff=8.0),
    "Delay": _default(DelayCore, delay=0.007, y0=0.25),
    "VelocityFeedback": _default(VelocityFeedbackCore, **{"g[1]": 0.02, "g[2]": -0.01,
                                                          "g[3]": 0.005}),
    "LqrController": _default(LqrControllerCore),
    "LqrController 1 mode 88 ms filter": _default(
        LqrControllerCore, delay=0.088, filter_order=3, **{"controlled[2]": False,
                                                           "controlled[3]": False}),
    "LqrController T 5 ms": _default(LqrControllerCore, sample_period=0.005),
    "LqrController T 2.5 ms": _default(LqrControllerCore, sample_period=0.0025),
    "IocClosedLoop": _default(IocClosedLoopCore),
    "IocClosedLoop 35 ms T 5 ms": _default(IocClosedLoopCore, delay=0.035, sample_period=0.005),
    "IocOpenLoop": _default(IocOpenLoopCore),
    "IocOpenLoop 2-11a": _default(IocOpenLoopCore, measured_update=False, delay=0.035),
    "IocOpenLoop 2-11a sent command": _default(IocOpenLoopCore, measured_update=False,
                                               recursion_sent_command=True, delay=0.035),
    "IocOpenLoop T 2.5 ms": _default(IocOpenLoopCore, sample_period=0.0025, delay=0.035),
    "IocOpenClosedLoop": _default(IocOpenClosedLoopCore, beta=0.5, delay=0.035),
    "IocOpenClosedLoop T 5 ms": _default(IocOpenClosedLoopCore, sample_period=0.005),
}


@pytest.mark.parametrize("key", list(CASES))
def test_description_equals_core(key):
    h = 0.02 if key.startswith("GroundMotion") else H  # 8 s of the record, past the 2 s noise
    _compare(key, CASES[key], h=h, smooth=key.startswith(("Ioc", "Lqr")))


def test_every_core_is_described():
    """Every FMU's core has a description at its defaults (noise-free defaults need no stop)."""
    from orchestrator.export.models import all_cores

    for cls in all_cores():
        desc = cls().describe(H)
        assert desc.model == cls.MODEL
        # NonlinearFrame's is its small-signal linearization, checked in test_nonlinear_frame
        assert cls.NOT_NATIVE or any(k.split()[0] == cls.MODEL for k in CASES), cls.MODEL


def test_a_csv_record_starting_late_is_zero_outside(tmp_path):
    rec = tmp_path / "short.csv"
    rec.write_text("time,acc\n0.05,0.1\n0.07,-0.2\n0.1,0.3\n0.16,0.05\n")
    make = _default(GroundMotionCore, record=str(rec), scale=2.0, time_scale=1.5)
    _compare("GroundMotion csv late start", make, n=300)
    y = simulate_description(make().describe(H), np.zeros((300, 0)))
    assert y[:75].max() == 0 and y[241:].max() == 0 and y[75:241].any()


def test_sensor_noise_is_a_sequence_of_the_core_draws():
    make = _default(SensorsCore, noise_drift=1e-4, noise_velocity=2e-3, noise_acceleration=0.05,
                    seed=3, differentiator_bandwidth=30.0, **{"measured[3]": False})
    _compare("Sensors noise", make, stop=N * H)
    desc = make().describe(H, stop=N * H)
    assert isinstance(desc.block("noise"), Sequence)
    with pytest.raises(IndexError, match="past its end"):
        simulate_description(desc, np.zeros((N + 1, 9)))
    with pytest.raises(NotDescribable, match="Sensors.*stop"):
        make().describe(H)


def test_the_trip_stops_at_the_same_step():
    p = {"stroke_limit": 1e-3, "trip_on_limit": True, "servo_bandwidth": 10.0}
    u = np.zeros((50, 2))
    u[:, 0] = np.linspace(0, 2e-3, 50)
    core, run = ActiveTendonCore(p), Runner(ActiveTendonCore(p).describe(H))
    for k in range(50):
        np.testing.assert_allclose(core.outputs(u[k]), run.outputs(u[k]), rtol=1e-13)
        if abs(u[k, 0]) > 1e-3:
            with pytest.raises(Terminate, match="interlock"):
                core.step(k * H, H, u[k])
            with pytest.raises(TripError, match="interlock"):
                run.step(k * H, H, u[k])
            break
        core.step(k * H, H, u[k])
        run.step(k * H, H, u[k])
    else:
        pytest.fail("no trip")
    assert k == 25


def test_a_large_step_over_several_sample_instants():
    """doStep of 10 ms with T = 2.5 ms (and 4 ms): each instant is processed, inputs held."""
    for cls, p in ((IocOpenLoopCore, {"sample_period": 0.0025, "measured_update": False}),
                   (LqrControllerCore, {"sample_period": 0.004}),
                   (IocOpenClosedLoopCore, {"sample_period": 0.004})):
        _compare(f"{cls.MODEL} h 10 ms T {p['sample_period']}", lambda c=cls, q=p: c(q),
                 h=0.01, n=60, smooth=True)
    # the recursion stepped 4 times in one 10 ms step equals 4 steps of 2.5 ms
    p = {"sample_period": 0.0025, "measured_update": False}
    big, small = IocOpenLoopCore(p), IocOpenLoopCore(p)
    u = _inputs(big, 20, 5)
    for k in range(20):
        big.step(k * 0.01, 0.01, u[k])
        for i in range(4):
            small.step(k * 0.01 + i * 0.0025, 0.0025, u[k])
    np.testing.assert_allclose(big.p, small.p, rtol=1e-12, atol=0)


# -- the sample-and-hold rule ---------------------------------------------------------------
def _lqr_expected(period: float, h: float, u: np.ndarray, k: np.ndarray) -> np.ndarray:
    """y_k by the rule: K times the input held at the latest instant t_j <= t_k, i.e. the
    input of the step whose hold covers t_j (u at t_j itself when t_j is a point)."""
    out = []
    for i in range(len(u)):
        t = i * h
        j = np.floor(t / period + 1e-9)
        tj = j * period
        src = int(np.floor(tj / h + 1e-9))  # the step whose hold covers t_j
        out.append(k @ u[src])
    return np.array(out)


@pytest.mark.parametrize("period", [0.005, 0.0025])
def test_sample_rule_lqr(period):
    core = LqrControllerCore({"sample_period": period})
    u = _inputs(core, 40, 2)
    y = core.simulate(u, H)[:40, 0]
    k = -core.design.gain_comp_drift[0]
    np.testing.assert_allclose(y, _lqr_expected(period, H, u, k), rtol=1e-13, atol=0)
    if period == 0.0025:  # instant 2.5 ms: input at 2 ms, effective from 3 ms on
        assert y[2] == pytest.approx(k @ u[0]) and y[3] == pytest.approx(k @ u[2])
        assert y[5] == pytest.approx(k @ u[5]) and y[8] == pytest.approx(k @ u[7])


@pytest.mark.parametrize("period", [0.005, 0.0025])
def test_sample_rule_ioc_closed_loop(period):
    """The same rule in the IOC controllers (the closed loop is a static law, as the LQR)."""
    core = IocClosedLoopCore({"sample_period": period})
    u = _inputs(core, 40, 2)
    y = core.simulate(u, H)[:40, 0]
    g = IocClosedLoopCore({"sample_period": period}).describe(H).block("sampler").blocks[0].D[0]
    np.testing.assert_allclose(y, _lqr_expected(period, H, u, g), rtol=1e-12, atol=1e-18)


def test_sample_clock():
    c = SampleClock(0.0, 0.0025)
    assert c.due(0.0) and c.take(0.0, 0.001) == 1 and not c.due(0.001)
    assert c.take(0.001, 0.001) == 0 and c.take(0.002, 0.001) == 1 and not c.due(0.003)
    assert c.take(0.003, 0.001) == 0 and c.due(0.005) and c.take(0.005, 0.01) == 4
    assert SampleClock(0.0, 0.005, t=0.0071).j == 2
    assert SampleClock(0.0, 0.0).take(1.0, 5.0) == 1


def test_shipped_periods_unchanged():
    """Period 0 and period = m h: the held value is the old rule's (samples at t0 + j T)."""
    core = LqrControllerCore({"sample_period": 0.005})
    u = _inputs(core, 12, 1)
    y = core.simulate(u, H)[:12, 0]
    k = -core.design.gain_comp_drift[0]
    assert list(y) == [k @ u[5 * (i // 5)] for i in range(12)]


# -- linearize ------------------------------------------------------------------------------
def _run_ss(ss, w: np.ndarray) -> np.ndarray:
    x = np.zeros(ss.A.shape[0])
    y = []
    for wk in w:
        y.append(ss.C @ x + ss.D @ wk)
        x = ss.A @ x + ss.B @ wk
    return np.array(y)


@pytest.mark.parametrize("key", ["Frame", "ActiveTendon", "Butterworth6 order 5", "Delay", "VelocityFeedback",
                                 "Sensors differentiator", "ActiveTendon servo limits",
                                 "ActiveTendon hydraulic", "LqrController", "IocOpenLoop 2-11a",
                                 "IocOpenClosedLoop"])
def test_linearize_equals_the_evaluator_on_small_inputs(key):
    core = CASES[key]()
    if key == "Delay":
        core = DelayCore({"delay": 0.007})  # y0 = 0: linear
    desc = core.describe(H)
    ss = linearize(desc)
    assert ss.small_signal == (key == "ActiveTendon servo limits")
    u = 1e-3 * _inputs(core, 200, 4)
    want = simulate_description(desc, u)[:200]
    got = _run_ss(ss, u)
    assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max()


def test_linearize_frame_is_the_zoh():
    core = FrameCore()
    ss = linearize(core.describe(H))
    ad, bd = core.structure.discrete(H)
    assert np.array_equal(ss.A, ad) and np.array_equal(ss.B, bd)


def test_linearize_sources_are_exogenous():
    ss = linearize(GroundMotionCore().describe(H))
    assert ss.exogenous == ["ag"] and ss.inputs == ["ag"] and ss.D.tolist() == [[1.0]]
    ss = linearize(SensorsCore({"noise_drift": 1e-4}).describe(H, stop=1.0))
    assert ss.exogenous == [f"noise[{i}]" for i in range(1, 10)]
    assert ss.D[0, 9] == 1.0  # drift[1] = x[1] + noise[1] (the Sequence scales by the rms)


def test_periodic_sampling_gives_pieces_and_a_lift():
    core = IocOpenLoopCore({"sample_period": 0.005, "delay": 0.035})
    desc = core.describe(H)
    with pytest.raises(NotDescribable, match="periodic"):
        linearize(desc)
    pieces = linearize_periodic(desc)
    assert len(pieces) == 5 and [p.phase for p in pieces] == list(range(5))
    assert pieces[0].states[-1] == "sampler.held[u]"
    u = 1e-3 * _inputs(core, 200, 6, smooth=True)
    want = simulate_description(desc, u)[:200]
    x = np.zeros(pieces[0].A.shape[0])
    got = []
    for k, wk in enumerate(u):
        p = pieces[k % 5]
        got.append(p.C @ x + p.D @ wk)
        x = p.A @ x + p.B @ wk
    np.testing.assert_allclose(np.array(got), want, rtol=0, atol=1e-12 * np.abs(want).max())
    a, b, c, d = lift(pieces)
    xl, yl = np.zeros(a.shape[0]), []
    for i in range(0, 200, 5):
        w = u[i:i + 5].ravel()
        yl.append((c @ xl + d @ w).reshape(5, -1))
        xl = a @ xl + b @ w
    np.testing.assert_allclose(np.vstack(yl), want, rtol=0, atol=1e-12 * np.abs(want).max())
    with pytest.raises(NotDescribable, match="not a multiple"):
        linearize_periodic(LqrControllerCore({"sample_period": 0.0025}).describe(H))


def test_format_errors():
    with pytest.raises(ValueError, match="algebraic loop"):
        Description("X", H, 0.0, [], ["a"], [Clamp("c1", ["b"], ["a"], -1, 1),
                                             Clamp("c2", ["a"], ["b"], -1, 1)])
    with pytest.raises(ValueError, match="nothing produces"):
        Description("X", H, 0.0, [], ["a"], [Clamp("c1", ["b"], ["a"], -1, 1)])
    with pytest.raises(ValueError, match="only Lti and Clamp"):
        Sampled("s", [], ["y"], [Table("t", "y", [0, 1], [0, 1])], 0.0, 0.0, [0.0])
    # a state-only Lti breaks a loop: no algebraic loop
    lag = Lti("lag", ["a"], ["b"], [[0.5]], [[0.5]], [[1.0]], [[0.0]], [0.0])
    Description("X", H, 0.0, [], ["a"], [lag, Clamp("c", ["b"], ["a"], -1, 1)])
    with pytest.raises(ValueError, match="described for the step"):
        Runner(FrameCore().describe(H)).advance(0.0, 2 * H, np.zeros(4))


def test_zz_print_errors():
    """Summary of the maximum errors (run with -rP)."""
    for k, v in ERRORS.items():
        print(f"{k:50s} {v:.2e}")
