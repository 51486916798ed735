"""SSP 1.0 export: archive contents, and the exported scenario run by fmpy, libcosim and ecos.

The reference is our master running the very FMU files of the archive. fmpy's
``simulate_ssp`` and libcosim step Jacobi-wise; docs/ssp.md derives what that means for a
connection whose source output has no direct feedthrough (every connection of ``uncontrolled``):
the input over the step from t_k is the source's output at t_k, as in our master, and fmpy
labels the row holding the values at t_(k+1) with t_k. The tests show that this accounting is
exact (to 1e-6 of each signal's peak; in fact ~1e-12) and that the other candidate, a one-step
delay on the connection, is not. With feedthrough (``lqr-3modes-35ms``) libcosim and ecos are
our master with a Jacobi schedule (every output read before any input is set).
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import read_ssd, read_ssv

from orchestrator.cosim import scenario as sc
from orchestrator.cosim.master import run
from orchestrator.cosim.resolve import as_fmi3
from orchestrator.errors import MdofError
from orchestrator.interop.ssp import PARAMETER_SET, export_ssp, fmpy_parameter_set, plan_export
from structure_fmu.ground import GroundMotionCore
from structure_fmu.structure import Structure

pytestmark = pytest.mark.usefixtures("private_fmu_dir")

H = 0.001
TOL = 1e-6
FRAME_OUT = [f"frame.{b}[{i}]" for b in ("x", "v", "a", "drift", "drift_velocity")
             for i in (1, 2, 3)]


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    """max |a - b| relative to the peak of b."""
    return float(np.abs(a - b).max() / np.abs(b).max())


def _extract(ssp: Path, dest: Path) -> Path:
    with zipfile.ZipFile(ssp) as z:
        z.extractall(dest)
    return dest


def _master_on_archive(s: sc.Scenario, ex, unzipped: Path) -> dict[str, np.ndarray]:
    """Our master on the FMU files inside the archive (not whatever fmus/ holds now)."""
    sources = {c.name: c.source for c in ex.components}
    for comp in s.components.values():
        comp.fmu = str(unzipped / sources[comp.name])
    res = run(s)
    assert res.message is None
    df = res.frame()
    return {c: df[c].to_numpy() for c in df.columns}


def _libcosim(ssp: Path, variables: list[str], stop: float) -> dict[str, np.ndarray]:
    """libcosim's from_ssp_file: time series of ``variables`` (sample k is at t_k)."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(str(ssp))
    n = round(stop / H) + 10
    obs = CosimObserver.create_time_series(buffer_size=n)  # the default keeps the last 10000
    ex.add_observer(obs)
    refs = {}
    for name in variables:
        comp, var = name.split(".", 1)
        idx = ex.slave_index_from_instance_name(comp)
        vr = {v.name.decode(): v.reference for v in ex.slave_variables(idx)}[var]
        refs[name] = (idx, vr)
        assert obs.start_time_series(idx, vr, CosimVariableType.REAL)
    assert ex.simulate_until(round(stop * 1e9))
    out = {}
    for name, (idx, vr) in refs.items():
        times, steps, vals = obs.time_series_real_samples(idx, vr, 0, n)
        assert list(steps) == list(range(len(steps)))
        assert times == [k * round(H * 1e9) for k in range(len(steps))]  # integer ns: exact grid
        out[name] = np.array(vals)
    return out


def _ecos(ssp: Path, variables: list[str], stop: float) -> dict[str, np.ndarray]:
    """ecos (ecospy) on the archive, the exported parameter set applied by its name: sample k
    is the value after k steps (sample 0 after initialization); ``"time"`` is ecos's own
    clock (a float sum of h)."""
    try:
        from ecospy import EcosLib, EcosSimulation
    except (ImportError, OSError) as exc:  # OSError: its library needs libtbb12 (Debian)
        pytest.skip(f"ecospy cannot be imported ({exc}): pip install -e '.[test]', and "
                    "apt-get install libtbb12")
    EcosLib.set_log_level("warn")
    ids = [(v, v.replace(".", "::", 1)) for v in variables]  # ecos names comp::variable
    out: dict[str, list[float]] = {v: [] for v in ["time", *variables]}
    # ecos unzips an .ssp into a temporary folder it never removes; it takes a folder as well
    with tempfile.TemporaryDirectory() as unzipped, \
            EcosSimulation(ssp_path=str(_extract(ssp, Path(unzipped))), step_size=H) as sim:
        assert sim.init(parameter_set=PARAMETER_SET)
        for k in range(round(stop / H) + 1):
            if k:
                sim.step()
            out["time"].append(sim.get_time())
            for v, i in ids:
                out[v].append(sim.get_real(i))
        sim.terminate()
    return {v: np.array(a) for v, a in out.items()}


@pytest.fixture(scope="module")
def uncontrolled(tmp_path_factory, private_fmu_dir):
    """The exported ``uncontrolled`` (full record), unzipped, and our master's run of it."""
    d = tmp_path_factory.mktemp("ssp")
    ex = export_ssp("uncontrolled", d / "uncontrolled.ssp")
    unzipped = _extract(ex.path, d / "unzipped")
    ref = _master_on_archive(sc.load("uncontrolled"), ex, unzipped)
    return ex, unzipped, ref


def test_archive_holds_ssd_fmus_and_parameter_values(uncontrolled):
    ex, unzipped, _ = uncontrolled
    with zipfile.ZipFile(ex.path) as z:
        names = set(z.namelist())
    assert names == {"SystemStructure.ssd", "resources/GroundMotion.fmu", "resources/Frame.fmu",
                     "resources/ground.ssv"}
    ssd = read_ssd(str(ex.path))  # validates against the SSP 1.0 schema
    assert ssd.version == "1.0" and ssd.name == "uncontrolled"
    comps = {e.name: e for e in ssd.system.elements}
    assert comps["frame"].source == "resources/Frame.fmu"
    kinds = {c.name: c.kind for c in comps["frame"].connectors}
    assert kinds["ag"] == "input" and kinds["x[3]"] == "output" and "F[1]" not in kinds
    pset = read_ssv(str(ex.path), resource="resources/ground.ssv")  # validated too
    assert [(p.name, p.type, float(p.value)) for p in pset.parameters] == [("scale", "Real", 0.25)]
    assert {u.name for u in ssd.units} >= {"m", "m/s", "m/s2"}
    text = (unzipped / "SystemStructure.ssd").read_text()
    assert 'stopTime="31.18"' in text and 'baseStepSize="0.001"' in text
    assert ex.delays == [] and ex.feedthrough == [] and ex.warnings == []


def test_fmpy_simulate_ssp_matches_the_master_shifted_by_one_row(uncontrolled):
    ex, _, ref = uncontrolled
    stop = 31.18
    res = simulate_ssp(str(ex.path), stop_time=stop, step_size=H,
                       parameter_set=fmpy_parameter_set(ex.path))
    n = len(res)
    assert n >= round(stop / H)  # float-accumulated time: one row more or less is possible
    # fmpy's row labelled t_k holds the outputs after the step from t_k, i.e. at t_(k+1)
    assert np.abs(res["time"] - H * np.arange(n)).max() < 1e-9
    m = min(n, len(ref["time"]) - 1)
    errs = {v: _rel(res[v][:m], ref[v][1:m + 1]) for v in ["ground.ag", *FRAME_OUT]}
    assert max(errs.values()) < TOL, errs
    assert res["frame.ag"][0] == ref["ground.ag"][1]  # the input connector carries ag(t_1)
    # the other readings are wrong: no shift, or an extra one-step delay on the connection
    assert _rel(res["frame.x[1]"][:m], ref["frame.x[1]"][:m]) > 1e-3
    delayed = _master_on_archive(sc.load("uncontrolled", [f"delay.frame.ag={H}",
                                                          "experiment.stop=5"]),
                                 ex, uncontrolled[1])
    k = len(delayed["time"]) - 1
    assert _rel(res["frame.x[1]"][:k], delayed["frame.x[1]"][1:k + 1]) > 1e-3
    # the exactness needs ag(t_0) = 0: fmpy's connectors start at 0, not at the source's output
    assert GroundMotionCore({"scale": 0.25}).value(0.0) == 0.0


def test_libcosim_from_ssp_file_matches_the_master(uncontrolled):
    ex, _, ref = uncontrolled
    stop = 31.18
    got = _libcosim(ex.path, ["ground.ag", *FRAME_OUT], stop)
    m = len(got["frame.x[1]"])
    assert m >= round(stop / H)
    errs = {v: _rel(got[v], ref[v][:m]) for v in got}
    assert max(errs.values()) < TOL, errs
    assert _rel(got["frame.x[1]"][1:], ref["frame.x[1]"][:m - 1]) > 1e-3  # not shifted
    # the peaks are the master's (Table 5-III's uncontrolled row is checked in test_master)
    assert abs(np.abs(got["frame.x[3]"]).max() / np.abs(ref["frame.x[3]"]).max() - 1) < TOL


@pytest.fixture(scope="module")
def half(tmp_path_factory, private_fmu_dir):
    """``uncontrolled`` (5 s) exported with ``ground.scale = 0.5`` through the real export."""
    return export_ssp("uncontrolled", tmp_path_factory.mktemp("half") / "half.ssp",
                      ["ground.scale=0.5", "experiment.stop=5"]).path


@pytest.mark.parametrize("importer", ["fmpy", "libcosim", "ecos"])
def test_every_importer_applies_the_parameter_bindings(half, importer):
    stop = 5.0  # El Centro's peak is at 2.04 s
    with zipfile.ZipFile(half) as z:
        ssvs = [n for n in z.namelist() if n.endswith(".ssv")]
    assert ssvs and all(read_ssv(str(half), resource=n).name == PARAMETER_SET for n in ssvs)
    if importer == "fmpy":  # with the project's binding reader
        ag = simulate_ssp(str(half), stop_time=stop, step_size=H,
                          parameter_set=fmpy_parameter_set(half))["ground.ag"]
    else:
        ag = (_libcosim if importer == "libcosim" else _ecos)(half, ["ground.ag"], stop)["ground.ag"]
    # the scale-1 reference is the record itself
    core = GroundMotionCore({"scale": 1.0})
    peak1 = max(abs(core.value(k * H)) for k in range(round(stop / H) + 1))
    assert abs(np.abs(ag).max() / peak1 / 0.5 - 1) < 1e-9


#: the components of lqr-3modes-35ms whose outputs are static functions of their inputs (no
#: state): in a Jacobi host each one's output at t_k is computed from its inputs of the step
#: before, a one-step delay on each of its inputs
STATIC = ("sensors", "controller", "tendon")


@pytest.fixture(scope="module")
def lqr(tmp_path_factory, private_fmu_dir):
    """``lqr-3modes-35ms`` (5 s) exported and run by libcosim and fmpy, and by our master on
    the archive's FMUs: as it is, and with the one-step lags of a Jacobi host as delays."""
    d = tmp_path_factory.mktemp("lqr")
    overrides = ["experiment.stop=5"]
    ex = export_ssp("lqr-3modes-35ms", d / "lqr.ssp", overrides)
    unzipped = _extract(ex.path, d / "unzipped")
    s = sc.load("lqr-3modes-35ms", overrides)
    lags = [f"delay.{c.dst}.{c.dst_var}={c.delay + H:.6g}" for c in s.connections
            if c.dst in STATIC]
    assert "delay.tendon.stroke_cmd=0.036" in lags and len(lags) == 17
    gauss_seidel = _master_on_archive(s, ex, unzipped)
    lagged = _master_on_archive(sc.load("lqr-3modes-35ms", overrides + lags), ex, unzipped)
    outs = [c for c in lagged if c != "time"]
    fm = simulate_ssp(str(ex.path), stop_time=5.0, step_size=H,
                      parameter_set=fmpy_parameter_set(ex.path))
    return ex, gauss_seidel, lagged, _libcosim(ex.path, outs, 5.0), {v: fm[v] for v in outs}


def _diffs(a: dict, b: dict, names, shift: int = 0) -> dict[str, float]:
    """Per output: max |a[k] - b[k + shift]| relative to the peak of b."""
    out = {}
    for v in names:
        n = min(len(a[v]), len(b[v]) - shift)
        out[v] = _rel(a[v][:n], b[v][shift:shift + n])
    return out


A1, S1 = "frame.a[1]", "sensors.acceleration[1]"


def test_lqr_in_libcosim_and_fmpy_is_mdof_run_with_the_jacobi_lags(lqr):
    ex, gs, lagged, lc, fm = lqr
    outs = [c for c in lagged if c != "time"]
    feed = {f"{c.name}.{u.variable.name}" for c in ex.components for u in c.md.outputs
            if u.dependencies}
    assert {v for v in outs if v.split(".")[0] in STATIC} <= feed and A1 in feed
    # libcosim (integer-nanosecond time): mdof run with the lags, every output but Frame's
    # a[1] (state and force F[1]): a Jacobi host reports it with the force of the step before,
    # and Sensors passes that on one step later: da[k] = (F[k] - F[k-1]) / m1
    assert max(_diffs(lc, lagged, [v for v in outs if v not in (A1, S1)]).values()) < 1e-12
    n = len(lc[A1])
    da = np.r_[0.0, np.diff(lagged["tendon.F"])] / Structure().M[0, 0]
    assert _rel(lc[A1], lagged[A1][:n] - da[:n]) < 1e-12
    assert _rel(lc[S1][1:], lc[A1][:-1]) < 1e-12 and lc[S1][0] == 0.0
    # fmpy: libcosim, with its row k holding the values at t_(k+1) (as for uncontrolled)
    assert max(_diffs(fm, lc, outs, shift=1).values()) < 1e-10
    # what remains against mdof run is the coupling: Gauss-Seidel along the feedthrough
    # chain frame.x -> sensors -> controller -> (35 ms) -> tendon -> frame.F counts the loop
    # delay exactly, where Jacobi adds one step per static component (38 ms); 2-10 % in 5 s
    coupling = _diffs(lagged, gs, outs)
    assert coupling["ground.ag"] == 0.0
    assert 0.03 < coupling["frame.x[1]"] < 0.06 and 0.02 < min(
        v for k, v in coupling.items() if k != "ground.ag") and max(coupling.values()) < 0.1
    assert max(_diffs(lc, gs, outs).values()) < 0.1


def test_lqr_in_ecos_is_mdof_run_with_the_jacobi_lags(lqr):
    ex, gs, lagged, lc, _ = lqr
    outs = [c for c in lagged if c != "time"]
    ec = _ecos(ex.path, outs, 5.0)
    # ecos's clock is a float sum of h, and GroundMotion reads its record there
    ag = np.array([GroundMotionCore({"scale": 0.25}).value(t) for t in ec["time"]])
    assert np.array_equal(ec["ground.ag"], ag)
    assert ec["time"][-1] != 5.0 and abs(ec["time"][-1] - 5.0) < 1e-13
    # after a step ecos transfers the outputs, sets the inputs and reads every output again: a
    # feedthrough output is reported with the inputs of the coming step. The Frame's outputs
    # (a[1] included) equal mdof run with the lags, the static components' one sample later,
    # and its sensors.acceleration[1] is the a[1] a Jacobi host reads (libcosim's)
    static = [v for v in outs if v.split(".")[0] in STATIC]
    assert max(_diffs(ec, lagged, [v for v in outs if v not in static]).values()) < 1e-10
    assert max(_diffs(ec, lagged, [v for v in static if v != S1], shift=1).values()) < 1e-10
    n = len(lc[A1])
    assert _rel(ec[S1][:n], lc[A1]) < 1e-10
    assert max(_diffs(ec, lagged, static).values()) > 1e-3  # not without the shift
    assert 0.03 < _diffs(ec, gs, ["frame.x[1]"])["frame.x[1]"] < 0.06  # the coupling


def test_a_delayed_connection_is_realised_by_a_delay_fmu(tmp_path):
    overrides = ["delay.frame.ag=0.035", "experiment.stop=3"]
    ex = export_ssp("uncontrolled", tmp_path / "d.ssp", overrides)
    assert ex.delays == ["delay_frame_ag"]
    assert ("ground", "ag", "delay_frame_ag", "u") in ex.connections
    assert ("delay_frame_ag", "y", "frame", "ag") in ex.connections
    pset = read_ssv(str(ex.path), resource="resources/delay_frame_ag.ssv")
    assert {p.name: float(p.value) for p in pset.parameters} == {"delay": 0.035, "y0": 0.0}
    unzipped = _extract(ex.path, tmp_path / "u")
    ref = _master_on_archive(sc.load("uncontrolled", overrides), ex, unzipped)  # master's own delay
    # our master running the SSP's structure (the Delay FMU, no connection delay): bit for bit
    s = sc.load({"name": "delay-fmu", "extends": "uncontrolled",
                 "experiment": {"stop": 3.0},
                 "components": {"delay_frame_ag": {"fmu": "Delay",
                                                   "parameters": {"delay": 0.035}}},
                 "connections": [{"from": "ground.ag", "to": "delay_frame_ag.u"},
                                 {"from": "delay_frame_ag.y", "to": "frame.ag"}]})
    via_fmu = run(s).frame()
    for v in FRAME_OUT:
        assert np.array_equal(via_fmu[v].to_numpy(), ref[v]), v
    # fmpy and libcosim: exact to 1e-6 with the accounting of the undelayed case
    res = simulate_ssp(str(ex.path), stop_time=3.0, step_size=H,
                       parameter_set=fmpy_parameter_set(ex.path))
    m = min(len(res), len(ref["time"]) - 1)
    assert max(_rel(res[v][:m], ref[v][1:m + 1]) for v in FRAME_OUT) < TOL
    got = _libcosim(ex.path, FRAME_OUT, 3.0)
    assert max(_rel(got[v], ref[v][:len(got[v])]) for v in FRAME_OUT) < TOL
    # and the delay is really there: 35 ms later than the undelayed response
    first = np.flatnonzero(np.abs(ref["frame.x[1]"]) > 0)[0]
    assert first == 35 + 2  # ag(t_1) first moves the frame at t_2; 35 steps later here


def test_controlled_scenarios_flag_their_feedthrough_connections():
    comps, conns, delays, feedthrough, warnings = plan_export(sc.load("lqr-3modes-35ms"))
    assert delays  # the 35 ms command delay became a Delay component
    assert any(f.startswith("tendon.F") for f in feedthrough)  # F = 4 kc cos(alpha) stroke
    assert any("Jacobi" in w for w in warnings)
    assert not any(f.startswith("frame.x") for f in feedthrough)


def test_fmi3_fmus_are_refused_with_a_clear_message(tmp_path):
    with pytest.raises(MdofError, match="FMI 3.0.*FMI 2.0"):
        export_ssp(as_fmi3(sc.load("uncontrolled")), tmp_path / "x.ssp")


def test_cli_export_ssp(tmp_path):
    out = tmp_path / "cli.ssp"
    p = subprocess.run([sys.executable, "-m", "orchestrator", "export-ssp", "uncontrolled",
                        "-o", str(out), "--set", "ground.scale=0.5"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert "2 components (ground, frame), 1 connections" in p.stdout
    assert "parameters of ground bound as the parameter set 'initialValues'" in p.stdout
    assert read_ssv(str(out), resource="resources/ground.ssv").parameters[0].value == "0.5"
    bad = subprocess.run([sys.executable, "-m", "orchestrator", "export-ssp", "no-such",
                          "-o", str(tmp_path / "y.ssp")], capture_output=True, text=True,
                         timeout=120)
    assert bad.returncode == 2 and "unknown scenario" in bad.stderr
    assert "Traceback" not in bad.stderr


def test_delay_core_on_any_step_grid():
    from structure_fmu.delay import DelayCore

    core = DelayCore({"delay": 0.003, "y0": -1.0})
    y = core.simulate(np.arange(6.0)[:, None], H)[:, 0]
    assert list(y) == [-1.0, -1.0, -1.0, 0.0, 1.0, 2.0, 3.0]  # y(t_k) = u(t_(k-3))
    # a changed step: y(t) is the input held at t - delay (u = 10 held from 6 ms to 8 ms)
    core.step(core.t, 2 * H, np.array([10.0]))  # t = 8 ms: u held at 5 ms = 5
    assert core.outputs(np.zeros(1))[0] == 5.0
    core.step(core.t, H / 2, np.array([20.0]))  # 8.5 ms: held at 5.5 ms = 5
    assert core.outputs(np.zeros(1))[0] == 5.0
    core.step(core.t, H, np.array([30.0]))  # 9.5 ms: held at 6.5 ms = 10
    assert core.outputs(np.zeros(1))[0] == 10.0
    core.step(core.t, 2 * H, np.array([0.0]))  # 11.5 ms: held over [8.5, 9.5) ms = 30
    assert core.outputs(np.zeros(1))[0] == 30.0
    # a delay that is not a multiple of the step: the input held at t - delay
    odd = DelayCore({"delay": 0.0025, "y0": 0.0})
    y = odd.simulate(np.arange(1.0, 7.0)[:, None], H)[:, 0]
    assert list(y) == [0.0, 0.0, 0.0, 1.0, 2.0, 3.0, 4.0]  # t_k - 2.5 ms falls in step k-3
    with pytest.raises(ValueError, match="not a positive multiple"):
        DelayCore({"delay": 0.0025}).describe(H)
