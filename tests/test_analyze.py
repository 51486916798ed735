"""``mdof analyze`` against co-simulation and against an independent hand-built loop.

* every shipped controlled scenario: the predicted verdict is the sign of the growth fitted to
  its free vibration (modal coordinates, an eigensystem realization of the record); growth
  rates (unstable) and modes 1-3 decay rates (stable) within 5 %;
* the white-noise runs: predicted rms of every floor's drift and acceleration against the
  simulated;
* the delay margins of the 35 ms LQR and IOC loops, both ends, by free vibration 5 ms inside
  and 5 ms outside;
* ``mdof design lqr --delay`` and ``mdof analyze`` give the same poles;
* a closed loop built here by hand (numpy/scipy and the cores' own steps, no composer code)
  has the composer's eigenvalues to 1e-9.
"""

from __future__ import annotations

import json
import math
import zipfile

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.signal as ssig
from scipy.optimize import linear_sum_assignment

from controller_fmu.ioc import IocOpenLoopCore
from controller_fmu.lqr import LqrControllerCore
from orchestrator.analysis.closed_loop import compose, make_parts
from orchestrator.analysis.design import design_report
from orchestrator.analysis.stability import (
    delay_scan,
    frame_poles,
    load_analysis,
    loop_modes,
    white_noise_rms,
)
from orchestrator.cli.main import main
from orchestrator.cosim import master
from orchestrator.cosim import scenario as sc
from structure_fmu.structure import Structure

ST = Structure()
PHI = ST.modal.shapes
#: an initial displacement with equal modal amplitudes (all three modes excited)
X0 = PHI @ np.array([1.0, 1.0, 1.0]) * 1e-3 / np.abs(PHI @ np.ones(3)).max()

#: the linear controlled loops (the *-nonlinear-100 ones yield: tests/test_nonlinear_frame.py)
CONTROLLED = [n for n in sc.list_scenarios()
              if not n.startswith("uncontrolled") and "nonlinear" not in n]
WHITE_NOISE = [n for n in sc.list_scenarios() if n.endswith("whitenoise")]


def _free(name: str, sets: list[str], stop: float) -> tuple[np.ndarray, np.ndarray]:
    """Free vibration of a scenario (ground motion off, initial displacement X0): (t, [q, q'])
    with q the modal coordinates Phi^T M x. ``stop`` is rounded to the scenario's time grid (a
    whole number of steps of every component)."""
    base = sc.load(name, sets)
    unit = base.step * math.lcm(*(c.step_multiple for c in base.components.values()))
    stop = unit * max(1, round(stop / unit))
    s = sc.load(name, [*sets, "ground.scale=0", f"experiment.stop={stop!r}",
                       *[f"frame.x0[{i + 1}]={float(X0[i])!r}" for i in range(3)]])
    s.bound, s.bounds = 1e300, {}
    df = master.run(s).frame()
    x = df[[f"frame.x[{i}]" for i in (1, 2, 3)]].to_numpy()
    v = df[[f"frame.v[{i}]" for i in (1, 2, 3)]].to_numpy()
    pm = PHI.T @ ST.M
    return df["time"].to_numpy(), np.hstack([x @ pm.T, v @ pm.T])


def _fit_poles(t: np.ndarray, y: np.ndarray, start: float, order: int = 14,
               every: int = 4) -> np.ndarray:
    """Continuous poles of the record (eigensystem realization: the block Hankel matrix's
    leading subspace and its shift invariance)."""
    keep = t >= start
    y = y[keep][::every]
    y = y / np.abs(y).max(axis=0)
    dt = every * (t[1] - t[0])
    r = 50
    cols = len(y) - r
    hk = np.vstack([y[i:i + cols].T for i in range(r)])
    u = np.linalg.svd(hk, full_matrices=False)[0][:, :order]
    m = y.shape[1]
    a = np.linalg.lstsq(u[:-m], u[m:], rcond=None)[0]
    return np.log(np.linalg.eigvals(a).astype(complex)) / dt


def _nearest(fit: np.ndarray, s: complex) -> complex:
    fit = fit[fit.imag > 0]
    return complex(fit[np.argmin(np.abs(fit - s) / abs(s))])


def _predicted(name: str, sets: list[str] | None = None):
    s = sc.load(name, sets or [])
    parts = make_parts(s)
    return s, parts, loop_modes(compose(s, parts), parts)


@pytest.mark.parametrize("name", CONTROLLED)
def test_prediction_matches_free_vibration(name):
    _, _, lm = _predicted(name)
    fastest = max(range(3), key=lambda i: lm.mode_s[i].real)
    rate = lm.mode_s[fastest].real
    stop = min(5.0, 14.0 / rate) if rate > 0 else 5.0
    t, y = _free(name, [], stop)
    fit = _fit_poles(t, y, 0.6)
    got = [_nearest(fit, sv) for sv in lm.mode_s]
    print(name, "predicted", [f"{sv.real:+.4f}" for sv in lm.mode_s], "fitted",
          [f"{g.real:+.4f}" for g in got])
    assert (max(g.real for g in got) < 0) == lm.stable
    if lm.stable:
        for sv, g in zip(lm.mode_s, got, strict=True):
            assert abs(g.real - sv.real) <= 0.05 * abs(sv.real)
    else:
        assert abs(got[fastest].real - rate) <= 0.05 * abs(rate)


@pytest.mark.parametrize("name", WHITE_NOISE)
def test_white_noise_rms(name):
    s = sc.load(name)
    parts = make_parts(s)
    pred = white_noise_rms(compose(s, parts), parts, (s.start, s.stop))
    df = master.run(s).frame()
    for i in (1, 2, 3):
        for var in (f"frame.drift[{i}]", f"frame.a[{i}]"):
            sim = float(np.sqrt(np.mean(df[var].to_numpy() ** 2)))
            rec, ens = pred["record_rms"][var], pred["rms"][var]
            scatter = pred["ensemble_scatter"][var]
            print(f"{name} {var}: simulated {sim:.6g}, predicted for this record {rec:.6g} "
                  f"({100 * (rec / sim - 1):+.2f} %), ensemble (Lyapunov) {ens:.6g} "
                  f"({100 * (ens / sim - 1):+.2f} %, scatter of a 60 s record "
                  f"{100 * scatter:.1f} %)")
            assert abs(rec / sim - 1) <= 0.05
            # the ensemble value: within three standard deviations of a record this long
            assert abs(ens / sim - 1) <= max(0.05, 3 * scatter)


@pytest.mark.parametrize("name", ["lqr-3modes-35ms", "ioc-closed-35ms"])
def test_delay_margins_both_ends(name):
    s, parts, _ = _predicted(name)
    label = "controller.u -> tendon.stroke_cmd"
    m = delay_scan(s, parts, label).margin()
    lo, hi = m["stable_from_s"], m["stable_to_s"]
    assert 0 < lo < 0.035 < hi < 0.15
    for end, inward in ((lo, +1), (hi, -1)):
        inside, outside = end + inward * 0.005, end - inward * 0.005
        rates = {}
        for d in (inside, outside):
            sets = [f"delay.tendon.stroke_cmd={d:.3f}"]
            lm = _predicted(name, sets)[2]
            rates[d] = lm
        crit = max(range(3), key=lambda i: rates[outside].mode_s[i].real)
        for d, lm in rates.items():
            pr = lm.mode_s[crit].real
            rate = max(lm.mode_s[i].real for i in range(3))
            stop = min(5.0, 12.0 / rate) if rate > 0 else 5.0
            t, y = _free(name, [f"delay.tendon.stroke_cmd={d:.3f}"], stop)
            got = _nearest(_fit_poles(t, y, 0.6), lm.mode_s[crit]).real
            print(f"{name} end {1e3 * end:.0f} ms, delay {1e3 * d:.0f} ms: mode {crit + 1} "
                  f"predicted {pr:+.4f}, fitted {got:+.4f} 1/s")
            assert (got < 0) == (d == inside)
            assert abs(got - pr) <= 0.10 * abs(pr)


def test_design_and_analyze_agree():
    d = design_report(3, 0.035)
    _, _, lm = _predicted("lqr-3modes-35ms")
    for (re, im), sv in zip(d["achieved_poles"], lm.mode_s, strict=True):
        assert abs(complex(re, im) - sv) <= 1e-9 * abs(sv)
    assert d["stable"] == lm.stable


# -- the independent reference ------------------------------------------------------------
def _zoh(a, b, h):
    n, m = a.shape[0], b.shape[1]
    e = sla.expm(np.block([[a, b], [np.zeros((m, n + m))]]) * h)
    return e[:n, :n], e[:n, n:]


def _frame(h):
    mi = np.linalg.inv(ST.M)
    a = np.block([[np.zeros((3, 3)), np.eye(3)], [-mi @ ST.K, -mi @ ST.C]])
    b = np.vstack([np.zeros((3, 1)), mi[:, :1]])  # the tendon's force on floor 1
    return _zoh(a, b, h)


E = np.eye(3) - np.eye(3, k=-1)  # drifts from floor displacements


def _probe(fn, n):
    return np.column_stack([fn(e) for e in np.eye(n)])


def _match(mu_a, mu_b, floor=0.05):
    a, b = mu_a[np.abs(mu_a) > floor], mu_b[np.abs(mu_b) > floor]
    assert len(a) == len(b)
    r, c = linear_sum_assignment(np.abs(a[:, None] - b[None, :]))
    return float(np.abs(a[r] - b[c]).max())


def test_reference_multirate_filter_hold_shift_register():
    """Frame ZOH, LQR sampled every 5 ms with a hold, 10 ms shift register, 5 Hz Butterworth,
    ActiveTendon stepping every 2 steps: P = 10 base steps."""
    h = 0.001
    data = {"name": "reference", "extends": "lqr-3modes-35ms",
            "components": {"controller": {"fmu": "LqrController",
                                          "parameters": {"sample_period": 0.005}},
                           "filter": {"fmu": "Butterworth",
                                      "parameters": {"order": 3, "cutoff": 5.0}},
                           "tendon": {"fmu": "ActiveTendon", "step_multiple": 2}},
            "connections": [{"from": "controller.u", "to": "filter.u[1]", "delay": 0.010},
                            {"from": "filter.y[1]", "to": "tendon.stroke_cmd", "delay": 0.0}]}
    s = sc.load(data)
    cl = compose(s, make_parts(s))
    assert cl.period == 10
    # by hand: state [z 6, filter 3, cells u(k-1)..u(k-10), held u, held F]
    ad, bd = _frame(h)
    fa, fb, fc, _ = ssig.zpk2ss(*ssig.butter(3, 2 * np.pi * 5.0, analog=True, output="zpk"))
    fad, fbd = _zoh(fa, fb, h)
    core = LqrControllerCore(dict(s.components["controller"].parameters))
    k = _probe(lambda e: core.outputs(e), 6)[0]  # the core's own law at a sample instant
    b = ST.tendon_gain
    n = 6 + 3 + 10 + 2
    iz, i_f, ic, ihu, ihf = 0, 6, 9, 19, 20
    mono = np.eye(n)
    for phi in range(10):
        row_s = np.zeros((6, n))
        row_s[:3, iz:iz + 3], row_s[3:, iz + 3:iz + 6] = E, E
        u = k @ row_s if phi % 5 == 0 else np.eye(n)[ihu]
        yf = np.zeros(n)
        yf[i_f:i_f + 3] = fc[0]
        f = b * yf if phi % 2 == 0 else np.eye(n)[ihf]
        a = np.zeros((n, n))
        a[iz:iz + 6, iz:iz + 6] = ad
        a[iz:iz + 6] += bd @ f[None, :]
        a[i_f:i_f + 3, i_f:i_f + 3] = fad
        a[i_f:i_f + 3, ic + 9] += fbd[:, 0]
        a[ic] = u
        for j in range(1, 10):
            a[ic + j, ic + j - 1] = 1.0
        a[ihu], a[ihf] = u, f
        mono = a @ mono
    err = _match(np.linalg.eigvals(mono), cl.eigenvalues())
    print("multi-rate reference: max eigenvalue difference", err)
    assert err <= 1e-9


def test_reference_ioc_open_loop_recursion():
    """ioc-open-35ms: the frame, the IOC open-loop recursion (eq. 2-11b; probed from the
    core's own law and recursion), the 35-cell shift register."""
    h = 0.001
    s = sc.load("ioc-open-35ms")
    cl = compose(s, make_parts(s))
    core = IocOpenLoopCore(dict(s.components["controller"].parameters))

    def step(v):  # v = [p (6), drift (3), drift velocity (3)], ag = 0
        core.p = v[:6].copy()
        inp = np.concatenate([v[6:], [0.0]])
        c, sent, _ = core.law(inp)
        return np.concatenate([[sent], core.recursion(inp, sent if core.sent_in_recursion
                                                      else c)])

    m = _probe(step, 12)
    ad, bd = _frame(h)
    b = ST.tendon_gain
    nd = 35
    n = 6 + 6 + nd
    a = np.zeros((n, n))
    row_s = np.zeros((6, n))
    row_s[:3, :3], row_s[3:, 3:6] = E, E
    ctrl_in = np.vstack([np.eye(n)[6:12], row_s])  # [p; drifts] as rows over the state
    sent = m[0] @ ctrl_in
    a[:6, :6] = ad
    a[:6, 12 + nd - 1] += b * bd[:, 0]
    a[6:12] = m[1:] @ ctrl_in
    a[12] = sent
    for j in range(1, nd):
        a[12 + j, 12 + j - 1] = 1.0
    err = _match(np.linalg.eigvals(a), cl.eigenvalues())
    print("IOC reference: max eigenvalue difference", err)
    assert err <= 1e-9


# -- the command line -----------------------------------------------------------------------
def test_cli_json_shape_and_exit_codes(capsys, tmp_path):
    assert main(["analyze", "lqr-3modes-35ms", "--json", "--out", str(tmp_path)]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["stable"] is True and r["spectral_radius"] < 1
    assert [m["mode"] for m in r["modes"]] == [1, 2, 3]
    assert set(r["modes"][0]) >= {"frequency_hz", "damping_pct", "rate_per_s"}
    dm = r["delay_margins"]["controller.u -> tendon.stroke_cmd"]
    assert dm["delay_s"] == 0.035 and dm["search_range_s"] == [0.0, 0.15]
    assert dm["stable_from_s"] == pytest.approx(0.010) and dm["stable_to_s"] == \
        pytest.approx(0.048)
    for f in ("analysis.json", "closed_loop.npz", "closed_loop.json", "stability_map.png"):
        assert (tmp_path / f).is_file()
    z = np.load(tmp_path / "closed_loop.npz")
    assert np.isclose(np.abs(np.linalg.eigvals(z["A"])).max(), r["spectral_radius"],
                      atol=1e-12)
    assert main(["analyze", "lqr-3modes-35ms-uncompensated", "--json", "--no-margins"]) == 1
    r = json.loads(capsys.readouterr().out)
    assert r["stable"] is False and r["least_decaying"]["origin"] == "mode 3"
    assert main(["analyze", "lqr-3modes-35ms", "--set", "controller.nope=1"]) == 2


def test_foreign_fmu_refused(tmp_path, capsys):
    src = sc.load("uncontrolled")
    built = master.resolve_fmu("Frame")
    foreign = tmp_path / "Frame.fmu"
    with zipfile.ZipFile(built) as zi, zipfile.ZipFile(foreign, "w") as zo:
        for item in zi.infolist():
            data = zi.read(item)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'guid="', b'guid="x')
            zo.writestr(item, data)
    data = {"name": "foreign", "extends": "uncontrolled",
            "components": {"frame": {"fmu": str(foreign)}}}
    with pytest.raises(sc.MdofError, match="frame .*foreign FMU"):
        load_analysis(sc.load(data))
    assert src.components["frame"].fmu == "Frame"


def test_small_signal_and_preflight(capsys, tmp_path):
    r = load_analysis("lqr-3modes-35ms", ["tendon.stroke_limit=0.01"], margins=False,
                      classical=False, rms=False)
    assert r["small_signal"] == ["tendon"] and r["exact"] is False
    _, parts, _ = _predicted("uncontrolled")
    assert len(frame_poles(parts)) == 3
    assert main(["run", "lqr-1mode-floor1-only", "--set", "experiment.stop=0.2",
                 "--out", str(tmp_path), "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert "predicted unstable" in err and "mode 3 grows" in err
    st = json.loads((tmp_path / "summary.json").read_text())["stability"]
    assert st["predicted"] == "unstable" and st["simulated"] == "finished"
