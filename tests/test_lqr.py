"""LQR design (Table 5-II), reconstruction (eqs. 3-6, 3-9), phase shift (eq. 4-2): no FMUs.

References: Table 5-II's printed numbers; a full-state Riccati solution in the report's own
units (lb, in, s) from Table 5-I, computed here independently of the modal code; the
structure of eqs. 3-6 / 3-10; the exact discrete closed loop with a pure delay.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from controller_fmu import modal
from controller_fmu.lqr import LqrControllerCore, design_lqr
from fmu_kit.lti import zoh
from structure_fmu.butterworth import analog_ss, phase_delay
from structure_fmu.report_numbers import TABLE_5_II
from structure_fmu.structure import (
    ALPHA_DEG,
    C_REPORT,
    K_REPORT,
    KC_REPORT,
    M_REPORT,
    Structure,
    drift_matrix,
)

S = Structure()


def _rel(a, b):
    return np.abs(np.asarray(a) - np.asarray(b)) / np.abs(np.asarray(b))


def test_three_modes_reproduce_table_5_ii():
    d = design_lqr(S)
    ref = TABLE_5_II[3]
    g = d.gain[0]
    ok = (_rel(g, ref["gain"]) < 0.01) | (np.abs(g - ref["gain"]) <= 0.00005)
    print("\nG (3 modes)", np.round(g, 4), "Table 5-II", ref["gain"])
    assert ok.all(), g
    cl = d.closed_loop
    print("f (Hz)", np.round(cl.frequency_hz, 3), "zeta (%)", np.round(100 * cl.damping, 2))
    assert (_rel(100 * cl.damping, ref["damping_pct"]) < 0.015).all()
    assert (_rel(cl.frequency_hz, ref["frequency_hz"]) < 0.01).all()


def test_three_mode_modal_design_equals_full_state_riccati_in_report_units():
    """Eq. 2-4/2-5 on the physical state, in lb/in/s straight from Table 5-I."""
    minv = np.linalg.inv(M_REPORT)
    a = np.block([[np.zeros((3, 3)), np.eye(3)], [-minv @ K_REPORT, -minv @ C_REPORT]])
    b1 = np.array([4 * KC_REPORT * np.cos(np.radians(ALPHA_DEG)), 0, 0])
    b = np.concatenate([np.zeros(3), minv @ b1])[:, None]
    q = sla.block_diag(K_REPORT, np.zeros((3, 3)))
    r = 20 * KC_REPORT
    p = sla.solve_continuous_are(a, b, q, np.array([[r]]))
    g_report = (b.T @ p / r)[0]  # u [in] = -G [x in; v in/s]
    np.testing.assert_allclose(design_lqr(S).gain[0], g_report, rtol=1e-6)


def test_mode_one_alone():
    d = design_lqr(S, [0])
    ref = TABLE_5_II[1]
    g = d.gain[0]
    print("\nG (mode 1)", np.round(g, 4), "Table 5-II", ref["gain"], "rel",
          np.round(_rel(g, ref["gain"]), 3))
    assert (_rel(g, ref["gain"]) < 0.07).all()
    cl = d.closed_loop
    z = 100 * cl.damping
    print("zeta (%)", np.round(z, 2), "(Table 5-II", ref["damping_pct"], ")")
    assert _rel(z[0], ref["damping_pct"][0]) < 0.06
    assert z[0] == pytest.approx(13.39, abs=0.01)  # the weighting restricted to mode 1
    # modes 2 and 3 as uncontrolled (Table 5-I: 0.39 / 0.36 %, 6.83 / 11.53 Hz identified)
    np.testing.assert_allclose(z[1:], 100 * S.modal.damping[1:], atol=0.005)
    np.testing.assert_allclose(np.round(z[1:], 2), [0.39, 0.36])
    np.testing.assert_allclose(cl.frequency_hz[1:], S.modal.frequency_hz[1:], rtol=1e-4)
    assert (_rel(cl.frequency_hz[1:], ref["frequency_hz"][1:]) < 0.005).all()
    # the gain is mode 1's shape (eq. 3-6 from all floors: eta_1 = phi_1^T M x)
    phi1 = S.modal.shapes[:, 0]
    np.testing.assert_allclose(g[:3] / g[:3].sum(), phi1 / phi1.sum(), rtol=1e-9)


def test_eq_3_6_is_the_exact_inverse_and_eq_3_9_shows_the_spillover_terms():
    mm = modal.modal_model(S)
    phi_inv = np.linalg.inv(mm.psi)
    for modes in ([0], [1], [0, 2], [0, 1, 2]):
        r = modal.reconstruction_matrix(mm.psi, modes, [True] * 3)
        np.testing.assert_allclose(r, phi_inv[modes], atol=1e-12)
        np.testing.assert_allclose(r @ mm.psi, np.eye(3)[modes], atol=1e-12)  # no spillover
    # eq. 3-9 from story 1: eta_1_hat = eta_1 + (Psi_12 eta_2 + Psi_13 eta_3) / Psi_11 (eq. 3-10)
    r = modal.reconstruction_matrix(mm.psi, [0], [True, False, False])
    np.testing.assert_allclose(r @ mm.psi, [mm.psi[0] / mm.psi[0, 0]], atol=1e-12)
    assert np.abs(r @ mm.psi)[0, 1:].min() > 1.0  # modes 2 and 3 leak in, strongly
    # with floor shapes, story 1 alone is floor 1 alone (d_1 = x_1)
    np.testing.assert_allclose(r @ drift_matrix(3),
                               modal.reconstruction_matrix(mm.phi, [0], [True, False, False]))
    with pytest.raises(ValueError, match="cannot reconstruct"):
        modal.reconstruction_matrix(mm.psi, [0, 1], [True, False, False])


CASES = [  # (modes, compensated delay tau): the report's two conditions
    ([0, 1, 2], 0.035),
    ([0], 0.088),
    ([0], 0.035),
]


@pytest.mark.parametrize("modes,tau", CASES)
def test_phase_shift_keeps_the_designed_damping_under_a_pure_delay(modes, tau):
    h = 0.001
    d = design_lqr(S, modes, tau=tau)
    got = modal.discrete_modes(S, d.gain_comp, h, round(tau / h))
    unc = modal.discrete_modes(S, d.gain, h, round(tau / h))
    designed = d.closed_loop
    print(f"\nmodes {np.add(modes, 1)}, pure delay {tau * 1e3:.0f} ms (h = 1 ms)")
    print(" mode  f designed  f achieved  f uncomp.   zeta designed  achieved  uncompensated")
    for i in range(3):
        print(f"  {i + 1}   {designed.frequency_hz[i]:8.3f}   {got.frequency_hz[i]:8.3f}   "
              f"{unc.frequency_hz[i]:8.3f}   {100 * designed.damping[i]:10.2f} %  "
              f"{100 * got.damping[i]:7.2f} %  {100 * unc.damping[i]:7.2f} %")
    assert got.stable, got.spectral_radius
    for i in modes:
        assert got.damping[i] >= 0.8 * designed.damping[i]
    # without compensation the delay costs damping in the controlled modes
    assert unc.damping[modes].min() < 0.9 * designed.damping[modes].min()


def test_uncompensated_35ms_three_modes_is_unstable():
    """What the exact discrete loop says; lqr-3modes-35ms-uncompensated diverges (FMU test)."""
    d = design_lqr(S)
    unc = modal.discrete_modes(S, d.gain, 0.001, 35)
    assert not unc.stable
    assert unc.damping[0] > 0.05  # mode 1 keeps most of its damping (10.7 %)
    assert (unc.damping[1:] < 0).all()  # modes 2 and 3 are driven unstable (-1.6, -4.9 %)


def test_per_mode_compensation_of_the_filter():
    """35 ms + the Butterworth's phase delay at each designed frequency (DESIGN: 66/72/53 ms)."""
    d = design_lqr(S, tau=0.035, filter_order=3, filter_cutoff=5.0)
    f = d.closed_loop.frequency_hz
    np.testing.assert_allclose(d.tau, 0.035 + phase_delay(3, 5.0, d.omega / (2 * np.pi)))
    assert d.tau == pytest.approx([0.101, 0.107, 0.088], abs=0.0015)
    assert f == pytest.approx([2.27, 6.91, 11.52], abs=0.01)
    # mode 1 with the filter in the loop: both compensations keep it stable and damped
    fss = analog_ss(3, 5.0)
    for kw in ({"tau": 0.088}, {"tau": 0.035, "filter_order": 3}):
        dm = design_lqr(S, [0], **kw)
        got = modal.discrete_modes(S, dm.gain_comp, 0.001, 35, filter_ss=fss)
        print(f"\nmode 1, filter + 35 ms, compensated {1e3 * dm.tau[0]:.1f} ms: "
              f"f {got.frequency_hz[0]:.3f} Hz, zeta {100 * got.damping[0]:.2f} % "
              f"(designed {100 * dm.zeta[0]:.2f} %)")
        assert got.stable
        assert got.damping[0] >= 0.8 * dm.zeta[0]
    # uncompensated, filter + 35 ms take all of mode 1's active damping away
    un = modal.discrete_modes(S, design_lqr(S, [0]).gain, 0.001, 35, filter_ss=fss)
    assert un.damping[0] < 0.01


def test_observation_spillover_with_delay_destabilizes_the_residual_modes():
    """Mode 1 from story 1 alone (eq. 3-9) under 35 ms, compensated: modes 2, 3 unstable."""
    d = design_lqr(S, [0], [True, False, False], tau=0.035)
    got = modal.discrete_modes(S, d.gain_comp, 0.001, 35)
    print("\nfloor 1 only, 35 ms compensated: zeta (%)", np.round(100 * got.damping, 2))
    assert not got.stable
    assert (got.damping[1:] < 0).all()
    full = design_lqr(S, [0], tau=0.035)
    assert modal.discrete_modes(S, full.gain_comp, 0.001, 35).stable  # all stories: stable


def test_discrete_loop_with_hold_equals_stepping_it_by_hand():
    """discrete_loop (hold 5, delay 7, filter) against a direct step-by-step recursion."""
    d = design_lqr(S, tau=0.035)
    h, m, n_d = 0.001, 5, 7
    fa, fb, fc, _ = analog_ss(3, 5.0)
    mono = modal.discrete_loop(S, d.gain_comp, h, n_d, m, (fa, fb, fc, np.zeros((1, 1))))
    a, bf, _ = S.state_space
    ad, bd = zoh(a, (bf @ modal.input_vector(S))[:, None], h)
    fad, fbd = zoh(fa, fb, h)
    rng = np.random.default_rng(3)
    z, xf = rng.standard_normal(6), rng.standard_normal(3)
    held, line = rng.standard_normal(), list(rng.standard_normal(n_d))  # c_(k-1) .. c_(k-d)
    x0 = np.concatenate([z, xf, [held], line])
    for k in range(m):
        c = float(-d.gain_comp[0] @ z) if k == 0 else held
        late = line[-1]
        z, xf = ad @ z + bd[:, 0] * (fc @ xf).item(), fad @ xf + fbd[:, 0] * late
        held, line = c, [c, *line[:-1]]
    np.testing.assert_allclose(mono @ x0, np.concatenate([z, xf, [held], line]), atol=1e-12)


def test_core_samples_and_holds():
    core = LqrControllerCore({"sample_period": 0.005})
    u = np.outer(np.arange(1, 13), np.ones(6)) * 1e-3
    y = core.simulate(u, 0.001)[:, 0]
    k = -core.design.gain_comp_drift[0]
    expected = [k @ u[5 * (i // 5)] for i in range(12)]
    np.testing.assert_allclose(y[:12], expected, rtol=1e-12)
    assert LqrControllerCore().simulate(u, 0.001)[:12, 0] == pytest.approx([k @ r for r in u])


def test_core_parameters_and_errors():
    core = LqrControllerCore({"controlled[2]": False, "controlled[3]": False,
                              "delay_per_mode": True, "delay_mode[1]": 0.05})
    calc = core.calculated()
    assert calc["tau[1]"] == 0.05 and calc["tau[2]"] == 0.0
    np.testing.assert_allclose([calc[f"G[{i}]"] for i in range(1, 7)], design_lqr(S, [0]).gain[0])
    r40 = LqrControllerCore({"r_over_kc": 40.0}).calculated()["G[1]"]
    assert r40 == pytest.approx(design_lqr(S, r=40 * S.kc).gain[0, 0], rel=1e-12)
    assert r40 < 0.9 * design_lqr(S).gain[0, 0]  # more expensive control, smaller gain
    with pytest.raises(ValueError, match="cannot reconstruct"):
        LqrControllerCore({"measured[2]": False})
    with pytest.raises(ValueError, match="no controlled mode"):
        LqrControllerCore({f"controlled[{i}]": False for i in (1, 2, 3)})


def test_mdof_design_json_and_text(capsys):
    import json

    from orchestrator.cli.main import main

    for modes in (1, 3):
        assert main(["design", "lqr", "--modes", str(modes), "--json"]) == 0
        out = json.loads(capsys.readouterr().out)
        assert set(out) == {"gain", "frequency_hz", "damping_pct"}
        d = design_lqr(S, [0] if modes == 1 else [0, 1, 2])
        np.testing.assert_allclose(out["gain"], d.gain[0], atol=1e-6)
        np.testing.assert_allclose(out["damping_pct"], 100 * d.closed_loop.damping, atol=1e-3)
        assert len(out["frequency_hz"]) == 3
    assert main(["design", "lqr", "--delay", "0.035"]) == 0
    text = capsys.readouterr().out
    assert "Table 5-II" in text and f"{TABLE_5_II[3]['gain'][0]:.4f}" in text and "lb/in" in text
    assert "compensated loop stable; uncompensated UNSTABLE" in text
    assert main(["design", "lqr", "--modes", "1", "--delay", "0.035", "--measured", "1",
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["stable"] is False  # observation spillover
    assert main(["design", "lqr", "--measured", "1"]) == 2
    assert "cannot reconstruct 3 modes" in capsys.readouterr().err
    assert main(["design", "lqr", "--delay", "0.0351", "--step", "0.001"]) == 2


def test_weights_that_overdamp_a_mode_are_refused_in_one_line():
    """A heavy kinetic-energy weight (inside its range) makes a controlled mode overdamped:
    refused with the cause (was: 'operands could not be broadcast together ...')."""
    LqrControllerCore({"q_mass": 30.0})  # still oscillatory
    with pytest.raises(ValueError, match=r"^the weights make 1 of the 3 controlled modes "
                                         r"overdamped"):
        LqrControllerCore({"q_mass": 1000.0})
