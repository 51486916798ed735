"""Butterworth, Sensors and ActiveTendon against analytic references."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import simulate_fmu

from fmu_kit.terminate import Terminate
from structure_fmu.butterworth import ButterworthCore, phase_delay, response
from structure_fmu.sensors import SensorsCore
from structure_fmu.structure import Structure
from structure_fmu.tendon import ActiveTendonCore

from .util import steady_state_fit


@pytest.mark.parametrize("f, lag_deg", [(2.24, 53.0), (6.80, 176.0), (11.49, 218.0)])
def test_butterworth_fmu_matches_analog_filter(fmu_dir, f, lag_deg):
    h = 0.001
    t = h * np.arange(int(3.0 / h) + 1)
    signal = np.array(list(zip(t, np.sin(2 * np.pi * f * t), strict=True)),
                      dtype=[("time", float), ("u[1]", float)])
    res = simulate_fmu(str(fmu_dir / "Butterworth.fmu"), stop_time=3.0, step_size=h,
                       output_interval=h, input=signal, output=["y[1]"])
    keep = res["time"] >= 1.0  # 3rd-order 5 Hz transients are gone after 1 s
    amp = steady_state_fit(res["time"][keep], res["y[1]"][keep], f)
    hd = amp / -1j  # relative to sin = Re(-i e^{iwt})
    ha = response(3, 5.0, f)[0]
    assert abs(abs(hd) / abs(ha) - 1) < 0.01
    hold = 2 * np.pi * f * h / 2
    dphi = np.degrees(np.angle(hd / ha) + hold)
    assert abs(dphi) < 1.0, dphi
    lag = -np.degrees(np.unwrap([0.0, np.angle(ha)])[1]) % 360
    assert abs(lag - lag_deg) < 1.0
    assert phase_delay(3, 5.0, f)[0] == pytest.approx(np.radians(lag) / (2 * np.pi * f), rel=1e-3)


def test_butterworth_dc_gain_and_order():
    for order in (1, 2, 3, 5):
        y = ButterworthCore({"order": order, "cutoff": 5.0}).simulate(np.ones((3000, 1)), 0.001)
        assert y[-1, 0] == pytest.approx(1.0, abs=1e-9)


def test_sensors_drifts_noise_subset_and_differentiator():
    s = Structure()
    rng = np.random.default_rng(1)
    n = 2000
    x = rng.standard_normal((n, 3)) * 1e-3
    v = rng.standard_normal((n, 3)) * 1e-2
    a = rng.standard_normal((n, 3))
    u = np.hstack([x, v, a])
    y = SensorsCore().simulate(u, 0.001)[:n]
    e = np.eye(3) - np.eye(3, k=-1)
    np.testing.assert_allclose(y[:, :3], x @ e.T, rtol=1e-14)
    np.testing.assert_allclose(y[:, 3:6], v @ e.T, rtol=1e-14)
    np.testing.assert_allclose(y[:, 6:], a, rtol=1e-14)
    noisy = SensorsCore({"noise_drift": 1e-4, "seed": 3, "measured[2]": False}).simulate(u, 0.001)
    assert np.all(noisy[:, 1] == 0) and np.all(noisy[:, 4] == 0) and np.all(noisy[:, 7] == 0)
    err = noisy[:n, 0] - y[:, 0]
    assert abs(err.std() / 1e-4 - 1) < 0.1
    assert np.array_equal(noisy, SensorsCore({"noise_drift": 1e-4, "seed": 3,
                                              "measured[2]": False}).simulate(u, 0.001))
    # finite-bandwidth differentiator: first-order lag of the drift velocity, gain at f
    f, fd, h = 3.0, 20.0, 0.001
    t = h * np.arange(4000)
    vs = np.zeros((4000, 9))
    vs[:, 3] = np.sin(2 * np.pi * f * t)
    yd = SensorsCore({"differentiator_bandwidth": fd}).simulate(vs, h)[:4000, 3]
    amp = steady_state_fit(t[1000:], yd[1000:], f) / -1j
    expected = 1 / (1 + 1j * f / fd) * np.exp(-1j * 2 * np.pi * f * h / 2)
    assert abs(amp / expected - 1) < 2e-3
    assert s.n == 3


def test_tendon_gain_lag_and_limits():
    s = Structure()
    ideal = ActiveTendonCore()
    y = ideal.simulate(np.array([[0.001, 0.002]]), 0.001)
    assert y[0, 0] == pytest.approx(s.tendon_gain * 0.001) == pytest.approx(
        4 * s.kc * np.cos(np.radians(36)) * 0.001)
    # the tension: 4 kc (stroke - cos(alpha) x1), floor 1 at 2 mm
    assert y[0, 2] == pytest.approx(4 * s.kc * (0.001 - np.cos(np.radians(36)) * 0.002))
    lag = ActiveTendonCore({"servo_bandwidth": 10.0})
    step = lag.simulate(np.full((200, 2), 0.001), 0.001)
    tau = 1 / (2 * np.pi * 10.0)
    np.testing.assert_allclose(step[:, 1], 0.001 * (1 - np.exp(-np.arange(201) * 0.001 / tau)),
                               rtol=1e-12)
    lim = ActiveTendonCore({"stroke_limit": 0.002, "force_limit": 1000.0})
    y = lim.simulate(np.array([[0.01, 0.0], [-0.01, 0.0]]), 0.001)
    assert y[0, 1] == 0.002 and y[0, 0] == 1000.0 and y[1, 0] == -1000.0
    trip = ActiveTendonCore({"stroke_limit": 0.002, "trip_on_limit": True})
    with pytest.raises(Terminate, match="interlock"):
        trip.simulate(np.array([[0.01, 0.0]]), 0.001)
