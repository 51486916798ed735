"""The LqrController FMU in the report's loops, run by the master through fmpy (no mocks)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as sig
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

import orchestrator
from controller_fmu import modal
from controller_fmu.lqr import design_lqr
from fmu_kit.units import INCH
from orchestrator.analysis import frf as an
from structure_fmu.butterworth import analog_ss
from structure_fmu.structure import Structure

S = Structure()
FLOORS = [f"frame.x[{i}]" for i in (1, 2, 3)]
ACCS = [f"frame.a[{i}]" for i in (1, 2, 3)]


def _calculated(fmu_path, params: dict) -> dict[str, float]:
    """Instantiate the FMU with fmpy, set parameters, initialize, read calculated parameters."""
    md = read_model_description(str(fmu_path))
    vr = {v.name: v for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu_path)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="lqr")
    fmu.instantiate()
    try:
        fmu.setupExperiment(startTime=0.0)
        for name, value in params.items():
            setter = fmu.setBoolean if isinstance(value, bool) else fmu.setReal
            setter([vr[name].valueReference], [value])
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        calc = [v for v in md.modelVariables if v.causality == "calculatedParameter"]
        return dict(zip([v.name for v in calc], fmu.getReal([v.valueReference for v in calc]),
                        strict=True))
    finally:
        fmu.terminate()
        fmu.freeInstance()


def test_fmu_designs_at_initialization_and_exposes_gains(fmu_dir):
    path = fmu_dir / "LqrController.fmu"
    three = _calculated(path, {"delay": 0.035})
    d3 = design_lqr(S, tau=0.035)
    np.testing.assert_allclose([three[f"G[{i}]"] for i in range(1, 7)], d3.gain[0], rtol=1e-12)
    np.testing.assert_allclose([three[f"Gc[{i}]"] for i in range(1, 7)], d3.gain_comp[0],
                               rtol=1e-12)
    np.testing.assert_allclose([three[f"zeta[{i}]"] for i in (1, 2, 3)],
                               [0.1277, 0.1227, 0.0545], rtol=0.015)
    one = _calculated(path, {"controlled[2]": False, "controlled[3]": False,
                             "K[1,1]": 1.05 * S.K[0, 0]})  # the design follows the parameters
    s2 = Structure(K=S.K + np.diag([0.05 * S.K[0, 0], 0, 0]))
    np.testing.assert_allclose([one[f"G[{i}]"] for i in range(1, 7)],
                               design_lqr(s2, [0]).gain[0], rtol=1e-12)
    assert one["tau[1]"] == 0.0


def _augmented_run(name: str, stop: float, filt: bool,
                   hold: int) -> tuple[np.ndarray, np.ndarray]:
    """Free vibration from x0 through the master, and the exact discrete recursion."""
    x0 = np.array([2e-3, 4e-3, 5e-3])
    sets = ["ground.scale=0", f"experiment.stop={stop}",
            f"controller.sample_period={hold * 0.001 if hold > 1 else 0.0}"] + [
        f"frame.x0[{i + 1}]={x0[i]}" for i in range(3)]
    res = orchestrator.run(name, sets)
    assert res.ok, res.message
    if name == "lqr-3modes-35ms":
        gain = design_lqr(S, tau=0.035).gain_comp
    else:
        gain = design_lqr(S, [0], tau=0.088).gain_comp
    mono = modal.discrete_loop(S, gain, 0.001, 35, hold, analog_ss(3, 5.0) if filt else None)
    state = np.zeros(mono.shape[0])
    state[:3] = x0
    got = np.column_stack([res[v] for v in FLOORS])[::hold]  # at the sample instants
    ref = np.empty_like(got)
    for k in range(len(got)):
        ref[k] = state[:3]
        state = mono @ state
    return got, ref


@pytest.mark.parametrize("name,filt,hold", [("lqr-3modes-35ms", False, 1),
                                            ("lqr-1mode-filter-88ms", True, 1),
                                            ("lqr-3modes-35ms", False, 5)])
def test_cosimulation_equals_the_exact_discrete_loop(name, filt, hold):
    """The FMU loop (sensors, controller, 35 ms delay, filter, tendon, frame; the controller
    sampling every step or every 5 ms) is the model the stability analysis evaluates: same
    trajectory to rounding."""
    got, ref = _augmented_run(name, 1.5, filt, hold)
    assert np.abs(ref).max() > 1e-3
    np.testing.assert_allclose(got, ref, atol=1e-12 * np.abs(ref).max() + 1e-15, rtol=1e-9)


@pytest.fixture(scope="module")
def elcentro():
    return orchestrator.run("uncontrolled"), orchestrator.run("lqr-3modes-35ms")


def test_el_centro_peaks_are_reduced_on_every_floor(elcentro):
    unc, lqr = elcentro
    assert lqr.ok, lqr.message
    print("\nEl Centro 25 %: peak    uncontrolled   lqr-3modes-35ms   reduction")
    for var, unit, scale in ((FLOORS, "in", 1 / INCH), (ACCS, "g", 1 / 9.80665)):
        for v in var:
            a, b = unc.peak(v), lqr.peak(v)
            print(f"  {v:<11} {a * scale:10.4f} {unit:<2} {b * scale:10.4f} {unit:<2}   "
                  f"{100 * (1 - b / a):5.1f} %")
            assert b < 0.8 * a
    print(f"  peak stroke {lqr.peak('tendon.stroke') / INCH:.4f} in, peak force "
          f"{lqr.peak('tendon.F') / 4.4482216152605:.0f} lb "
          f"({100 * lqr.peak('tendon.F') / 4.4482216152605 / 6250:.1f} % of the weight)")


def test_uncompensated_35ms_diverges_in_the_higher_modes():
    """Without phase shift the 35 ms delay makes modes 2 and 3 unstable (test_lqr): under
    El Centro the guard stops the run, and the growing motion oscillates at mode 3."""
    res = orchestrator.run("lqr-3modes-35ms-uncompensated")
    assert res.diverged and "exceeds the bound 0.05" in res.message
    assert res.time[-1] < 10.0
    x1 = res["frame.x[1]"][-1000:]
    f, p = sig.periodogram(x1 - x1.mean(), fs=1000.0)
    f_peak = f[np.argmax(p)]
    print(f"\nuncompensated: {res.message}; dominant frequency of the last second {f_peak:.1f} Hz")
    assert 10.0 < f_peak < 13.0


def test_observation_spillover_diverges_and_all_floors_do_not():
    bad = orchestrator.run("lqr-1mode-floor1-only", ["experiment.stop=10"])
    print(f"\nlqr-1mode-floor1-only: {bad.message}")
    assert bad.diverged and "frame.x[" in bad.message
    good = orchestrator.run("lqr-1mode-floor1-only",
                            ["experiment.stop=10", "controller.measured[2]=true",
                             "controller.measured[3]=true"])
    assert good.ok, good.message
    assert max(good.peak(v) for v in FLOORS) < 0.02  # stays well inside the guard


def _whitenoise(name: str) -> orchestrator.cosim.results.Result:
    return orchestrator.run({
        "extends": name, "experiment": {"stop": 30.0, "output_interval": 0.005},
        "components": {"ground": {"parameters": {"wn_duration": 30.0}}},
        "record": {"variables": ["ground.ag", *ACCS]}})


def test_white_noise_frfs_controlled_peaks_lower_and_shifted():
    unc = an.acceleration_frfs(_whitenoise("uncontrolled-whitenoise"), nperseg=2048)
    lqr = an.acceleration_frfs(_whitenoise("lqr-3modes-35ms-whitenoise"), nperseg=2048)
    d = design_lqr(S, tau=0.035)
    bands = [(1.0, 4.0), (5.0, 9.5), (9.5, 14.0)]
    print("\nacceleration FRF peaks (Hz, |a/ag|): uncontrolled -> lqr-3modes-35ms")
    for i, v in enumerate(ACCS):
        pu = an.find_peaks_in_bands(unc[v], bands)
        pc = an.find_peaks_in_bands(lqr[v], bands)
        print(f"  {v}: " + "  ".join(f"{a[0]:.2f}/{a[1]:.1f} -> {b[0]:.2f}/{b[1]:.1f}"
                                      for a, b in zip(pu, pc, strict=True)))
        for a, b in zip(pu, pc, strict=True):
            assert b[1] < 0.5 * a[1]  # every mode's peak is lower
        # the estimate is the exact FRF of the delayed loop (independent reference); the
        # 1 ms zero-order holds add h/2 to the loop delay and to the ground-to-floor path
        fr = lqr[v]
        m = (fr.f > 1.0) & (fr.f < 15.0)
        exact = (an.loop_frf(S, fr.f[m], d.gain_comp, delay=0.035 + 0.0005)[i]
                 * np.exp(-1j * np.pi * fr.f[m] * 0.001))
        assert np.median(np.abs(fr.h[m] - exact) / np.abs(exact)) < 0.05
    # the frequencies move right, as in Table 5-II: the exact loop's modes ...
    achieved = modal.discrete_modes(S, d.gain_comp, 0.001, 35).frequency_hz
    assert (achieved > S.modal.frequency_hz).all()
    # ... and the first-mode peak of the upper floors, where mode 1 dominates
    for v in ACCS[1:]:
        assert an.find_peaks_in_bands(lqr[v], bands[:1])[0][0] > \
            an.find_peaks_in_bands(unc[v], bands[:1])[0][0] + 0.05
