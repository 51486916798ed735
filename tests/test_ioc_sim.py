"""Instantaneous optimal control FMUs in the master: Table 5-III, delay, eq. 2-11a vs 2-11b.

References: the report's Table 5-III; a VelocityFeedback FMU as the viscous damper of the
beta = 0 law; the exact discrete delayed loop (controller_fmu.modal.discrete_modes) and the
continuous model of the controller's own recursion for the growth rates seen in simulation.
Peaks of El Centro at 25 % occur before 6 s (uncontrolled 2.7-4.6 s), so the runs that only
compare peaks stop at 8 s; the whole record gives the same table (README).
"""

from __future__ import annotations

import numpy as np
import pytest

from controller_fmu.ioc import Q_OVER_R_SI, design_ioc
from controller_fmu.modal import continuous_modes, discrete_modes, modal_model
from orchestrator import run
from orchestrator.study.ioc_study import (
    ALGORITHMS,
    FLOORS,
    RESPONSES,
    baseline_peaks,
    efficiency_metrics,
    table_5_iii,
    table_markdown,
)
from structure_fmu.structure import K_SI, Structure

STOP = ["experiment.stop=8.0"]
NOISE = ["sensors.noise_drift=5e-5", "sensors.noise_velocity=1e-3", "sensors.seed=3"]
K_ERR = [f"controller.K[{i + 1},{j + 1}]={float(1.05 * K_SI[i, j])!r}"
         for i in range(3) for j in range(3)]
S = Structure()


@pytest.fixture(scope="module")
def table(fmu_dir):
    return table_5_iii(STOP)


def test_table_5_iii(table):
    """dt = 0.02 s puts every algorithm in the report's 27-41 % band (printed with the report)."""
    print("\nTable 5-III: this model (report, difference)\n" + table_markdown(table))
    for alg in ALGORITHMS:
        assert 27.0 <= table[alg]["efficiency_pct"] <= 41.0, alg
        assert table[alg]["status"] == "ok"


def test_table_5_iii_on_native_fmus_equals_the_pythonfmu_table(table):
    """mdof study ioc --table runs the build asked for (native by default where a compiler
    is): every number within 1e-12 relative of the pythonfmu table."""
    import shutil

    if shutil.which("gcc") is None:
        pytest.skip("no gcc")
    nat = table_5_iii(STOP, "native")
    assert nat.keys() == table.keys()
    for row, vals in table.items():
        assert nat[row].keys() == vals.keys()
        for k, v in vals.items():
            w = nat[row][k]
            if isinstance(v, float):
                assert w == pytest.approx(v, rel=1e-12, abs=1e-12 * 100), (row, k)
            else:
                assert w == v, (row, k)


def test_exact_plant_three_algorithms_agree_within_one_point(table):
    lines, worst = [], 0.0
    for q in RESPONSES:
        for i in FLOORS:
            reds = [table[alg][f"red_pct:{q}[{i}]"] for alg in ALGORITHMS]
            spread = max(reds) - min(reds)
            worst = max(worst, spread) if q == "drift" else worst
            lines.append(f"{q}[{i}]: " + ", ".join(f"{a} {r:.3f}" for a, r in zip(ALGORITHMS, reds,
                                                                               strict=True))
                         + f"  (spread {spread:.3f} points)")
    forces = [table[alg]["force_pct"] for alg in ALGORITHMS]
    print("\nreductions % on the exact plant, 35 ms compensated:\n" + "\n".join(lines)
          + f"\npeak force % of weight: {np.round(forces, 3)}")
    assert worst <= 1.0
    assert max(forces) - min(forces) <= 0.05 * max(forces)


def test_beta_0_closed_loop_is_the_story_1_damper_in_the_master(fmu_dir):
    """IocClosedLoop (beta = 0, no delay) against a monolithic exact-ZOH frame with F = -c v1."""
    c = 0.01 * Q_OVER_R_SI / S.M[0, 0]  # (dt/2)(Q/R)/m, N s/m
    res = run("ioc-closed-35ms", ["experiment.stop=4.0", "delay.tendon.stroke_cmd=0.0",
                                     "controller.delay=0.0"])
    ad, bd = S.discrete(0.001)
    z = np.zeros(6)
    x3 = [z[2]]
    for ag in res["ground.ag"][:-1]:
        z = ad @ z + bd @ np.array([ag, -c * z[3], 0.0, 0.0])
        x3.append(z[2])
    assert np.max(np.abs(res["frame.x[3]"] - x3)) <= 1e-9 * np.max(np.abs(x3))
    assert res.peak("tendon.F") > 100.0  # N: a force that matters


def _mode3_growth(res, t0: float, t1: float) -> float:
    """Growth rate (1/s) of the mode-3 modal coordinate's envelope between t0 and t1."""
    mm = modal_model(S)
    x = np.column_stack([res[f"frame.x[{i}]"] for i in FLOORS])
    eta3 = x @ (S.M @ mm.phi[:, 2])  # eta = Phi^T M x
    period = 2 * np.pi / mm.omega[2]
    t = res.time
    edges = np.arange(t0, t1, period)
    peaks = [np.abs(eta3[(t >= lo) & (t < lo + period)]).max() for lo in edges[:-1]]
    return float(np.polyfit(edges[:-1] + period / 2, np.log(peaks), 1)[0])


def test_delay_uncompensated_mode_3_unstable_compensated_stable(fmu_dir):
    """Free vibration in mode 3 under the 35 ms delay, against the exact discrete loop."""
    mm = modal_model(S)
    x0 = 1e-3 * mm.phi[:, 2] / np.max(np.abs(mm.phi[:, 2]))
    sets = ["ground.scale=0.0", "experiment.stop=2.0", *(f"frame.x0[{i}]={float(x0[i - 1])!r}"
                                                         for i in FLOORS)]
    d0 = design_ioc(S, Q_OVER_R_SI, 0.0, 0.02)
    d35 = design_ioc(S, Q_OVER_R_SI, 0.0, 0.02, tau=0.035)
    pred_unc = discrete_modes(S, d0.gain, 0.001, 35).poles[2].real
    pred_comp = discrete_modes(S, d35.gain_comp, 0.001, 35).poles[2].real
    unc = run("ioc-closed-35ms", sets + ["controller.delay=0.0"])
    comp = run("ioc-closed-35ms", sets)
    g_unc, g_comp = _mode3_growth(unc, 0.3, 2.0), _mode3_growth(comp, 0.1, 1.0)
    print(f"\nmode-3 growth rate (1/s): uncompensated {g_unc:.3f} (exact discrete loop "
          f"{pred_unc:.3f}), compensated {g_comp:.3f} ({pred_comp:.3f})")
    assert g_unc > 0.5 and g_unc == pytest.approx(pred_unc, rel=0.1)
    assert g_comp < -1.0 and g_comp == pytest.approx(pred_comp, rel=0.15)


def test_uncorrected_2_11a_vs_corrected_2_11b(fmu_dir, table):
    """35 ms delay, sensor noise, controller's K 5 % high: what each form of d(t) does.

    The uncorrected form has no measurement to correct its model: its internal recursion is
    the ideal controlled frame. Driven by the designed command it stays stable and only loses
    efficiency to the model error; driven by the phase-shifted command actually sent, the
    recursion itself is unstable (mode 3) and the command grows at the rate the controller's
    own model predicts.
    """
    base = baseline_peaks("uncontrolled", tuple(STOP))
    rows = {"2-11b, delay only": table["open"]}
    for label, sets in [("2-11b, + noise + K error", NOISE + K_ERR),
                        ("2-11a, + noise + K error", NOISE + K_ERR
                         + ["controller.measured_update=false"]),
                        ("2-11a, delay only", ["controller.measured_update=false"])]:
        rows[label] = efficiency_metrics("ioc-open-35ms", STOP + sets, base)
    print("\nopen-loop control, efficiency % / peak force % of weight:")
    for k, r in rows.items():
        print(f"  {k:<26} {r['efficiency_pct']:6.2f}  {r['force_pct']:5.2f}  {r['status']}")
    b_ok, b_err = rows["2-11b, delay only"], rows["2-11b, + noise + K error"]
    a_err = rows["2-11a, + noise + K error"]
    assert abs(b_err["efficiency_pct"] - b_ok["efficiency_pct"]) < 1.0
    assert a_err["status"] == "ok" and a_err["efficiency_pct"] < b_err["efficiency_pct"] - 3.0

    sent = run("ioc-open-35ms", STOP + NOISE + K_ERR + ["controller.measured_update=false",
                                                        "controller.recursion_sent_command=true"])
    model = Structure(K=1.05 * K_SI)
    internal = continuous_modes(model, design_ioc(model, Q_OVER_R_SI, 0.0, 0.02, 0.035).gain_comp)
    sigma = float(internal.poles.real.max())
    t, c = sent.time, np.abs(sent["controller.u"])
    win = np.arange(5.0, 8.0, 0.25)
    env = [c[(t >= lo) & (t < lo + 0.25)].max() for lo in win]
    rate = float(np.polyfit(win + 0.125, np.log(env), 1)[0])
    print(f"  2-11a driven by the sent command: |u| grows at {rate:.3f} 1/s, the controller's "
          f"recursion has an eigenvalue with Re = {sigma:.3f} 1/s (damping "
          f"{np.round(100 * internal.damping, 2)} %)")
    assert not internal.stable and rate == pytest.approx(sigma, rel=0.1)


def test_which_dt_reproduces_the_band(table):
    """Of dt = 1, 10, 20, 40 ms only 20 ms lands in 27-41 %; 1 ms gives almost no control."""
    base = baseline_peaks("uncontrolled", tuple(STOP))
    eff = {dt: efficiency_metrics("ioc-closed-35ms", STOP + [f"controller.dt={dt}"],
                                  base)["efficiency_pct"] for dt in (0.001, 0.01, 0.04)}
    eff[0.02] = table["closed"]["efficiency_pct"]
    print("\nclosed loop, efficiency % by dt (s):",
          ", ".join(f"{dt}: {e:.1f}" for dt, e in sorted(eff.items())))
    assert eff[0.001] < 5.0
    assert [dt for dt, e in eff.items() if 27.0 <= e <= 41.0] == [0.02]
