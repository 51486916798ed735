"""The servo-hydraulic actuator with control-structure interaction (``structure_fmu.hydraulic``,
``ActiveTendon`` with ``actuator = "hydraulic"``) against independent references:

* its transfer functions against the issue's four physical equations solved in the Laplace
  domain (valve, oil column, piston balance), and its exact ZOH against the analytic step
  responses;
* the kinematic limit: loop gain and oil stiffness x 1e3, no leakage, give the kinematic
  actuator's ``lqr-3modes-35ms`` peaks within 0.5 %;
* a monolithic continuous state space of frame plus actuator (numpy/scipy only): ``mdof
  analyze``'s poles of ``uncontrolled-as-run`` approach it at least in proportion to h;
* the FRF zero of the command-to-tension response at the first mode of the frame without the
  tendons' stiffness (K - 4 kc cos^2 alpha e1 e1^T), and the stiff actuator's flat force;
* natural velocity feedback as damping: analyze's mode-1 damping of ``uncontrolled-as-run``
  against the decay fitted to a simulated free vibration from the mode-1 shape;
* the kinematic default is unchanged by the new connection frame.x[1] -> tendon.x1.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

from orchestrator.analysis.closed_loop import compose, make_parts
from orchestrator.analysis.frf import loop_input_frf
from orchestrator.analysis.stability import loop_modes
from orchestrator.cosim import master
from orchestrator.cosim import scenario as sc
from structure_fmu.hydraulic import AREA, BULK_MODULUS, LEAKAGE, SERVO_GAIN, VALVE_GAIN, VOLUME, Hydraulic
from structure_fmu.structure import ALPHA_SI, C_SI, K_SI, KC_SI, M_SI, Structure
from structure_fmu.tendon import ActiveTendonCore

CA = math.cos(ALPHA_SI)
KT = 4.0 * KC_SI
# loop gain k_q k_p / A x 1000 (servo gain x 500, valve flow x 2) and oil stiffness 2 beta A^2 / V
# x 1000 (chamber volume / 1000), inside every parameter's physical range (docs/models.md)
STIFF = ["tendon.actuator=hydraulic", f"tendon.servo_gain={SERVO_GAIN * 500!r}",
         f"tendon.valve_gain={VALVE_GAIN * 2!r}", f"tendon.oil_volume={VOLUME / 1e3!r}",
         "tendon.leakage=0"]
CMD = "controller.u -> tendon.stroke_cmd"


def _physical(s: complex, kp: float = SERVO_GAIN, beta: float = BULK_MODULUS,
              cl: float = LEAKAGE) -> tuple[complex, complex]:
    """x_p per unit cmd and per unit x1 from the four equations, unknowns (x_p, dp, q):
    q = k_q k_p (cmd - x_p); (V / 2 beta) s dp = q - A s x_p - c_l dp; A dp = k_t (x_p - cos a x1).
    """
    kq = VALVE_GAIN
    m = np.array([[kq * kp, 0.0, 1.0],
                  [AREA * s, VOLUME / (2 * beta) * s + cl, -1.0],
                  [-KT, AREA, 0.0]], dtype=complex)
    xc = np.linalg.solve(m, np.array([kq * kp, 0, 0], dtype=complex))[0]
    xx = np.linalg.solve(m, np.array([0, 0, -KT * CA], dtype=complex))[0]
    return xc, xx


@pytest.mark.parametrize("kw", [{}, {"servo_gain": 40.0, "bulk_modulus": 1e8, "leakage": 5e-12},
                                {"leakage": 0.0}])
def test_transfer_functions_equal_the_physical_equations(kw):
    hy = Hydraulic(KC_SI, ALPHA_SI, **kw)
    a, b, c, d = hy.continuous
    phys = {"kp": kw.get("servo_gain", SERVO_GAIN), "beta": kw.get("bulk_modulus", BULK_MODULUS),
            "cl": kw.get("leakage", LEAKAGE)}
    for f in [0.0, 0.3, 1.37, 2.24, 10.0, 50.0, 300.0]:
        s = 2j * np.pi * f
        g = (c @ np.linalg.solve(s * np.eye(1) - a, b) + d)[0]
        ref = _physical(s, **phys)
        np.testing.assert_allclose(g, ref, rtol=1e-12, atol=1e-15)


def test_exact_zoh_equals_the_analytic_step_responses():
    hy = Hydraulic(KC_SI, ALPHA_SI)
    wa, gl, r, p = hy.loop_gain, hy.leakage_rate, KT / hy.oil_stiffness, hy.pole
    h, n = 1e-3, 100
    t = np.arange(n + 1) * h
    inst = {"actuator": "hydraulic", "output_step": 0.0}  # instantaneous outputs
    core = ActiveTendonCore(inst)
    y = core.simulate(np.tile([1e-3, 0.0], (n, 1)), h)  # a 1 mm command step
    np.testing.assert_allclose(y[:, 1], 1e-3 * wa / (wa + gl) * (1 - np.exp(-p * t)),
                               rtol=1e-11, atol=1e-18)
    core = ActiveTendonCore(inst)
    y = core.simulate(np.tile([0.0, 1e-3], (n, 1)), h)  # floor 1 displaced 1 mm at t = 0
    ref = 1e-3 * CA * (gl / (wa + gl) + (r / (1 + r) - gl / (wa + gl)) * np.exp(-p * t))
    np.testing.assert_allclose(y[:, 1], ref, rtol=1e-11, atol=1e-18)
    np.testing.assert_allclose(y[:, 2], KT * (y[:, 1] - CA * 1e-3), rtol=1e-12)
    np.testing.assert_allclose(y[:, 0], KT * CA * y[:, 1], rtol=1e-12)


def test_the_kinematic_limit():
    names = [f"frame.{q}[{i}]" for q in ("x", "drift", "a") for i in (1, 2, 3)] + ["tendon.F"]
    kin = master.run("lqr-3modes-35ms")
    hyd = master.run("lqr-3modes-35ms", STIFF)
    for v in names:
        assert hyd.peak(v) == pytest.approx(kin.peak(v), rel=5e-3), v


def _monolithic(hy: Hydraulic) -> np.ndarray:
    """Poles of the continuous frame (Table 5-I) plus actuator, state [x, v, z]."""
    a, b, c, d = hy.continuous
    mi = np.linalg.inv(M_SI)
    e1 = np.eye(3)[:, 0]
    big = np.zeros((7, 7))
    big[:3, 3:6] = np.eye(3)
    big[3:6, :3] = -mi @ K_SI + np.outer(mi @ e1, e1) * KT * CA * d[0, 1]
    big[3:6, 3:6] = -mi @ C_SI
    big[3:6, 6] = mi @ e1 * KT * CA * c[0, 0]
    big[6, 0], big[6, 6] = b[0, 1], a[0, 0]
    return np.linalg.eigvals(big)


def test_analyze_poles_converge_to_the_continuous_model():
    mono = _monolithic(Hydraulic(KC_SI, ALPHA_SI))
    errs = []
    for h in (1e-3, 5e-4, 2.5e-4):
        s = sc.load("uncontrolled-as-run", [f"experiment.step={h!r}", f"tendon.output_step={h!r}"])
        cl = compose(s, make_parts(s))
        got = np.log(cl.eigenvalues()) / cl.dt
        err = max(np.min(np.abs(got - m)) / abs(m) for m in mono)
        errs.append(err)
    print("relative pole error at h = 1, 0.5, 0.25 ms:", [f"{e:.3e}" for e in errs])
    assert errs[0] < 2e-2
    assert errs[1] <= 0.51 * errs[0] and errs[2] <= 0.51 * errs[1]


def _frf(sets: list[str], out: str, f: np.ndarray) -> np.ndarray:
    """Exact FRF of the composed loop from the command (loop cut at the controller's output,
    so the frame, actuator and tendons respond open loop) to ``out``."""
    return loop_input_frf("lqr-3modes-35ms", sets, CMD, [out], f)[out]


def test_frf_zero_at_the_frame_without_the_tendons():
    k0 = K_SI.copy()
    k0[0, 0] -= KT * CA ** 2
    f0 = math.sqrt(sla.eigh(k0, M_SI, eigvals_only=True)[0]) / (2 * math.pi)
    assert f0 == pytest.approx(1.37, abs=0.01)
    f = np.linspace(0.8, 2.0, 2401)
    for sets in (["tendon.actuator=hydraulic"], []):
        mag = np.abs(_frf(sets, "tendon.tension", f))
        f_min = f[np.argmin(mag)]
        print(sets, "tension FRF minimum at", f_min, "Hz; bare frame", f0)
        assert f_min == pytest.approx(f0, rel=0.02)
        assert mag.min() < 0.2 * mag[0]  # a dip: 0.13 with the frame's damping
    f = np.linspace(0.05, 20.0, 400)
    force = np.abs(_frf(STIFF, "tendon.F", f)) / (KT * CA)
    assert np.max(np.abs(force - 1)) < 0.01


def test_natural_velocity_feedback_as_damping():
    st = Structure()
    phi = st.modal.shapes
    x0 = phi[:, 0] * 5e-3 / np.abs(phi[:, 0]).max()
    s = sc.load("uncontrolled-as-run")
    lm = loop_modes(compose(s, make_parts(s)), make_parts(s))
    s1 = lm.mode_s[0]
    zeta_pred = -s1.real / abs(s1)
    run = master.run("uncontrolled-as-run", ["ground.scale=0", "experiment.stop=20.0",
                                             *[f"frame.x0[{i + 1}]={float(x0[i])!r}"
                                               for i in range(3)]]).frame()
    t = run["time"].to_numpy()
    x = run[[f"frame.x[{i}]" for i in (1, 2, 3)]].to_numpy()
    q = x @ (st.M @ phi[:, 0])
    k = np.flatnonzero((q[1:-1] > q[:-2]) & (q[1:-1] >= q[2:])) + 1
    a, b, c = q[k - 1], q[k], q[k + 1]
    dk = 0.5 * (a - c) / (a - 2 * b + c)
    tp = t[k] + dk * (t[1] - t[0])
    peak = b - 0.25 * (a - c) * dk
    rate, _ = np.polyfit(tp, np.log(peak), 1)
    wd = 2 * np.pi / np.mean(np.diff(tp))
    zeta_fit = -rate / math.hypot(rate, wd)
    print(f"mode 1 damping: predicted {100 * zeta_pred:.4f} %, fitted {100 * zeta_fit:.4f} %, "
          f"frame alone {100 * st.modal.damping[0]:.4f} %")
    assert zeta_fit == pytest.approx(zeta_pred, rel=0.02)
    assert zeta_pred < st.modal.damping[0]  # the oil column's compliance takes damping away


@pytest.mark.parametrize("name", ["lqr-3modes-35ms", "ioc-closed-35ms"])
def test_the_kinematic_default_ignores_the_new_connection(name, tmp_path: Path):
    text = (Path(sc.__file__).parent.parent / "scenarios" / f"{name}.toml").read_text()
    cut = text.index("[[connections]]\n# floor 1 moves the tendons' anchorage")
    without = tmp_path / f"{name}.toml"
    without.write_text(text[:cut])
    sets = ["experiment.stop=5.0"]
    a = master.run(name, sets).frame()
    b = master.run(str(without), sets).frame()
    assert "tendon.x1" not in b or not b["tendon.x1"].any()
    cols = [c for c in b.columns if c not in ("tendon.x1", "tendon.tension")]
    assert a[cols].to_numpy().tobytes() == b[cols].to_numpy().tobytes()


def test_the_shipped_calibrated_actuator_reproduces_its_cost():
    """calibrated-actuator (docs/calibration.md): its recorded cost is what its values give on
    uncontrolled-as-run, and it is no better than the frame without actuator dynamics (the
    finding: within its bounds, linear CSI does not close the uncontrolled gap)."""
    from orchestrator.cosim.parameter_sets import read_set
    from orchestrator.study import calibration as cal
    from orchestrator.study.measurement import tendon_overrides

    shipped = read_set("calibrated-actuator")
    assert shipped["values"]["actuator"] == "hydraulic"
    targets = cal.read_targets(cal.TARGETS / "table-5-iii-uncontrolled.csv")

    def cost(res) -> float:
        v = res.summary()["variables"]
        return 0.5 * sum(t.weight * ((v[t.variable][t.metric] - t.value) / t.value) ** 2
                         for t in targets)

    got = cost(master.run("uncontrolled-as-run", tendon_overrides()))
    assert got == pytest.approx(shipped["source"]["cost"], rel=1e-6)
    assert got >= cost(master.run("uncontrolled"))
    assert not any(p["identified"] for p in shipped["source"]["parameters"].values())
