"""NonlinearFrame (Table 5-I with hysteretic stories, OpenSees in a child process).

References, each independent of the code under test:

* the shear fit: D = K - K_shear positive semi-definite, the issue's 6724 / 3981 / 6265 lb/in,
  and the natural fit (off-diagonals matched) indefinite at -3096 / -1394 lb/in;
* the tangent stiffness positive definite for the 7 yield patterns (eigenvalues by numpy);
* one bilinear story under a slow force ramp against the closed form d(F);
* below yield, Frame's exact ZOH histories (El Centro 25 %, uncontrolled and LQR);
* beyond yield, the energy balance from the outputs alone (input, kinetic, damping and
  restoring work), and the same run with 4x the substeps;
* two instances in one scenario against each run alone.

Every test here needs openseespy (the ``[opensees]`` extra); without it the module is skipped
with that reason, and the refusal itself is checked by blocking the import.
"""

from __future__ import annotations

import importlib.abc
import itertools
import sys
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest

import orchestrator
from fmu_kit.units import LB_PER_IN
from orchestrator.cosim import scenario as sc
from orchestrator.errors import MdofError
from structure_fmu import opensees_child as child
from structure_fmu.nonlinear_frame import (
    NONLINEAR,
    POST_YIELD_RATIO,
    NonlinearFrameCore,
    OpenSeesProcess,
    shear_fit,
    shear_stiffness,
    tangent_eigenvalues,
)
from structure_fmu.structure import Structure

from .util import missing_requirement

pytestmark = pytest.mark.skipif(bool(missing_requirement(NonlinearFrameCore)),
                                reason=missing_requirement(NonlinearFrameCore))

ST = Structure()
OUTPUTS = ("x", "v", "a", "drift", "drift_velocity")


def _compare(sc_name: str, stop: float, extra: list[str]) -> tuple[dict, dict]:
    a = orchestrator.run(sc_name, [f"experiment.stop={stop}", *extra])
    b = orchestrator.run(sc_name, [f"experiment.stop={stop}", "frame.fmu=NonlinearFrame", *extra])
    assert a.ok and b.ok
    return a, b


# ---- the spring construction -----------------------------------------------------------


def test_shear_fit_keeps_the_coupling_positive_semidefinite():
    k = shear_fit(ST.K)
    np.testing.assert_allclose(k / LB_PER_IN, [6724.2, 3981.0, 6264.7], atol=0.5)
    d = ST.K - shear_stiffness(k)
    lam = np.linalg.eigvalsh(d)
    assert lam.min() > 0  # PSD, by a margin (the fit is backed off by 1e-5 from the optimum)
    assert lam.min() < 1e-5 * np.abs(ST.K).max()  # near the boundary: the trace is maximal
    # 1e-4 more stiffness in every story breaks it
    assert np.linalg.eigvalsh(ST.K - shear_stiffness(k * (1 + 1e-4))).min() < 0
    # the natural fit (off-diagonals matched: k2 = -K12, k3 = -K23, k1 = K11 - k2) is indefinite
    k2, k3 = -ST.K[0, 1], -ST.K[1, 2]
    natural = ST.K - shear_stiffness(np.array([ST.K[0, 0] - k2, k2, k3]))
    np.testing.assert_allclose(np.linalg.eigvalsh(natural)[:2] / LB_PER_IN, [-3096.0, -1394.0],
                               atol=0.5)


def test_tangent_is_positive_definite_for_every_yield_pattern():
    k = shear_fit(ST.K)
    d = ST.K - shear_stiffness(k)
    b = np.full(3, POST_YIELD_RATIO)
    low = tangent_eigenvalues(k, d, b)
    assert set(low) == {p for p in itertools.product((0, 1), repeat=3) if any(p)}  # 7 patterns
    for pattern, lam in low.items():  # recomputed here from the definition
        r = np.where(np.array(pattern) == 1, b, 1.0)
        e = np.eye(3) - np.eye(3, k=-1)
        kt = d + e.T @ np.diag(r * k) @ e
        assert np.linalg.eigvalsh(kt).min() == pytest.approx(lam, rel=1e-9)
        assert lam > 0, pattern
    # all yielded is the softest: about 60 lb/in
    assert min(low.values()) == low[1, 1, 1] and low[1, 1, 1] / LB_PER_IN > 50


def test_core_refuses_an_indefinite_tangent():
    with pytest.raises(ValueError, match="not positive definite"):
        NonlinearFrameCore({"p_delta": True, **{f"story_height[{i}]": 0.01 for i in (1, 2, 3)}})


# ---- the story spring against a closed form ----------------------------------------------


def _ramp(model: str, k: float = 100.0, dy: float = 0.01, b: float = 0.2, zeta: float = 0.05,
          duration: float = 300.0, h: float = 0.03):
    """One story (mass 1 kg, no coupling) under F = 3 Fy t / duration, stepped as the core does."""
    c = 2 * zeta * np.sqrt(k)
    cfg = {"mass": [1.0], "k_story": [k], "coupling": [[0.0]], "damping": [[c]],
           "yield_drift": [dy], "ratio": [b], "hysteresis": model,
           "steel02": [18.0, 0.925, 0.15], "boucwen": [2.0, 0.5], "substeps": 1,
           "tolerance": 1e-10}
    proc = OpenSeesProcess(cfg)
    n = int(round(duration / h))
    force = 3 * k * dy * np.arange(1, n + 1) / n
    v = s = 0.0
    d = np.zeros(n)
    try:
        for i in range(n):
            y = child.unpack(proc.request(b"S" + child.pack([h, force[i], force[i] - c * v - s])))
            d[i], v, s = y[0], y[1], y[2]
    finally:
        proc.close()
    fy = k * dy
    exact = np.where(force <= fy, force / k, dy + (force - fy) / (b * k))
    return force / fy, d, exact


def test_bilinear_story_follows_the_closed_form_under_a_slow_ramp():
    r, d, exact = _ramp("bilinear")
    err = np.abs(d / exact - 1)
    # below yield d = F / k0 (after the start-up transient), above d = dy + (F - Fy) / (b k0),
    # within 0.1 %; what remains is the quasi-static lag of the damping force, 2 zeta / (w t)
    assert err[(r > 0.3) & (r < 0.97)].max() < 1e-3
    assert err[r > 1.5].max() < 1e-3
    assert d[-1] > 10 * 0.01  # far beyond yield: 11 yield drifts


@pytest.mark.parametrize("model", ["steel02", "boucwen"])
def test_smooth_models_reach_the_bilinear_asymptote(model):
    r, d, exact = _ramp(model, duration=120.0, h=0.03)
    assert abs(d[-1] / exact[-1] - 1) < 2e-3
    # the knee is rounded: above the bilinear one at yield (softer), never far below it
    at_yield = np.argmin(np.abs(r - 1.0))
    assert d[at_yield] > 1.05 * exact[at_yield]


# ---- below yield: Frame -----------------------------------------------------------------


@pytest.mark.parametrize("name", ["uncontrolled", "lqr-3modes-35ms"])
def test_below_yield_equals_frame(name):
    a, b = _compare(name, 5.0, [])  # uncontrolled: every peak of the record is in its first 5 s
    cols = [f"frame.{o}[{i}]" for o in OUTPUTS for i in (1, 2, 3)]
    if name != "uncontrolled":
        cols.append("tendon.F")
    for c in cols:
        peak = np.abs(a[c]).max()
        assert peak > 0
        assert np.abs(b[c] - a[c]).max() < 1e-3 * peak, c
    assert np.abs(b["frame.hysteretic_energy"]).max() == 0.0  # no plastic increment at all
    # the restoring force is K x below yield
    x = np.column_stack([b[f"frame.x[{i}]"] for i in (1, 2, 3)])
    r = np.column_stack([b[f"frame.R[{i}]"] for i in (1, 2, 3)])
    np.testing.assert_allclose(r, x @ ST.K.T, atol=1e-9 * np.abs(r).max())


# ---- beyond yield --------------------------------------------------------------------------


def _energy_balance(res) -> tuple[np.ndarray, np.ndarray]:
    """(imbalance, input energy) over time, from outputs only (relative coordinates): the input
    (F - M ag held over each step) on the displacement increments equals kinetic energy plus
    damping work plus restoring work (trapezoidal in the velocities / restoring forces)."""
    m = np.diag(ST.M)
    x = np.column_stack([res[f"frame.x[{i}]"] for i in (1, 2, 3)])
    v = np.column_stack([res[f"frame.v[{i}]"] for i in (1, 2, 3)])
    r = np.column_stack([res[f"frame.R[{i}]"] for i in (1, 2, 3)])
    f = np.zeros_like(x)
    if "tendon.F" in res.columns:
        f[:, 0] = res["tendon.F"]
    load = f - np.outer(res["ground.ag"], m)
    dx = np.diff(x, axis=0)
    vm = 0.5 * (v[1:] + v[:-1])
    e_in = np.concatenate([[0], np.cumsum(np.sum(load[:-1] * dx, axis=1))])
    e_damp = np.concatenate([[0], np.cumsum(np.sum((vm @ ST.C.T) * dx, axis=1))])
    e_r = np.concatenate([[0], np.cumsum(np.sum(0.5 * (r[1:] + r[:-1]) * dx, axis=1))])
    e_kin = 0.5 * np.sum(m * v * v, axis=1)
    return e_kin + e_damp + e_r - e_in, e_in


@pytest.fixture(scope="module")
def yielding():
    """El Centro 100 %, 5 s (the strong part), uncontrolled: default substeps and 4x."""
    sets = ["experiment.stop=5", "ground.scale=1.0", "frame.fmu=NonlinearFrame"]
    return (orchestrator.run("uncontrolled", sets),
            orchestrator.run("uncontrolled", [*sets, "frame.substeps=40"]))


def test_beyond_yield_energy_balances_from_outputs(yielding):
    res = yielding[0].frame()
    assert yielding[0].ok
    assert res["frame.hysteretic_energy"].iloc[-1] > 100.0  # it yielded (J)
    assert np.abs(res[[f"frame.drift[{i}]" for i in (1, 2, 3)]]).to_numpy().max() > 0.008
    imbalance, e_in = _energy_balance(res)
    assert np.abs(imbalance).max() < 0.01 * np.abs(e_in).max()
    # the FMU's own hysteretic energy against the restoring work from the outputs less the
    # recoverable elastic energy (x^T D x / 2 in the coupling, s^2 / 2 k in the springs)
    k = shear_fit(ST.K)
    d = ST.K - shear_stiffness(k)
    x = res[[f"frame.x[{i}]" for i in (1, 2, 3)]].to_numpy()
    r = res[[f"frame.R[{i}]" for i in (1, 2, 3)]].to_numpy()
    s = res[[f"frame.spring_force[{i}]" for i in (1, 2, 3)]].to_numpy()
    work = np.concatenate([[0], np.cumsum(np.sum(0.5 * (r[1:] + r[:-1]) * np.diff(x, axis=0),
                                                 axis=1))])
    elastic = 0.5 * np.einsum("ti,ij,tj->t", x, d, x) + np.sum(s * s / (2 * k), axis=1)
    e = res["frame.hysteretic_energy"].to_numpy()
    assert np.abs(work - elastic - e).max() < 1e-4 * e[-1]


def test_default_substeps_agree_with_four_times_finer(yielding):
    a, b = (y.frame() for y in yielding)
    for i in (1, 2, 3):
        c = f"frame.drift[{i}]"
        peak = np.abs(b[c]).max()
        assert np.abs(a[c] - b[c]).max() < 1e-2 * peak, c
        assert abs(a[c].iloc[-1] - b[c].iloc[-1]) < 1e-2 * peak, c
    e = "frame.hysteretic_energy"
    assert a[e].iloc[-1] == pytest.approx(b[e].iloc[-1], rel=1e-2)


def test_two_instances_in_one_scenario_equal_each_alone():
    ground = {"fmu": "GroundMotion", "parameters": {"record": "elcentro", "scale": 1.0}}
    second = {"fmu": "NonlinearFrame", "parameters": {"yield_drift[1]": 0.004,
                                                      "hysteresis": "steel02"}}
    first = {"fmu": "NonlinearFrame"}

    def scen(frames: dict) -> dict:
        return {"name": "two", "experiment": {"start": 0.0, "stop": 2.5, "step": 0.001},
                "components": {"ground": ground, **frames},
                "connections": [{"from": "ground.ag", "to": f"{n}.ag"} for n in frames]}

    both = orchestrator.run(scen({"f1": first, "f2": second}))
    one = orchestrator.run(scen({"f1": first}))
    two = orchestrator.run(scen({"f2": second}))
    assert both.ok and one.ok and two.ok
    for name, alone in (("f1", one), ("f2", two)):
        for i in (1, 2, 3):
            np.testing.assert_array_equal(both[f"{name}.x[{i}]"], alone[f"{name}.x[{i}]"])
    assert np.abs(both["f1.x[1]"] - both["f2.x[1]"]).max() > 1e-3  # they are different models


# ---- FMI claims, refusals --------------------------------------------------------------------


def test_model_descriptions_declare_no_fmu_state(fmu_dir):
    from orchestrator.export.fmi3 import build_all3

    d3 = fmu_dir / "fmi3"
    build_all3(d3, ["NonlinearFrame", "Frame"])
    for path, key in ((fmu_dir, "canGetAndSetFMUstate"), (d3, "canGetAndSetFMUState")):
        for model, expected in (("NonlinearFrame", "false"), ("Frame", "true")):
            with zipfile.ZipFile(path / f"{model}.fmu") as z:
                root = ET.fromstring(z.read("modelDescription.xml"))
            assert root.find("CoSimulation").get(key) == expected, (path, model)
            with zipfile.ZipFile(path / f"{model}.fmu") as z:
                needs = z.read("resources/mdof_python.txt").decode() \
                    if "resources/mdof_python.txt" in z.namelist() else ""
            if needs and model == "NonlinearFrame":
                assert "openseespy 3." in needs


def test_native_export_is_refused_in_one_line():
    from orchestrator.export.native import make_export

    with pytest.raises(MdofError) as exc:
        make_export(NonlinearFrameCore)
    msg = str(exc.value)
    assert "\n" not in msg and "NonlinearFrame" in msg and "nonlinear" in msg


def test_analyze_marks_the_linearization():
    from orchestrator.analysis.stability import load_analysis

    lin = load_analysis("lqr-3modes-35ms", margins=False, classical=False, rms=False)
    nl = load_analysis("lqr-3modes-35ms-nonlinear-100", margins=False, classical=False,
                       rms=False)
    assert nl["nonlinear"] == {"frame": NONLINEAR} and not lin["nonlinear"]
    assert "frame" in nl["small_signal"] and not nl["exact"]
    assert nl["stable"] and nl["spectral_radius"] == pytest.approx(lin["spectral_radius"],
                                                                   rel=1e-12)
    # the structural modes are named as on Frame (README: -3.230, -7.097, -4.888 1/s)
    assert [m["rate_per_s"] for m in nl["modes"]] == pytest.approx(
        [m["rate_per_s"] for m in lin["modes"]], rel=1e-9)
    assert len(nl["modes"]) == 3


class _Block(importlib.abc.MetaPathFinder):
    """An import system without openseespy."""

    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] == "openseespy":
            raise ModuleNotFoundError(f"No module named {name!r}")
        return None


def test_missing_openseespy_is_refused_in_one_line(monkeypatch):
    monkeypatch.setattr(sys, "meta_path", [_Block(), *sys.meta_path])
    with pytest.raises(ValueError) as exc:
        NonlinearFrameCore()
    assert "needs openseespy" in str(exc.value) and "\n" not in str(exc.value)
    with pytest.raises(MdofError) as exc:  # through the FMU in the master
        orchestrator.run("uncontrolled-nonlinear-100", ["experiment.stop=0.01"])
    assert "needs openseespy" in str(exc.value)


def test_nonlinear_scenarios_load():
    for name in ("uncontrolled-nonlinear-100", "lqr-3modes-35ms-nonlinear-100",
                 "ioc-closed-35ms-nonlinear-100"):
        s = sc.load(name)
        assert s.components["frame"].fmu == "NonlinearFrame"
        assert s.stop - 31.18 >= 10.0 - 1e-9  # a zero-input tail of 10 s after the record


def test_sweep_on_one_worker_with_a_nonlinear_reference_equals_runs_one_by_one(tmp_path):
    import pandas as pd

    from orchestrator.cosim import master
    from orchestrator.sweep import engine as sw

    f = tmp_path / "nl.toml"
    f.write_text("""
name = "nl"
scenario = "lqr-3modes-35ms-nonlinear-100"
set = ["experiment.stop=1.0"]
reference = { scenario = "uncontrolled-nonlinear-100", components = ["ground", "frame"] }
[axes]
"ground.scale" = [0.5, 1.0]
""")
    s = sw.load(f)
    res = sw.run(s, out=tmp_path / "out", workers=1, outputs=True, progress=False)
    t = res.table
    assert list(t["status"]) == ["ok", "ok"] and res.ran == 4  # 2 points, 2 references
    for p in s.points:
        seq = master.run(p.scenario, list(p.overrides))
        got = pd.read_parquet(res.out / "points" / f"{p.id}.parquet")
        diff = np.abs(got[seq.names].to_numpy() - seq.data).max(axis=0)
        assert np.array_equal(got[seq.names].to_numpy(), seq.data), \
            {n: (d, t["reused"].tolist()) for n, d in zip(seq.names, diff, strict=True) if d}
        ref = master.run("uncontrolled-nonlinear-100", ["experiment.stop=1.0",
                                                        *[o for o in p.overrides
                                                          if o.startswith("ground.")]])
        row = t.iloc[p.index]
        red = 100 * (1 - seq.peak("frame.x[1]") / ref.peak("frame.x[1]"))
        assert row["red_pct:frame.x[1]"] == pytest.approx(red, rel=1e-12)


def test_post_yield_tangent_stability_is_what_a_run_at_that_stiffness_shows():
    """mdof analyze's verdict on the LQR loop with the frame frozen at a post-yield tangent
    (story 1 yielded: a real pole grows at ~+7.7 1/s; story 2 yielded: stable) against a
    co-simulation of the same linear loop from rest under the 25 % record."""
    from orchestrator.study.beyond_yield import tangent_stability, tangent_stiffness

    rows = {(r["case"], r["yielded"]): r for r in tangent_stability()}
    assert len(rows) == 16 and rows["lqr", "000"]["stable"] and rows["ioc", "000"]["stable"]
    assert not rows["lqr", "100"]["stable"] and rows["lqr", "100"]["rate_per_s"] > 5
    assert rows["lqr", "010"]["stable"]
    peaks = {}
    for pattern in ("100", "010"):
        kt = tangent_stiffness(tuple(int(c) for c in pattern))
        res = orchestrator.run("lqr-3modes-35ms", ["experiment.stop=3.0", *[
            f"frame.K[{i + 1},{j + 1}]={float(kt[i, j])!r}" for i in range(3) for j in range(3)]])
        d = np.abs(res["frame.drift[1]"])
        peaks[pattern] = (res.ok, d[res.time <= 1.0].max(), d[-200:].max())
    ok, early, late = peaks["100"]
    assert not ok or late > 20 * early  # grows (exp(7.7 * 2) is far beyond the guard)
    ok, early, late = peaks["010"]
    assert ok and late < 10 * early


def test_nothing_of_opensees_reaches_the_output(tmp_path):
    """``mdof run`` in a subprocess: OpenSees' banner and its "Process 0 Terminating" (written
    to fd 2 at the child's exit) stay in the child's log; run.json records openseespy."""
    import json
    import subprocess

    out = subprocess.run([sys.executable, "-m", "orchestrator", "run", "uncontrolled-nonlinear-100",
                          "--set", "experiment.stop=0.05", "--out", str(tmp_path / "r"),
                          "--no-progress"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    text = out.stdout + out.stderr
    assert "OpenSees" not in text and "Terminating" not in text, text
    run = json.loads((tmp_path / "r" / "run.json").read_text())
    assert "openseespy 3." in json.dumps(run).replace('": "', " ")


def test_p_delta_softens_by_the_weights_over_the_heights():
    """P-Delta on: the linear part gains -P_i / h_i on story i's drift, P_i the weight of the
    floors above (written out here per story), and OpenSees carries it: under a held floor-3
    force the frame settles at (K + K_G)^-1 F (heavy stiffness-proportional damping here)."""
    h = 0.8  # m, every story (the report gives none)
    damping = {f"C[{i},{j}]": 0.02 * ST.K[i - 1, j - 1] for i in (1, 2, 3) for j in (1, 2, 3)}
    core = NonlinearFrameCore({"p_delta": True, **damping,
                               **{f"story_height[{i}]": h for i in (1, 2, 3)}})
    plain = NonlinearFrameCore()
    try:
        m = np.diag(ST.M)
        w = 9.80665 * np.array([m[0] + m[1] + m[2], m[1] + m[2], m[2]]) / h
        kg = np.array([[-w[0] - w[1], w[1], 0.0], [w[1], -w[1] - w[2], w[2]], [0.0, w[2], -w[2]]])
        np.testing.assert_allclose(core.d - plain.d, kg, rtol=1e-12)
        f = np.array([0.0, 0.0, 500.0])
        u = np.concatenate([[0.0], f])
        for k in range(3000):  # 3 s at 1 ms
            core.step(k * 1e-3, 1e-3, u)
        static = np.linalg.solve(ST.K + kg, f)
        np.testing.assert_allclose(core.x, static, rtol=5e-3)
        assert static[2] > 1.02 * np.linalg.solve(ST.K, f)[2]  # P-Delta is felt: > 2 % softer
    finally:
        core.close()
        plain.close()


def test_a_killed_child_is_named_as_such():
    """The OpenSees child killed under a step: the error says it was killed, by which signal
    and its pid (it asked whether openseespy was installed)."""
    import signal

    core = NonlinearFrameCore()
    try:
        core.opensees.proc.send_signal(signal.SIGKILL)
        with pytest.raises(RuntimeError) as exc:
            core.advance(0.0, 0.001, np.zeros(4))
    finally:
        core.close()
    msg = str(exc.value)
    assert "killed by signal SIGKILL" in msg and f"pid {core.opensees.proc.pid}" in msg, msg
    assert "installed" not in msg and "\n" not in msg
    core = NonlinearFrameCore()
    try:
        core.opensees.proc.send_signal(signal.SIGTERM)
        core.opensees.proc.wait()
        with pytest.raises(RuntimeError, match="was killed by signal SIGTERM"):
            core.advance(0.0, 0.001, np.zeros(4))
    finally:
        core.close()


def test_build_names_openseespy_found_or_missing(tmp_path, capsys, monkeypatch):
    """mdof build says NonlinearFrame runs with the openseespy found here (it said "needs
    openseespy" with the version installed beside it), and only a missing one as missing."""
    from orchestrator.cli.main import main

    assert main(["build", "NonlinearFrame", "--dest", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "NonlinearFrame runs with openseespy 3." in out and "needs" not in out, out
    monkeypatch.setattr(sys, "meta_path", [_Block(), *sys.meta_path])
    assert main(["build", "NonlinearFrame", "--dest", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "NonlinearFrame needs openseespy in the host's Python, not installed here" in out


def test_native_build_runs_a_nonlinear_frame_on_its_pythonfmu_fmu(tmp_path, caplog,
                                                                  monkeypatch):
    """A sweep on the native build (every point failed: NonlinearFrame has no native form)
    and mdof run --native run the frame on its pythonfmu FMU, the rest native, saying so
    once; the frame's outputs equal the all-pythonfmu runs to 1e-12 of each peak."""
    import logging

    import pandas as pd

    from orchestrator.cosim import master, resolve
    from orchestrator.sweep import engine as sw

    f = tmp_path / "nl.toml"
    f.write_text('name = "nl"\nscenario = "uncontrolled-nonlinear-100"\n'
                 'set = ["experiment.stop=0.2"]\n[axes]\n"ground.scale" = [0.5, 1.0]\n')
    s = sw.load(f)
    monkeypatch.setattr(resolve, "_NOT_NATIVE_SAID", set(), raising=False)  # said anew
    with caplog.at_level(logging.WARNING, logger="mdof"):
        res = sw.run(s, out=tmp_path / "out", workers=0, outputs=True, progress=False,
                     fmus="native")
    said = [r.message for r in caplog.records if "no native form" in r.message]
    assert len(said) == 1 and "frame (NonlinearFrame) runs on its pythonfmu FMU" in said[0]
    assert list(res.table["status"]) == ["ok", "ok"]
    for p in s.points:
        ref = master.run(p.scenario, list(p.overrides))
        got = pd.read_parquet(res.out / "points" / f"{p.id}.parquet")
        for name in ref.names:
            peak = np.abs(ref[name]).max()
            assert np.abs(got[name].to_numpy() - ref[name]).max() <= 1e-12 * peak, name
    from orchestrator.cli.main import main

    assert main(["run", "uncontrolled-nonlinear-100", "--native", "--set",
                 "experiment.stop=0.05", "--out", str(tmp_path / "run")]) == 0
