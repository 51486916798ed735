"""``mdof robust``: model errors of the plant against a hand-built closed loop (numpy and scipy
only: frame ZOH, the controller's gains probed from its core, the delay line, the filter), the
probability and its exact interval against a known answer, the specs' refusals, the files."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.signal as ssig
from scipy.optimize import brentq
from scipy.stats import binomtest

from controller_fmu.lqr import LqrControllerCore
from orchestrator.analysis import robust_run
from orchestrator.analysis import uncertainty as U
from orchestrator.analysis.closed_loop import make_parts
from orchestrator.cli.main import main
from orchestrator.cosim import scenario as sc
from structure_fmu.structure import Structure

ST = Structure()
E = np.eye(3) - np.eye(3, k=-1)  # drifts from floor displacements


# -- the independent reference ------------------------------------------------------------
def _zoh(a, b, h):
    n, m = a.shape[0], b.shape[1]
    e = sla.expm(np.block([[a, b], [np.zeros((m, n + m))]]) * h)
    return e[:n, :n], e[:n, n:]


def _hand_rho(name: str, k_matrix: np.ndarray, delay_steps: int | None = None) -> float:
    """Spectral radius of scenario ``name``'s loop built by hand with the frame's stiffness
    ``k_matrix`` (M and C of Table 5-I kept) and the controller's gains of the NOMINAL design:
    frame ZOH, u(k) = g [E x; E v], a shift register of ``delay_steps`` cells, the 5 Hz
    Butterworth (order 3) when the scenario has one, tendon force b * command on floor 1."""
    s = sc.load(name)
    h = s.step
    n_d = delay_steps if delay_steps is not None else round(
        next(c.delay for c in s.connections if c.src == "controller") / h)
    mi = np.linalg.inv(ST.M)
    a = np.block([[np.zeros((3, 3)), np.eye(3)], [-mi @ k_matrix, -mi @ ST.C]])
    ad, bd = _zoh(a, np.vstack([np.zeros((3, 1)), mi[:, :1]]), h)
    core = LqrControllerCore(dict(s.components["controller"].parameters))
    g = np.column_stack([core.outputs(e) for e in np.eye(6)])[0]
    filt = "filter" in s.components
    if filt:
        fa, fb, fc, _ = ssig.zpk2ss(*ssig.butter(3, 2 * np.pi * 5.0, analog=True, output="zpk"))
        fad, fbd = _zoh(fa, fb, h)
    nf = 3 if filt else 0
    n = 6 + nf + n_d
    iz, i_f, ic = 0, 6, 6 + nf
    big = np.zeros((n, n))
    sense = np.zeros((6, n))
    sense[:3, :3], sense[3:, 3:6] = E, E
    u = g @ sense  # the command at step k from the state
    cmd = np.eye(n)[ic + n_d - 1] if n_d else u  # what reaches the filter / the tendon
    if filt:
        big[i_f:i_f + 3, i_f:i_f + 3] = fad
        big[i_f:i_f + 3] += fbd @ cmd[None, :]
        force = np.zeros(n)
        force[i_f:i_f + 3] = fc[0]
    else:
        force = cmd
    big[iz:iz + 6, iz:iz + 6] = ad
    big[iz:iz + 6] += bd @ (ST.tendon_gain * force)[None, :]
    if n_d:
        big[ic] = u
        for j in range(1, n_d):
            big[ic + j, ic + j - 1] = 1.0
    return float(np.abs(np.linalg.eigvals(big)).max())


def _crit_scale(name: str) -> float:
    return brentq(lambda f: _hand_rho(name, f * ST.K) - 1.0, 0.85, 1.0, xtol=1e-10)


def _cfg(name, vary, **kw):
    kw.setdefault("margins", 0)
    kw.setdefault("starts", 0)
    kw.setdefault("workers", 0)
    return robust_run.Config(name, vary, **kw)


# -- against the hand-built loop ------------------------------------------------------------
def test_sample_by_sample_verdicts_match_hand_built_loop():
    """frame.K=normal:0.08 on the compensated 3-mode loop: a mix of verdicts, each sample's
    spectral radius equal to the hand-built loop's with the sampled K and the nominal gains."""
    out = robust_run.run(_cfg("lqr-3modes-35ms", ["frame.K=normal:0.08"], samples=24, seed=3))
    x, rows = out["x"], out["rows"]
    ev = out["evaluator"]
    verdicts = []
    for i in range(len(x)):
        params, _ = ev.unc.values(x[i])
        k = np.array([[params["frame"][f"K[{a},{b}]"] for b in (1, 2, 3)] for a in (1, 2, 3)])
        assert np.allclose(k, k.T) and np.linalg.eigvalsh(k).min() > 0
        rho = _hand_rho("lqr-3modes-35ms", k)
        assert rows[i, 1] == pytest.approx(rho, abs=1e-9)
        assert bool(rows[i, 0]) == (rho < 1 - 1e-9)
        verdicts.append(rho < 1)
    assert 0 < sum(verdicts) < len(verdicts)  # both verdicts occur: the test can fail
    assert _hand_rho("lqr-3modes-35ms", ST.K) == pytest.approx(out["result"]["nominal"]
                                                               ["spectral_radius"], abs=1e-9)


def test_critical_common_scale_of_the_uncompensated_filter_loop():
    """The mode-1 loop with the 5 Hz filter and no compensation: its crossing along a common
    scale on K (hand-built: brentq) is the stabilizing radius mdof robust finds, within 0.5 %.
    The loop is unstable at nominal and stable below the crossing near 0.9166."""
    name = "lqr-1mode-filter-uncompensated"
    crit = _crit_scale(name)
    assert 0.91 < crit < 0.92 and _hand_rho(name, ST.K) > 1
    out = robust_run.run(_cfg(name, ["frame.K=scale:uniform:0.8:1.2"], samples=8, starts=1,
                              maxiter=10))
    r = out["result"]
    assert r["nominal"]["stable"] is False
    rad = r["worst_case"]["stabilizing_radius"]
    assert 1 - rad["relative"] == pytest.approx(crit, rel=5e-3)
    assert 1 - rad["relative"] == pytest.approx(crit, rel=1e-5)  # bisection to 1e-6


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_probability_interval_is_scipys_and_covers_the_true_p(seed):
    """Uniform common scale on [0.85, 1.0]: the true P(unstable) is the share of the range
    above the hand-built crossing."""
    name = "lqr-1mode-filter-uncompensated"
    crit = _crit_scale(name)
    p_true = (1.0 - crit) / 0.15
    out = robust_run.run(_cfg(name, ["frame.K=scale:uniform:0.85:1.0"], samples=40, seed=seed))
    e = out["result"]["summary"][0]
    k, n = e["p_unstable"]["k"], e["p_unstable"]["n"]
    assert n == 40
    # sample by sample: unstable exactly where the sampled scale is above the crossing
    assert k == int((out["x"][:, 0] > crit).sum())
    ci = binomtest(k, n).proportion_ci(method="exact")
    assert e["p_unstable"]["ci95"] == [ci.low, ci.high]
    assert ci.low <= p_true <= ci.high


def test_known_destabilizing_delay_on_the_grid():
    """lqr-3modes-35ms (compensated for 35 ms): the hand-built loop is stable for a 35 ms
    transport delay and unstable for 60 ms; a delay varied on the 1 ms grid over 30-60 ms is
    unstable exactly where the hand-built loop is."""
    name = "lqr-3modes-35ms"
    assert _hand_rho(name, ST.K, 35) < 1 < _hand_rho(name, ST.K, 60)
    out = robust_run.run(_cfg(name, ["delay.tendon.stroke_cmd=grid:0.030:0.060"], samples=20,
                              seed=5))
    x, rows = out["x"][:, 0], out["rows"]
    steps = np.round(x / 0.001).astype(int)
    assert np.allclose(x, steps * 0.001)
    for d, st in zip(steps, rows[:, 0], strict=True):
        assert bool(st) == (_hand_rho(name, ST.K, int(d)) < 1 - 1e-9)
    assert 0 < rows[:, 0].sum() < len(rows)


# -- specs: refusals, symmetry, redraws, designs --------------------------------------------
@pytest.mark.parametrize("spec, words", [
    ("frame.Q=normal:0.1", "has no parameter 'Q'"),
    ("nope.K=normal:0.1", "unknown component 'nope'"),
    ("ground.scale=uniform:0.1:0.2", "the excitation, not a model error"),
    ("sensors.noise_drift=uniform:0:1e-4", "sensor noise or a seed"),
    ("sensors.seed=uniform:0:3", "sensor noise or a seed"),
    ("frame.x0[1]=uniform:0:0.01", "initial condition"),
    ("experiment.step=uniform:0.001:0.002", "not a model parameter"),
    ("structure.K=normal:0.1", "re-design the controllers"),
    ("frame.K[1,1]=uniform:2e6:1e6", "bounds in the wrong order"),
    ("frame.K=scale:uniform:1.1:0.9", "bounds in the wrong order"),
    ("delay.tendon.stroke_cmd=grid:0.0305:0.040", "off the step grid"),
    ("delay.tendon.stroke_cmd=uniform:0.030:0.040", "on the step grid only"),
    ("frame.modal_damping[2]=uniform:0.002:0.02", "damping = 'modal'"),
    ("frame.K=normal:-0.05", "must be > 0"),
    ("frame.K", "expected TARGET=DIST"),
])
def test_bad_specs_one_line_exit_2(capsys, spec, words):
    assert main(["robust", "lqr-3modes-35ms", "--vary", spec, "--workers", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("mdof: error: --vary") and words in err[0], err


@pytest.mark.parametrize("args, words", [
    (["--samples", "0"], "--samples"), (["--design", "halton"], "--design"),
    (["--levels", "0.5,x"], "--levels"), (["--levels", "0,1"], "--levels"),
    (["--exceed", "frame.drift[1]=0.005"], "--exceed needs --simulate"),
    (["--simulate", "1", "--exceed", "frame.drift[7]=0.005"], "not an output"),
    (["--simulate", "1", "--exceed", "frame.drift[1]=-1"], "a threshold > 0"),
    (["--out", __file__], "not a folder"),
    (["--design", "sobol", "--samples", "100"], "power of 2 samples"),
    (["--samples", "1000000", "--levels", "0.5,1"], "at most 1000000"),
    (["--samples", "10000000"], "at most 1000000"),
])
def test_bad_options_exit_2(capsys, args, words):
    assert main(["robust", "lqr-3modes-35ms", "--vary", "frame.K=normal:0.05", "--workers",
                 "0", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err


@pytest.mark.parametrize("spec", ["frame.K=normal:1e308", "frame.K=scale:normal:1e308"])
def test_a_spread_that_overflows_is_no_plant(capsys, spec):
    """(was: an internal error, LinAlgError from eigvalsh on inf entries, and numpy's overflow
    warnings on stderr) draws that overflow to inf are not physical, so the spread is refused
    in one line."""
    assert main(["robust", "lqr-3modes-35ms", "--vary", spec, "--workers", "0", "--samples",
                 "4", "--starts", "0", "--margins", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()  # the nominal verdict, then the error
    assert len(err) == 2 and err[0].startswith("robust: lqr-3modes-35ms is stable"), err
    assert err[1] == ("mdof: error: robust: at level 1 fewer than 1 in 100 draws is a physical "
                      "plant (positive definite, no sign change): the spread is too large"), err


def _unc(name: str, specs: list[str], sets: list[str] | None = None):
    s = sc.load(name, sets or [])
    parts = make_parts(s)
    return U.uncertainty(specs, s, parts)


def test_normal_k_symmetric_positive_definite_redraws_counted():
    unc = _unc("lqr-3modes-35ms", ["frame.K=normal:0.3"])
    assert unc.labels == ["frame.K[1,1]", "frame.K[1,2]", "frame.K[1,3]", "frame.K[2,2]",
                          "frame.K[2,3]", "frame.K[3,3]"]
    rng = np.random.default_rng(0)
    u = U.unit_draws(400, 6, "random", rng)
    raw = unc.quantile(u, 1.0)
    d = U.draw(unc, u, 1.0, rng)
    n_bad = int((~unc.valid(raw)).sum())
    assert n_bad > 0 and d.redrawn >= n_bad  # redraws can themselves be redrawn
    for x in d.x:
        p = unc.values(x)[0]["frame"]
        k = np.array([[p[f"K[{a},{b}]"] for b in (1, 2, 3)] for a in (1, 2, 3)])
        assert np.array_equal(k, k.T) and np.linalg.eigvalsh(k).min() > 0
        assert np.all(np.sign(k) == np.sign(ST.K))
    # the factors' spread: relative sd 0.3 on each entry (the redraws trim the tails a little)
    rel = d.x / unc.nominal - 1
    assert 0.2 < rel.std() < 0.32


def test_scale_and_level_and_designs():
    unc = _unc("lqr-3modes-35ms", ["frame.K=scale:uniform:0.9:1.1",
                                   "delay.tendon.stroke_cmd=grid:0.030:0.040"])
    assert unc.nominal.tolist() == [1.0, 0.035]
    rng = np.random.default_rng(1)
    for design in U.DESIGNS:
        u = U.unit_draws(64, 2, design, rng)
        x = unc.quantile(u, 0.5)  # half the spread: [0.95, 1.05], delays 33..37 ms
        assert x[:, 0].min() >= 0.95 and x[:, 0].max() <= 1.05
        assert set(np.round(x[:, 1] * 1000).astype(int)) <= set(range(33, 38))
        if design == "lhs":  # one point in each of the 64 strata of every coordinate
            for j in range(2):
                assert sorted(np.floor(u[:, j] * 64).astype(int)) == list(range(64))
    p = unc.values(np.array([1.1, 0.031]))
    assert p[0]["frame"]["K[1,2]"] == pytest.approx(1.1 * ST.K[0, 1])
    assert p[1] == {"controller.u -> tendon.stroke_cmd": 0.031}


def test_modal_damping_with_modal_frame():
    unc = _unc("lqr-3modes-35ms", ["frame.modal_damping[2]=uniform:0.002:0.02"],
               ["frame.damping=modal"])
    assert unc.labels == ["frame.modal_damping[2]"]
    lo, hi = unc.box()
    assert lo.tolist() == [0.002] and hi.tolist() == [0.02]


# -- the command: flags, files, exit codes -----------------------------------------------------
def test_cli_controller_flag_files_and_exit_code(capsys, tmp_path):
    """A controller's own parameter varies (flagged); the loop is stable for a compensation
    of 30-40 ms at the 35 ms delay (exit 0); --out writes strict JSON, parquet, figure."""
    code = main(["robust", "lqr-3modes-35ms", "--vary", "controller.delay=uniform:0.030:0.040",
                 "--samples", "6", "--levels", "0.5,1", "--margins", "1", "--starts", "1",
                 "--maxiter", "3", "--workers", "0", "--json", "--out", str(tmp_path)])
    r = json.loads(capsys.readouterr().out)
    assert code == 0 and r["unstable_samples"] == 0
    assert r["controller_variations"] == ["controller.delay=uniform:0.030:0.040"]
    assert r["specs"][0]["controller_variation"] is True
    assert r["components"]["frame"]["varied"] is False
    assert r["components"]["controller"]["varied"] is True
    assert [e["level"] for e in r["summary"]] == [0.5, 1.0]
    assert r["worst_case"]["stability_radius"]["relative"] is not None or \
        r["worst_case"]["stability_radius"]["note"]
    doc = json.loads((tmp_path / "robust.json").read_text(),
                     parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))
    assert len(doc["samples"]) == 12
    import pandas as pd

    df = pd.read_parquet(tmp_path / "samples.parquet")
    assert len(df) == 12 and "spectral_radius" in df and "controller.delay" in df
    assert (tmp_path / "p_unstable.png").stat().st_size > 1000
    assert "delay_margins" in doc["worst_samples"][0]


def test_cli_exit_1_when_some_sample_is_unstable(capsys):
    assert main(["robust", "lqr-3modes-35ms", "--vary",
                 "delay.tendon.stroke_cmd=grid:0.040:0.060", "--samples", "10", "--margins",
                 "0", "--starts", "0", "--workers", "0"]) == 1
    out = capsys.readouterr().out
    assert "P(unstable)" in out and math.isfinite(float(out.split("\n")[4].split()[1]))


def test_predicted_against_simulated_free_vibration(tmp_path):
    """lqr-3modes-35ms-uncompensated with the delay varied over 0-40 ms on the grid: every
    sample's predicted verdict agrees with the growth or decay of a free-vibration run (the
    master on the FMUs), and the simulated envelope rate is the predicted slowest rate.
    benchmarks/bench_robust.py runs the issue's 50 samples."""
    from orchestrator.analysis import robust_sim

    sets = ["ground.scale=0", "frame.x0[1]=0.001", "experiment.stop=3"]
    out = robust_run.run(_cfg("lqr-3modes-35ms-uncompensated",
                              ["delay.tendon.stroke_cmd=grid:0.000:0.040"], sets=sets,
                              samples=6, seed=0))
    sim = robust_sim.simulate(out, 6, {"frame.drift[1]": 0.002}, 0, str(tmp_path),
                              lambda _m: None)
    runs = sim["samples"]
    assert len(runs) == 6 and {r["predicted_stable"] for r in runs} == {True, False}
    for r in runs:
        assert abs(r["predicted_rate_per_s"]) > 0.5
        assert r["predicted_stable"] != r["simulated_grows"]
        assert r["simulated_rate_per_s"] == pytest.approx(r["predicted_rate_per_s"], rel=0.1)
        assert r["diverged"] == (not r["predicted_stable"])  # the 5 cm guard trips
    assert sim["disagreements"] == []
    ex = sim["exceed"]["frame.drift[1]"]
    assert ex["k"] == sum(1 for r in runs if r["diverged"] or r["peaks"]["frame.drift[1]"] > 0.002)


def test_dask_workers_give_the_in_process_rows():
    """The same samples on one Dask worker (chunks of 250) and in this process."""
    vary = ["frame.K=normal:0.05"]
    here = robust_run.run(_cfg("lqr-3modes-35ms", vary, samples=260, seed=7))
    dask = robust_run.run(_cfg("lqr-3modes-35ms", vary, samples=260, seed=7, workers=1))
    assert np.array_equal(here["x"], dask["x"])
    assert np.allclose(here["rows"], dask["rows"], rtol=0, atol=1e-12, equal_nan=True)


def test_sobol_design_indices():
    """--design sobol: Sobol indices of the spectral radius with a known answer: the tendon's
    force limit does not enter the small-signal loop (exactly 0, first order and total), the
    common scale on K carries all the variance (about 1)."""
    out = robust_run.run(_cfg("lqr-3modes-35ms", ["frame.K=scale:uniform:0.9:1.1",
                                                  "tendon.force_limit=uniform:1000:2000"],
                              samples=64, design="sobol"))
    sob = out["result"]["sobol"]
    assert sob["n"] == 32 and sob["evaluations"] == 128
    idx = {e["parameter"]: e for e in sob["indices"]}
    inert = idx["tendon.force_limit"]
    assert inert["first_order"] == 0.0 and inert["total"] == 0.0
    assert idx["frame.K (common scale)"]["total"] == pytest.approx(1.0, abs=0.2)
    rk = {e["parameter"]: e for e in out["result"]["summary"][0]["ranking"]}
    assert abs(rk["frame.K (common scale)"]["spearman"]) > 0.9
    assert abs(rk["tendon.force_limit"]["spearman"]) < 0.5


def test_report_section_small(tmp_path, monkeypatch):
    """The report's section on a reduced budget: every loop has its row, the figure is
    written, both claims are checked (their verdict depends on the numbers)."""
    from orchestrator.study import robust_section as rs

    monkeypatch.setattr(rs, "SAMPLES", 4)
    monkeypatch.setattr(rs, "MAXITER", 1)
    monkeypatch.setattr(rs, "SIGMAS", (0.1, 0.2))
    md = rs.robust_section(tmp_path)
    assert (tmp_path / "robust.png").stat().st_size > 1000
    for name in rs.STABLE + rs.UNSTABLE:
        assert f"| `{name}` |" in md
    assert md.count("UNSTABLE, P(stable)") == 2
    assert "**Claim 1**" in md and "**Claim 2**" in md
    # the uncompensated mode-1 loop's crossing along a common scale: 0.917 x
    assert "(0.917 x)" in md


def test_each_spec_alone():
    """Two specs: each alone (the other nominal) on the same samples; the delay alone is
    unstable exactly where the hand-built loop is with that delay, the +-5 % scale alone
    never (its crossing is beyond +-50 %)."""
    name = "lqr-3modes-35ms"
    out = robust_run.run(_cfg(name, ["frame.K=scale:uniform:0.95:1.05",
                                     "delay.tendon.stroke_cmd=grid:0.040:0.055"], samples=12,
                              seed=2))
    per = {e["spec"].split("=")[0]: e for e in out["result"]["per_spec"]}
    assert per["frame.K"]["p_unstable"]["k"] == 0
    steps = np.round(out["x"][:, 1] / 0.001).astype(int)
    hand = sum(1 for d in steps if _hand_rho(name, ST.K, int(d)) >= 1 - 1e-9)
    assert per["delay.tendon.stroke_cmd"]["p_unstable"]["k"] == hand > 0


def test_sobol_with_unphysical_rows_keeps_a_power_of_2():
    """K = normal:0.05 makes some Saltelli rows no plant (K not positive definite): the rows
    kept are cut to a power of 2, which scipy's sobol_indices takes (it raised ValueError on
    any other count)."""
    out = robust_run.run(_cfg("lqr-3modes-35ms", ["frame.K=normal:0.05"], samples=64,
                              design="sobol"))
    sob = out["result"]["sobol"]
    used = sob["used"]
    assert sob["n"] == 32 and 8 <= used < 32 and used & (used - 1) == 0
    assert len(sob["indices"]) == 6


def test_sobol_sample_count_is_a_power_of_2():
    """The unit draws of --design sobol are a balanced Sobol' sequence: the count is refused
    unless a power of 2 (what scipy.stats.qmc.Sobol.random_base2 gives), in one line."""
    from orchestrator.errors import MdofError

    with pytest.raises(MdofError, match="use 64 or 128"):
        robust_run.run(_cfg("lqr-3modes-35ms", ["frame.K=normal:0.05"], samples=100,
                            design="sobol"))


FREE = ["--set", "ground.scale=0", "--set", "frame.x0[1]=0.001", "--set", "experiment.stop=3"]


def test_exceed_counts_every_run_diverged_ones_exceeding(tmp_path, capsys):
    """P(peak |frame.x[1]| > 1.1 mm) of free vibrations from 1 mm, the delay over 0-40 ms
    uncompensated: the decaying runs stay below, the growing ones diverge (the guard). Over
    all runs, a diverged one counted as exceeding; frame.x[1] is not among the summarized
    peaks (it was computed over the diverged runs only, or refused after every phase)."""
    import pandas as pd

    code = main(["robust", "lqr-3modes-35ms-uncompensated", "--vary",
                 "delay.tendon.stroke_cmd=grid:0.000:0.040", *FREE, "--samples", "6",
                 "--simulate", "6", "--workers", "0", "--margins", "0", "--starts", "0",
                 "--exceed", "frame.x[1]=0.0011", "--out", str(tmp_path)])
    assert code == 1  # unstable samples
    sim = json.loads((tmp_path / "robust.json").read_text())["simulate"]
    assert sim["runs"] == 6 and sim["failed"] == 0
    k = 0
    for f in sorted((tmp_path / "simulate" / "points").glob("*.parquet")):
        peak = pd.read_parquet(f)["frame.x[1]"].abs().max()
        k += bool(peak > 0.0011)
    diverged = sum(r["diverged"] for r in sim["samples"])
    assert 0 < diverged < 6
    ex = sim["exceed"]["frame.x[1]"]
    assert ex["n"] == 6 and ex["k"] == max(k, diverged) and ex["diverged"] == diverged
    assert ex["ci95"] == pytest.approx(list(binomtest(ex["k"], 6).proportion_ci(
        method="exact")))


def test_unknown_exceed_variable_is_refused_before_any_work(tmp_path, capsys):
    """An output the scenario does not record: refused in one line before a sample."""
    f = tmp_path / "s.toml"
    f.write_text('extends = "lqr-3modes-35ms"\n[record]\nvariables = ["frame.drift[1]"]\n')
    assert main(["robust", str(f), "--vary", "frame.K=normal:0.05", "--simulate", "2",
                 "--exceed", "frame.x[1]=0.001", "--out", str(tmp_path / "rb")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not recorded" in err[0], err
    assert not (tmp_path / "rb" / "robust.json").exists()


def test_simulated_runs_that_all_fail_are_reported_failed(tmp_path, capsys, fmu_dir):
    """A Frame FMU without its binaries is described (its GUID is ours) but no run of it
    starts: every simulated run is reported failed with its error, none compared with the
    prediction (it said "0 disagree"), exit 1 though no sample is unstable."""
    import zipfile

    broken = tmp_path / "Frame.fmu"
    with zipfile.ZipFile(fmu_dir / "Frame.fmu") as src, zipfile.ZipFile(broken, "w") as dst:
        for i in src.infolist():
            if not i.filename.startswith("binaries/"):
                dst.writestr(i, src.read(i))
    code = main(["robust", "lqr-3modes-35ms", "--vary", "delay.tendon.stroke_cmd=grid:0.030:0.040",
                 *FREE, "--set", f"frame.fmu={broken}", "--samples", "4", "--simulate", "3",
                 "--workers", "0", "--margins", "0", "--starts", "0", "--out",
                 str(tmp_path / "rb")])
    out = capsys.readouterr().out
    r = json.loads((tmp_path / "rb" / "robust.json").read_text())
    assert r["unstable_samples"] == 0 and code == 1
    sim = r["simulate"]
    assert sim["failed"] == 3 and sim["ok"] == 0 and sim["disagreements"] == []
    assert all("no binary" in s["error"] for s in sim["samples"])
    assert "3 failed; none to compare with the prediction" in out and "disagree" not in out
