"""Instantaneous optimal control cores (eqs. 2-9 to 2-15, 5-1): no FMUs.

References: the report's equations as re-derived in docs/instantaneous.md, written out here a
second time in the report's own modal form (complex eigenvectors T, theta, d) and in the
report's units (lb, in, s); a plant that is itself Yang's trapezoidal recursion; the viscous
damper c = (dt/2)(Q/R)/m of the beta = 0 case.
"""

from __future__ import annotations

import numpy as np
import pytest

from controller_fmu.ioc import (
    Q_OVER_R_SI,
    IocClosedLoopCore,
    IocOpenClosedLoopCore,
    IocOpenLoopCore,
    design_ioc,
)
from controller_fmu.modal import continuous_modes, discrete_modes
from fmu_kit.units import G0, INCH, LB_S_PER_IN, LBF
from structure_fmu.ground import load_record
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
TG_REPORT = 4 * KC_REPORT * np.cos(np.radians(ALPHA_DEG))  # lb per in of stroke


class ReportModel:
    """The report's quantities in lb, in, s: A, B (force on floor 1), W, E, Q, R, T, theta."""

    def __init__(self, q_over_r: float, beta: float) -> None:
        minv = np.linalg.inv(M_REPORT)
        self.a = np.block([[np.zeros((3, 3)), np.eye(3)], [-minv @ K_REPORT, -minv @ C_REPORT]])
        self.b = np.concatenate([np.zeros(3), minv[:, 0]])[:, None]  # u = force (lb)
        self.w = np.concatenate([np.zeros(3), -np.ones(3)])  # x0'' in in/s^2
        e = drift_matrix(3)
        self.e = np.block([[e, np.zeros((3, 3))], [np.zeros((3, 3)), e]])
        self.q = q_over_r * np.diag([1, beta, beta, 1, beta, beta])  # R = 1 lb^-2
        self.r = np.array([[1.0]])
        lam, self.t = np.linalg.eig(self.a)
        self.theta = np.diag(lam)  # T^-1 A T (the OCR's "theta = T^-1 dt")
        self.t_inv = np.linalg.inv(self.t)

    def exp_theta(self, dt: float) -> np.ndarray:
        return np.diag(np.exp(np.diag(self.theta) * dt))

    # eq. 2-11a: d(t) = exp(theta dt) [d(t - dt) + T^-1 (B u(t) + W x0''(t)) dt]
    def d_next(self, d, u, ag, dt):
        return self.exp_theta(dt) @ (d + self.t_inv @ (self.b[:, 0] * u + self.w * ag) * dt)

    # eq. 2-10
    def u_open(self, d, ag, dt):
        b, e, q, r = self.b, self.e, self.q, self.r
        m = np.linalg.inv(r + (dt / 2) ** 2 * b.T @ e.T @ q @ e @ b)
        return float((-(dt / 2) * m @ b.T @ e.T @ q @ e @ (self.t @ d + dt / 2 * self.w * ag)).real[0])

    # eq. 2-12
    def u_closed(self, y, dt):
        return float((-(dt / 2) * np.linalg.inv(self.r) @ self.b.T @ self.e.T @ self.q @ y)[0])

    # eqs. 2-13 / 2-14 with the E the OCR dropped: L acts on y = E z
    def u_open_closed(self, y, d, ag, dt):
        b, e, q, r = self.b, self.e, self.q, self.r
        big_l = -np.linalg.inv(np.eye(6) + dt**2 / 8 * q @ e @ b @ np.linalg.inv(r) @ b.T @ e.T) @ q
        arg = y + e @ (self.t @ d + dt / 2 * self.w * ag)
        return float((dt / 4 * np.linalg.inv(r) @ b.T @ e.T @ big_l @ arg).real[0])


def _core_params(q_over_r_report: float, beta: float, dt: float, h: float) -> dict:
    from fmu_kit.units import LB2_S2_PER_IN2

    return {"Q_over_R": q_over_r_report * LB2_S2_PER_IN2, "beta": beta, "dt": dt,
            "sample_period": h}


def _inputs(z_in: np.ndarray, ag_in: float) -> np.ndarray:
    """Core inputs (SI): drifts, drift velocities, ag from z (in, in/s) and ag (in/s^2)."""
    e = drift_matrix(3)
    return np.concatenate([e @ z_in[:3] * INCH, e @ z_in[3:] * INCH, [ag_in * INCH]])


def _trapezoidal_loop(core, rm: ReportModel, ag: np.ndarray, h: float):
    """Close ``core`` around the plant z(t) = T d(t-h) + (h/2)(B u(t) + W ag(t)) (eq. 2-11a).

    The plant's state depends on the force it receives at the same instant, so each step
    solves the (affine) loop u = core(z(u)) exactly. Returns the force history (lb) and, per
    step, (d(t-h), z(t), ag(t), u) for the report's formulas.
    """
    d = np.zeros(6, dtype=complex)
    forces, states = [], []
    for k, a in enumerate(ag):
        def z_of(u, d=d, a=a):
            return (rm.t @ d).real + h / 2 * (rm.b[:, 0] * u + rm.w * a)

        u0 = core.outputs(_inputs(z_of(0.0), a))[0] * TG_REPORT / INCH
        u1 = core.outputs(_inputs(z_of(1.0), a))[0] * TG_REPORT / INCH
        u = u0 / (1.0 - (u1 - u0))
        z = z_of(u)
        core.step(k * h, h, _inputs(z, a))
        forces.append(u)
        states.append((d, z, a, u))
        d = rm.d_next(d, u, a, h)
    return np.array(forces), states


@pytest.fixture(scope="module")
def ag_in() -> np.ndarray:
    rec = load_record("elcentro")
    t = np.arange(0, 6.0, 0.001)
    return 0.25 * np.interp(t, rec.t, rec.ag) * G0 / INCH  # in/s^2, 1 ms grid


@pytest.mark.parametrize("beta", [0.0, 0.5])
@pytest.mark.parametrize("dt,h", [(0.02, 0.02), (0.02, 0.001)])
def test_three_algorithms_identical_on_a_trapezoidal_plant(ag_in, beta, dt, h):
    """Eq. 2-15: the same control force from the three algorithms, to 1e-9 relative."""
    rm = ReportModel(5e4, beta)
    ag = ag_in[:: round(h / 0.001)]
    out = {}
    for core_cls in (IocOpenLoopCore, IocClosedLoopCore, IocOpenClosedLoopCore):
        out[core_cls.MODEL], states = _trapezoidal_loop(
            core_cls(_core_params(5e4, beta, dt, h)), rm, ag, h)
        if dt == h:  # the report's printed forms (Yang's dt = h) on the same plant states
            ref = []
            for d, z, a, _ in states:
                y = rm.e @ z
                ref.append({"IocOpenLoop": rm.u_open(d, a, h),
                            "IocClosedLoop": rm.u_closed(y, h),
                            "IocOpenClosedLoop": rm.u_open_closed(y, d, a, h)}[core_cls.MODEL])
            f = out[core_cls.MODEL]
            assert np.max(np.abs(f - ref)) <= 1e-9 * np.max(np.abs(f)), core_cls.MODEL
    f_open, f_closed, f_oc = out["IocOpenLoop"], out["IocClosedLoop"], out["IocOpenClosedLoop"]
    scale = np.max(np.abs(f_closed))
    print(f"\nbeta={beta} dt={dt} h={h}: peak force {scale:.2f} lb; max relative differences "
          f"open {np.max(np.abs(f_open - f_closed)) / scale:.2e}, open-closed "
          f"{np.max(np.abs(f_oc - f_closed)) / scale:.2e}")
    assert scale > 10.0  # a force that matters (lb)
    assert np.max(np.abs(f_open - f_closed)) <= 1e-9 * scale
    assert np.max(np.abs(f_oc - f_closed)) <= 1e-9 * scale


def test_uncorrected_recursion_is_the_plant_recursion(ag_in):
    """Eq. 2-11a in the open-loop core reproduces the plant's own d(t): same forces to 1e-9."""
    h = 0.001
    rm = ReportModel(5e4, 0.0)
    f_b, _ = _trapezoidal_loop(IocOpenLoopCore(_core_params(5e4, 0.0, 0.02, h)), rm, ag_in, h)
    p = _core_params(5e4, 0.0, 0.02, h) | {"measured_update": False}
    f_a, _ = _trapezoidal_loop(IocOpenLoopCore(p), rm, ag_in, h)
    assert np.max(np.abs(f_a - f_b)) <= 1e-9 * np.max(np.abs(f_b))


def test_beta_0_closed_loop_is_a_viscous_damper_on_story_1():
    """u = -(dt/2)(Q/R)(1/m) dy1/dt: c = 0.01 * 5e4 / 5.6 = 89.29 lb s/in (15.64 kN s/m)."""
    c_report = 0.02 / 2 * 5e4 / 5.6
    core = IocClosedLoopCore({"Q_over_R": Q_OVER_R_SI, "beta": 0.0, "dt": 0.02})
    rng = np.random.default_rng(1)
    for _ in range(5):
        inp = np.concatenate([rng.normal(0, 5e-3, 3), rng.normal(0, 0.1, 3), rng.normal(0, 2, 1)])
        force_n = core.outputs(inp)[0] * S.tendon_gain
        assert force_n == pytest.approx(-c_report * LB_S_PER_IN * inp[3], rel=1e-12)
    g = core.calculated()
    assert g["G[4]"] * TG_REPORT == pytest.approx(c_report, rel=1e-12)  # stroke in/(in/s)
    assert all(g[f"G[{i}]"] == 0 for i in (1, 2, 3, 5, 6))


def test_gain_depends_on_dt_times_q_over_r_only_and_on_beta():
    """The closed-loop gain is linear in dt Q/R; beta adds -beta * story-2 drift velocity."""
    g1 = design_ioc(S, Q_OVER_R_SI, 0.3, 0.02).gain
    g2 = design_ioc(S, 2 * Q_OVER_R_SI, 0.3, 0.01).gain
    np.testing.assert_allclose(g1, g2, rtol=1e-14)
    # y = [d1, d2, d3, d1', d2', d3']: force = -c (d1' - beta d2') (E B has entries 1/m, -1/m)
    c = 0.01 * Q_OVER_R_SI / S.M[0, 0]
    gy = g1[0] @ np.linalg.inv(np.kron(np.eye(2), drift_matrix(3))) * S.tendon_gain
    np.testing.assert_allclose(gy, [0, 0, 0, c, -0.3 * c, 0], rtol=1e-12, atol=1e-9 * c)


def test_phase_shift_restores_stability_of_the_exact_delayed_loop():
    """Exact discrete loop (1 ms, 35 steps): uncompensated, modes 2-3 go unstable; compensated not."""
    d0 = design_ioc(S, Q_OVER_R_SI, 0.0, 0.02)
    d35 = design_ioc(S, Q_OVER_R_SI, 0.0, 0.02, tau=0.035)
    ideal = continuous_modes(S, d0.gain)
    unc = discrete_modes(S, d0.gain, 0.001, 35)
    comp = discrete_modes(S, d35.gain_comp, 0.001, 35)
    print(f"\ndamping % ideal {np.round(100 * ideal.damping, 2)}, 35 ms uncompensated "
          f"{np.round(100 * unc.damping, 2)}, compensated {np.round(100 * comp.damping, 2)}")
    assert unc.damping[2] < 0 and not unc.stable
    assert comp.stable and (comp.damping > ideal.damping * 0.9).all()


def test_sampling_holds_between_samples_and_samples_inside_a_step():
    p = {"sample_period": 0.005}
    inp = np.array([1e-3, 0, 0, 0.05, 0, 0, 0.0])
    a = IocClosedLoopCore(p)
    outs = []
    for k in range(10):
        x = inp * (k + 1)
        outs.append(a.outputs(x)[0])
        a.step(k * 0.001, 0.001, x)
    g = a.calculated()["G[4]"]
    expect = [-g * 0.05 * (5 * (k // 5) + 1) for k in range(10)]
    np.testing.assert_allclose(outs, expect, rtol=1e-12)
    b = IocOpenClosedLoopCore(p)
    b.step(0.0, 0.003, inp)
    b.step(0.003, 0.003, inp)  # the sample at 0.005 falls inside: inputs held at 0.003
    twin = IocOpenClosedLoopCore(p)
    twin.step(0.0, 0.005, inp)
    assert b.outputs(2 * inp)[0] == twin.outputs(inp)[0]  # held from 0.006 on, not fresh


def test_units_of_q_over_r():
    """5e4 lb^2 s^2/in^2 in SI: the gain is the same physical damper in both unit systems."""
    assert Q_OVER_R_SI == pytest.approx(5e4 * (LBF / INCH) ** 2, rel=1e-15)
    c_si = 0.01 * Q_OVER_R_SI / S.M[0, 0]  # N s/m
    assert c_si / LB_S_PER_IN == pytest.approx(0.01 * 5e4 / 5.6, rel=1e-12)


def test_an_overdamped_mode_gets_no_garbage_pole_and_a_finite_compensation():
    """At 10x the report's Q/R (dt = 0.02 s) the law overdamps mode 2: no pole, not a random one."""
    d = design_ioc(S, 10 * Q_OVER_R_SI, 0.0, 0.02, tau=0.035)
    m = continuous_modes(S, d.gain)
    assert m.stable and np.isnan(m.damping[1]) and np.isnan(m.frequency_hz[1])
    assert (m.damping[[0, 2]] > 0).all()
    assert np.isfinite(d.gain_comp).all() and np.isfinite(d.tau).all()
    again = design_ioc(S, 10 * Q_OVER_R_SI, 0.0, 0.02, tau=0.035)
    np.testing.assert_array_equal(again.gain_comp, d.gain_comp)
