"""Modal damping on the Frame (damping = "modal"): log decrement of mono-modal free vibration
through the core, the Frame FMU and the master; the structure set reaching the controllers;
refusals."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from fmpy import simulate_fmu

import orchestrator
from controller_fmu import modal
from controller_fmu.lqr import design_lqr
from orchestrator.cosim.scenario import load
from orchestrator.errors import MdofError
from structure_fmu.frame import FrameCore
from structure_fmu.structure import C_SI, K_SI, M_SI, Structure, modal_damping_matrix

ZETA = np.array([0.02, 0.05, 0.08])  # set, far from Table 5-I's 1.61 / 0.39 / 0.36 %
H = 0.001


def _modes() -> tuple[np.ndarray, np.ndarray]:
    """Independent undamped modes: omega (rad/s) and mass-normalized shapes, from eig(M^-1 K)."""
    lam, v = np.linalg.eig(np.linalg.solve(M_SI, K_SI))
    order = np.argsort(lam.real)
    lam, v = lam.real[order], v.real[:, order]
    v = v / np.sqrt(np.einsum("ij,ik,kj->j", v, M_SI, v))
    return np.sqrt(lam), v


def log_decrement_damping(t: np.ndarray, q: np.ndarray, cycles: int) -> tuple[float, float]:
    """(zeta, damped frequency Hz) from the extrema of a decaying oscillation q(t).

    Extrema located by a parabola through the three samples around each discrete extremum;
    ln|extremum| is fitted by a straight line against the half-cycle index over ``cycles``
    cycles: delta = -2 * slope is the log decrement per cycle, zeta = delta / sqrt(4 pi^2 +
    delta^2). The damped period is the fitted spacing of the extrema times 2.
    """
    dq = np.diff(q)
    idx = np.nonzero(np.sign(dq[1:]) != np.sign(dq[:-1]))[0] + 1  # q[idx] is an extremum
    idx = idx[: 2 * cycles + 1]
    assert len(idx) == 2 * cycles + 1, "not enough cycles recorded"
    y0, y1, y2 = q[idx - 1], q[idx], q[idx + 1]
    den = y0 - 2 * y1 + y2
    off = 0.5 * (y0 - y2) / den  # vertex offset in samples
    peak = y1 - 0.25 * (y0 - y2) * off
    tp = t[idx] + off * (t[1] - t[0])
    k = np.arange(len(idx))
    slope = np.polyfit(k, np.log(np.abs(peak)), 1)[0]
    delta = -2.0 * slope
    half_period = np.polyfit(k, tp, 1)[0]
    return delta / np.sqrt(4 * np.pi**2 + delta**2), 1.0 / (2 * half_period)


def _check_mode(t: np.ndarray, x: np.ndarray, i: int, zeta: float, label: str) -> float:
    """x (n_t, 3) from x0 = mode i: mono-modal, log decrement within 1 % of zeta."""
    w, phi = _modes()
    q = x @ M_SI @ phi  # modal coordinates (Phi^T M Phi = I)
    others = np.delete(q, i, axis=1)
    assert np.abs(others).max() < 1e-9 * np.abs(q[:, i]).max(), label  # mono-modal
    cycles = 10 if zeta > 0.03 else 20
    z_fit, f_fit = log_decrement_damping(t, q[:, i], cycles)
    err = z_fit / zeta - 1
    fd = w[i] * np.sqrt(1 - zeta**2) / (2 * np.pi)
    print(f"{label} mode {i + 1}: set {100 * zeta:.3f} %, log decrement {100 * z_fit:.4f} % "
          f"(error {100 * err:+.1e} %), damped {f_fit:.4f} Hz (expected {fd:.4f})")
    assert abs(err) < 0.01, (label, i, z_fit, zeta)
    assert abs(f_fit / fd - 1) < 1e-3
    return err


def _x0(i: int, amplitude: float = 0.005) -> np.ndarray:
    phi = _modes()[1][:, i]
    return amplitude * phi / np.abs(phi).max()


def _duration(i: int, zeta: float) -> float:
    w = _modes()[0][i]
    cycles = 10 if zeta > 0.03 else 20
    return (cycles + 1.5) * 2 * np.pi / w


def test_modal_damping_matrix_diagonalizes_to_the_set_ratios():
    c = modal_damping_matrix(M_SI, K_SI, ZETA)
    w, phi = _modes()
    np.testing.assert_allclose(phi.T @ c @ phi, np.diag(2 * ZETA * w),
                               atol=1e-9 * np.abs(c).max())
    np.testing.assert_allclose(c, c.T, rtol=0, atol=0)
    # classical damping: the damped eigenvalues are -zeta w +- i w sqrt(1 - zeta^2)
    s = Structure(C=c)
    lam = sla.eigvals(s.state_space[0])
    lam = lam[lam.imag > 0]
    lam = lam[np.argsort(np.abs(lam))]
    np.testing.assert_allclose(np.abs(lam), w, rtol=1e-10)
    np.testing.assert_allclose(-lam.real / np.abs(lam), ZETA, rtol=1e-9)


@pytest.mark.parametrize("zeta", [ZETA, None], ids=["set", "default"])
def test_core_log_decrement_per_mode(zeta):
    """Through FrameCore: x0 = mode i, no ground motion, damping = "modal"."""
    z = Structure().modal.damping if zeta is None else zeta  # the default: Table 5-I's ratios
    for i in range(3):
        p = {"damping": "modal"} | {f"x0[{j + 1}]": float(v) for j, v in enumerate(_x0(i))}
        if zeta is not None:
            p |= {f"modal_damping[{j + 1}]": float(zeta[j]) for j in range(3)}
        core = FrameCore(p)
        n = int(_duration(i, z[i]) / H)
        y = core.simulate(np.zeros((n, 4)), H)
        t = H * np.arange(n + 1)
        _check_mode(t, y[:, :3], i, z[i], "core")


def test_frame_fmu_log_decrement_per_mode(fmu_dir):
    """Through the Frame FMU in fmpy."""
    for i in range(3):
        start = {"damping": "modal"} | {f"modal_damping[{j + 1}]": float(ZETA[j])
                                        for j in range(3)}
        start |= {f"x0[{j + 1}]": float(v) for j, v in enumerate(_x0(i))}
        res = simulate_fmu(str(fmu_dir / "Frame.fmu"), start_values=start,
                           stop_time=_duration(i, ZETA[i]), step_size=H, output_interval=H,
                           output=["x[1]", "x[2]", "x[3]"])
        x = np.column_stack([res[f"x[{j + 1}]"] for j in range(3)])
        _check_mode(res["time"], x, i, ZETA[i], "Frame FMU")


def test_master_log_decrement_frame_only():
    """Through the master: uncontrolled, ground motion off, modal damping on the frame."""
    for i in range(3):
        sets = ["ground.scale=0", "frame.damping=modal",
                f"experiment.stop={_duration(i, ZETA[i]):.3f}"]
        sets += [f"frame.modal_damping[{j + 1}]={float(ZETA[j])!r}" for j in range(3)]
        sets += [f"frame.x0[{j + 1}]={float(v)!r}" for j, v in enumerate(_x0(i))]
        res = orchestrator.run("uncontrolled", sets)
        assert res.ok, res.message
        x = np.column_stack([res[f"frame.x[{j + 1}]"] for j in range(3)])
        _check_mode(res.time, x, i, ZETA[i], "master")


def test_calculated_zeta_and_f_are_those_of_the_resulting_c():
    core = FrameCore({"damping": "modal"} | {f"modal_damping[{j + 1}]": float(ZETA[j])
                                             for j in range(3)})
    calc = core.calculated()
    w, _ = _modes()
    np.testing.assert_allclose([calc[f"f[{i}]"] for i in (1, 2, 3)], w / (2 * np.pi),
                               rtol=1e-10)
    np.testing.assert_allclose([calc[f"zeta[{i}]"] for i in (1, 2, 3)], ZETA, rtol=1e-9)
    # the default (matrix) is unchanged: Table 5-I's C
    assert np.array_equal(FrameCore().structure.C, C_SI)


# -- the structure parameter set: frame only, or frame and controllers ----------------------

X0 = np.array([2e-3, 4e-3, 5e-3])
MODAL_SETS = ["damping=modal"] + [f"modal_damping[{j + 1}]={float(ZETA[j])!r}" for j in range(3)]


def _free_lqr(sets: list[str]) -> np.ndarray:
    res = orchestrator.run("lqr-3modes-35ms", ["ground.scale=0", "experiment.stop=1.0"]
                           + [f"frame.x0[{i + 1}]={X0[i]}" for i in range(3)] + sets)
    assert res.ok, res.message
    return np.column_stack([res[f"frame.x[{i}]"] for i in (1, 2, 3)])


def _exact_loop(plant: Structure, design_model: Structure, n: int) -> np.ndarray:
    gain = design_lqr(design_model, tau=0.035).gain_comp
    mono = modal.discrete_loop(plant, gain, H, 35, 1, None)
    state = np.zeros(mono.shape[0])
    state[:3] = X0
    out = np.empty((n, 3))
    for k in range(n):
        out[k] = state[:3]
        state = mono @ state
    return out


def test_modal_damping_on_the_frame_only_keeps_the_controller_design():
    """frame.damping=...: the LQR controller designs on Table 5-I (exact discrete loop with
    the modal plant and the Table 5-I gain)."""
    got = _free_lqr([f"frame.{s}" for s in MODAL_SETS])
    plant = Structure.from_params(dict(s.split("=") for s in MODAL_SETS))
    ref = _exact_loop(plant, Structure(), len(got))
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-10 * np.abs(ref).max())


def test_modal_damping_on_the_structure_set_reaches_the_controller():
    """structure.damping=... (apply_to frame and controller): the LQR design follows it."""
    got = _free_lqr([f"structure.{s}" for s in MODAL_SETS])
    plant = Structure.from_params(dict(s.split("=") for s in MODAL_SETS))
    ref = _exact_loop(plant, plant, len(got))
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-10 * np.abs(ref).max())
    other = _exact_loop(plant, Structure(), len(got))  # the design model makes a difference
    assert np.abs(other - ref).max() > 1e-6 * np.abs(ref).max()


@pytest.mark.parametrize("scenario", ["ioc-closed-35ms", "ioc-open-35ms",
                                      "ioc-open-closed-35ms"])
def test_ioc_scenarios_run_with_modal_damping_on_frame_and_controller(scenario):
    res = orchestrator.run(scenario, ["experiment.stop=2.0"]
                           + [f"structure.{s}" for s in MODAL_SETS])
    assert res.ok, res.message
    assert res.peak("frame.x[3]") > 0


# -- refusals ------------------------------------------------------------------------------

@pytest.mark.parametrize("sets, words", [
    (["frame.damping=modal", "frame.C[1,1]=400.0"], "C[1,1] would be ignored"),
    (["structure.damping=modal", "structure.C[2,3]=1.0"], "C[2,3] would be ignored"),
    (["frame.modal_damping[2]=0.03"], "modal_damping[2] would be ignored"),
    (["frame.damping=viscous"], "expected one of 'matrix', 'modal'"),
])
def test_scenario_refuses_mixed_damping_in_one_line(sets, words):
    with pytest.raises(MdofError) as exc:
        load("uncontrolled", sets)
    msg = str(exc.value)
    assert words in msg and "\n" not in msg and "components.frame" in msg


def test_scenario_refuses_modal_damping_reaching_a_controller_without_the_selector():
    # the selector on the frame only, the ratios in the set that also reaches the controller
    with pytest.raises(MdofError, match="components.controller: .*modal_damping"):
        load("lqr-3modes-35ms", ["frame.damping=modal", "structure.modal_damping[1]=0.03"])


@pytest.mark.parametrize("params, words", [
    ({"damping": "modal", "C[1,1]": 2 * C_SI[0, 0]}, "cannot be combined with a C[i,j]"),
    ({"modal_damping[1]": 0.05}, "damping = 'matrix'"),
    # the ports' range (0 <= zeta <= 0.99), before the rule 0 <= zeta < 1 of the damping model
    ({"damping": "modal", "modal_damping[1]": -0.01}, "modal_damping[1] = -0.01 is outside"),
    ({"damping": "modal", "modal_damping[3]": 1.0}, "modal_damping[3] = 1.0 is outside its range "
     "[0, 0.99]"),
    ({"damping": "modal", "modal_damping[2]": float("nan")}, "modal_damping[2] = nan is outside"),
    ({"damping": "Modal"}, "expected one of"),
])
def test_core_refuses(params, words):
    with pytest.raises(ValueError) as exc:
        FrameCore(params)
    assert words in str(exc.value)


def test_master_reports_an_invalid_ratio_in_one_line():
    with pytest.raises(MdofError) as exc:
        orchestrator.run("uncontrolled", ["frame.damping=modal", "frame.modal_damping[1]=1.5",
                                          "experiment.stop=0.01"])
    msg = str(exc.value)
    assert msg.endswith("modal_damping[1] = 1.5 is outside its range [0, 0.99]"), msg
    assert "\n" not in msg


def test_zero_damping_is_allowed():
    core = FrameCore({"damping": "modal", "modal_damping[1]": 0.0, "modal_damping[2]": 0.0,
                      "modal_damping[3]": 0.0})
    np.testing.assert_allclose(core.structure.C, 0.0, atol=1e-9)
