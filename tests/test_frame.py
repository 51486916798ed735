"""Frame core and FMU against Table 5-I and analytic solutions."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from fmpy import simulate_fmu

from fmu_kit.units import LB_PER_IN
from structure_fmu.frame import FrameCore
from structure_fmu.report_numbers import TABLE_5_I
from structure_fmu.structure import C_REPORT, K_REPORT, M_REPORT, Structure

from .util import steady_state_fit

REPORT_HZ = np.array(TABLE_5_I["frequency_hz"])  # Table 5-I, identified


def test_modal_properties_match_table_5_1():
    m = Structure().modal
    np.testing.assert_allclose(m.frequency_hz, [2.237, 6.804, 11.487], atol=0.0015)
    np.testing.assert_allclose(100 * m.damping, [1.61, 0.39, 0.36], atol=0.006)
    assert np.all(np.abs(m.frequency_hz / REPORT_HZ - 1) < 0.005)


def test_si_conversion_and_mode_shapes():
    s = Structure()
    # the same eigenproblem in report units gives the same frequencies
    w2 = sla.eigh(K_REPORT, M_REPORT, eigvals_only=True)
    np.testing.assert_allclose(np.sqrt(w2) / (2 * np.pi), s.modal.undamped_hz, rtol=1e-12)
    np.testing.assert_allclose(s.K[0, 0], 15649 * LB_PER_IN)
    phi = s.modal.shapes
    np.testing.assert_allclose(phi.T @ s.M @ phi, np.eye(3), atol=1e-12)
    # Table 5-I modal matrix, identified on the table: the model's shapes differ by < 0.05
    table = np.array([[0.262, 0.743, 0.583], [0.568, 0.373, -0.728], [0.780, -0.555, 0.360]])
    unit = phi / np.linalg.norm(phi, axis=0)
    np.testing.assert_allclose(np.abs(unit), np.abs(table), atol=0.05)
    assert C_REPORT.shape == (3, 3)


def test_zoh_cache_and_exactness():
    s = Structure()
    ad, bd = s.discrete(0.001)
    assert s.discrete(0.001)[0] is ad  # cached
    a, b, w = s.state_space
    np.testing.assert_allclose(ad, sla.expm(a * 0.001), rtol=1e-13, atol=1e-15)


def _analytic_free(s: Structure, z0: np.ndarray, t: np.ndarray) -> np.ndarray:
    """z(t) = V exp(Lambda t) V^-1 z0 from the eigen-decomposition of A."""
    a, _, _ = s.state_space
    lam, v = np.linalg.eig(a)
    c = np.linalg.solve(v, z0)
    return np.real((v[None, :, :] * np.exp(np.outer(t, lam))[:, None, :]) @ c)


def test_frame_fmu_free_vibration_matches_modal_solution(fmu_dir):
    x0 = [0.002, 0.005, 0.008]
    start = {f"x0[{i + 1}]": x0[i] for i in range(3)}
    res = simulate_fmu(str(fmu_dir / "Frame.fmu"), start_values=start, stop_time=2.0,
                       step_size=0.001, output_interval=0.001,
                       output=["x[1]", "x[2]", "x[3]", "v[1]", "v[2]", "v[3]"])
    s = Structure()
    z = _analytic_free(s, np.array([*x0, 0, 0, 0]), res["time"])
    for i in range(3):
        err = np.max(np.abs(res[f"x[{i + 1}]"] - z[:, i])) / np.max(np.abs(z[:, i]))
        assert err < 1e-9, (i, err)
        err_v = np.max(np.abs(res[f"v[{i + 1}]"] - z[:, 3 + i])) / np.max(np.abs(z[:, 3 + i]))
        assert err_v < 1e-9, (i, err_v)


@pytest.mark.parametrize("f", [1.0, 2.237, 6.804, 11.487])
def test_frame_harmonic_steady_state_matches_frf(f):
    """Ground acceleration sin(w t), sampled and held at h: amplitude within 0.1 %, phase lag
    beyond the analytic one equal to the hold's half step w h / 2."""
    h, w = 0.001, 2 * np.pi * f
    s = Structure()
    a, _, wv = s.state_space
    hz = np.linalg.solve(1j * w * np.eye(6) - a, wv)  # analytic FRF ag -> z
    core = FrameCore()
    # start on the discrete steady state so that no free transient pollutes the fit
    ad, bd = s.discrete(h)
    zd = np.linalg.solve(np.exp(1j * w * h) * np.eye(6) - ad, bd[:, 0])
    core.z = np.imag(zd)  # response to Im(e^{i w t}) = sin(w t)
    n = int(round(4 / f / h)) * 1
    t = h * np.arange(n)
    u = np.zeros((n, 4))
    u[:, 0] = np.sin(w * t)
    y = core.simulate(u, h)[:n]
    for i in range(3):
        amp = steady_state_fit(t, y[:, i], f)  # of Re(A e^{iwt}); sin = Re(-i e^{iwt})
        expected = -1j * hz[i]
        assert abs(abs(amp) / abs(expected) - 1) < 1e-3
        lag = np.angle(expected / amp)
        assert abs(lag - w * h / 2) < 0.05 * w * h / 2 + 1e-6, (lag, w * h / 2)
