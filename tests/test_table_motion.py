"""GroundMotion's table-motion option (table_order, table_cutoff): the exact low-pass of the
piecewise-linear signal against independent references; order 0 changes nothing."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as sig
from fmpy import simulate_fmu
from scipy.integrate import solve_ivp

import orchestrator
from fmu_kit.units import G0
from structure_fmu.ground import GroundMotionCore, banded_white_noise, load_record, table_motion

from .util import steady_state_fit

EC = load_record("elcentro")
T, A = EC.t, 0.25 * G0 * EC.ag


def _lsim_reference(t: np.ndarray, a: np.ndarray, order: int, fc: float,
                    refine: int = 10) -> np.ndarray:
    """scipy.signal.lsim of the transfer function on the signal sampled ``refine`` times finer
    (linear interpolation of the record: the same piecewise-linear input), at the t_k."""
    b, den = sig.butter(order, 2 * np.pi * fc, analog=True)
    tf = np.linspace(t[0], t[-1], refine * (len(t) - 1) + 1)
    _, y, _ = sig.lsim((b, den), np.interp(tf, t, a), tf)
    return y[::refine]


def _ode_reference(t: np.ndarray, a: np.ndarray, order: int, fc: float) -> np.ndarray:
    """The analog filter's ODE (controllable form of the transfer function) integrated by
    DOP853 over each sample interval, the input linear inside it."""
    b, den = sig.butter(order, 2 * np.pi * fc, analog=True)
    am, bm, cm, dm = sig.tf2ss(b, den)
    x = np.zeros(am.shape[0])
    out = [float(dm[0, 0] * a[0])]
    for k in range(len(t) - 1):
        t0, t1, u0, u1 = t[k], t[k + 1], a[k], a[k + 1]

        def f(s, x, t0=t0, t1=t1, u0=u0, u1=u1):
            return am @ x + bm[:, 0] * (u0 + (u1 - u0) * (s - t0) / (t1 - t0))

        x = solve_ivp(f, (t0, t1), x, method="DOP853", rtol=1e-12, atol=1e-16).y[:, -1]
        out.append(float((cm @ x)[0] + dm[0, 0] * u1))
    return np.array(out)


@pytest.mark.parametrize("order", [1, 2, 3, 4, 6, 8])
@pytest.mark.parametrize("fc", [2.0, 5.0, 15.0])
def test_filtered_table_equals_lsim_on_the_piecewise_linear_record(order, fc):
    y = table_motion(T, A, order, fc)
    ref = _lsim_reference(T, A, order, fc)
    err = np.max(np.abs(y - ref)) / np.abs(ref).max()
    print(f"order {order}, {fc} Hz: max |table - lsim| / peak = {err:.1e}")
    assert err < 1e-11


@pytest.mark.parametrize("order, fc", [(1, 5.0), (3, 5.0), (4, 10.0), (6, 2.0)])
def test_filtered_table_equals_the_integrated_ode(order, fc):
    n = 151  # 3 s of El Centro
    y = table_motion(T[:n], A[:n], order, fc)
    ref = _ode_reference(T[:n], A[:n], order, fc)
    err = np.max(np.abs(y - ref)) / np.abs(ref).max()
    print(f"order {order}, {fc} Hz: max |table - ODE| / peak = {err:.1e}")
    assert err < 1e-8


def test_non_uniform_record_equals_the_integrated_ode():
    rng = np.random.default_rng(3)
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.002, 0.03, 120))])
    a = rng.standard_normal(t.size)
    y = table_motion(t, a, 3, 8.0)
    ref = _ode_reference(t, a, 3, 8.0)
    assert np.max(np.abs(y - ref)) < 1e-8 * np.abs(ref).max()


def test_first_order_ramp_is_analytic():
    """Order 1, input r t: y = r (t - tau + tau exp(-t / tau)), tau = 1 / (2 pi fc)."""
    t = 0.01 * np.arange(301)
    r, fc = 2.0, 3.0
    tau = 1 / (2 * np.pi * fc)
    y = table_motion(t, r * t, 1, fc)
    np.testing.assert_allclose(y, r * (t - tau + tau * np.exp(-t / tau)), rtol=0,
                               atol=1e-13 * r * t[-1])


@pytest.mark.parametrize("order", [1, 2, 3, 5])
def test_gain_and_phase_at_the_cutoff(order):
    """A sine at the cutoff: -3 dB and -order * 45 deg (Butterworth), from the steady state."""
    fc, h = 5.0, 0.001
    t = h * np.arange(int(6.0 / h) + 1)
    y = table_motion(t, np.sin(2 * np.pi * fc * t), order, fc)
    late = t > 3.0
    amp = steady_state_fit(t[late], y[late], fc) / -1j  # relative to sin = Re(-i e^{iwt})
    assert abs(abs(amp) - 2**-0.5) < 1e-4
    assert abs(np.angle(amp * np.exp(1j * order * np.pi / 4))) < 1e-3


def test_order_0_is_bit_for_bit_the_record():
    base = GroundMotionCore({"scale": 0.25})
    off = GroundMotionCore({"scale": 0.25, "table_order": 0})
    y_base = base.simulate(np.zeros((31181, 0)), 0.001)
    assert np.array_equal(off.simulate(np.zeros((31181, 0)), 0.001), y_base)
    # the output before this option existed: linear interpolation of scale * g0 * record
    tl, al = T.tolist(), A.tolist()
    old = []
    # at the times Core.simulate steps through: t_0 = 0, t_(k+1) = k h + h
    for tk in [0.0] + [k * 0.001 + 0.001 for k in range(31181)]:
        i = min(int(np.searchsorted(T, tk, side="left")), len(T) - 1)
        if tk > tl[-1]:
            old.append(0.0)
        elif tk == tl[i]:
            old.append(al[i])
        else:
            w = (tk - tl[i - 1]) / (tl[i] - tl[i - 1])
            old.append(al[i - 1] + w * (al[i] - al[i - 1]))
    assert np.array_equal(y_base[:, 0], np.array(old))


def test_fmu_reads_the_filtered_table_by_linear_interpolation(fmu_dir):
    start = {"scale": 0.25, "table_order": 3, "table_cutoff": 5.0, "time_scale": 0.5}
    res = simulate_fmu(str(fmu_dir / "GroundMotion.fmu"), start_values=start, stop_time=10.0,
                       step_size=0.001, output_interval=0.001, output=["ag"])
    table = table_motion(0.5 * T, A, 3, 5.0)  # the filter acts in the table's (scaled) time
    ref = np.interp(res["time"], 0.5 * T, table)
    np.testing.assert_allclose(res["ag"], ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    assert np.abs(res["ag"]).max() < 0.9 * np.abs(A).max()


def test_white_noise_gets_the_same_filter():
    p = {"record": "whitenoise", "wn_duration": 10.0, "wn_seed": 4}
    core = GroundMotionCore(p | {"table_order": 4, "table_cutoff": 5.0})
    wn = banded_white_noise(0.5, 20.0, 0.5, 10.0, 4)
    t = 0.001 * np.arange(wn.size)
    assert np.array_equal(core._a, table_motion(t, wn, 4, 5.0))
    f, p_in = sig.welch(wn, fs=1000.0, nperseg=2048)
    _, p_out = sig.welch(core._a, fs=1000.0, nperseg=2048)
    band = (f > 10) & (f < 18)  # an octave above the cutoff: -24 dB per octave
    assert np.mean(p_out[band] / p_in[band]) < 10 ** (-2.4)


@pytest.mark.parametrize("params, words", [
    ({"table_order": -1}, r"table_order = -1 is outside its range \[0, 10\]"),
    ({"table_order": 11}, r"table_order = 11 is outside its range \[0, 10\]"),
    ({"table_order": 2, "table_cutoff": 0.0}, r"table_cutoff = 0.0 is outside its range \[0.1, "
     r"500\] Hz"),
    ({"table_cutoff": 8.0}, "no effect with table_order = 0"),
])
def test_refusals(params, words):
    with pytest.raises(ValueError, match=words):
        GroundMotionCore(params)


def test_scenario_with_the_table_filter_runs_and_reduces_the_response():
    base = orchestrator.run("uncontrolled", ["experiment.stop=10"])
    tab = orchestrator.run("uncontrolled", ["experiment.stop=10", "ground.table_order=3",
                                            "ground.table_cutoff=3.0"])
    assert tab.ok, tab.message
    assert tab.peak("ground.ag") < base.peak("ground.ag")
    assert tab.peak("frame.a[3]") < base.peak("frame.a[3]")
