"""``mdof robust`` as a library call: sample the model errors, evaluate, summarize, search.

:func:`run` draws the samples of every level (the same unit-cube draws at every level: common
random numbers, so that the curve of P(unstable) against the level is smooth), evaluates them
(:class:`orchestrator.analysis.robust.Evaluator`, in this process or in chunks on a Dask
LocalCluster of the sweep engine), then computes the summary, the delay margins of the worst
samples, the worst case in the specs' box and the stability radius along it. ``--simulate``
runs some samples as co-simulations on the sweep engine (:mod:`orchestrator.analysis.robust_sim`).
Semantics: ``docs/robust.md``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from orchestrator.analysis import uncertainty as unc_mod
from orchestrator.analysis.closed_loop import CONTROLLERS, make_parts
from orchestrator.analysis.robust import (
    COLUMNS,
    Evaluator,
    local_worst,
    mode_distribution,
    probability,
    ranking,
    sobol_ranking,
    stability_radius,
)
from orchestrator.cosim import interrupt
from orchestrator.cosim import scenario as sc
from orchestrator.errors import MdofError

#: below this many evaluations the samples run in this process (a LocalCluster costs seconds)
IN_PROCESS_BELOW = 2000
#: samples per Dask task
CHUNK = 250
#: the error of a sample a signal kept from being evaluated
NOT_EVALUATED = "not evaluated: interrupted"
#: samples x levels at most: about 2.5 GB of memory, 0.8 GB of robust.json and 3 CPU hours
#: (measured: 2.5 kB, 0.8 kB and 10 ms a sample); more is refused before anything is drawn
MAX_SAMPLES = 1_000_000


@dataclass
class Config:
    """What ``mdof robust`` was asked (see ``docs/robust.md``)."""

    scenario: str
    vary: list[str]
    sets: list[str] = field(default_factory=list)
    samples: int = 200
    seed: int = 0
    design: str = "random"
    levels: list[float] = field(default_factory=lambda: [1.0])
    margins: int = 10
    starts: int = 4
    maxiter: int = 20
    workers: int | None = None

    def check(self) -> None:
        """Refuse option values that make no run (one line each)."""
        if self.samples < 1:
            raise MdofError(f"--samples {self.samples}: expected at least 1")
        if self.design not in unc_mod.DESIGNS:
            raise MdofError(f"--design {self.design!r}: expected one of "
                            f"{', '.join(unc_mod.DESIGNS)}")
        if not self.levels or any(not math.isfinite(v) or v <= 0 for v in self.levels):
            raise MdofError(f"--levels {self.levels}: every level must be a finite number > 0")
        if self.margins < 0 or self.starts < 0 or self.maxiter < 1:
            raise MdofError("--margins and --starts must be >= 0, --maxiter >= 1")
        if self.workers is not None and self.workers < 0:
            raise MdofError(f"--workers {self.workers}: expected 0 (this process) or more")
        if self.seed < 0:
            raise MdofError(f"--seed {self.seed}: expected an integer >= 0")
        total = self.samples * len(self.levels)
        if total > MAX_SAMPLES:
            raise MdofError(f"--samples {self.samples} x {len(self.levels)} level(s) = {total} "
                            f"samples: at most {MAX_SAMPLES} (docs/robust.md: memory, "
                            "robust.json and CPU time grow with it)")
        if self.design == "sobol" and self.samples & (self.samples - 1):
            lo = 1 << (self.samples.bit_length() - 1)
            raise MdofError(f"--samples {self.samples} with --design sobol: a Sobol' sequence "
                            "is balanced only for a power of 2 samples (scipy.stats.qmc.Sobol "
                            f"warns, its sobol_indices refuses others): use {lo} or {2 * lo}")


def scenario_ref(name: str) -> str:
    """A scenario as the workers load it: a TOML path made absolute, a shipped name as is."""
    p = Path(name)
    return str(p.resolve()) if p.suffix == ".toml" and p.is_file() else name


# -- evaluation, in this process or on Dask ---------------------------------------------------
_CACHE: dict[tuple, Evaluator] = {}


def evaluator(scenario: str, sets: tuple[str, ...], vary: tuple[str, ...]) -> Evaluator:
    """The evaluator of a run, built once per process (the nominal design, made once)."""
    key = (scenario, sets, vary)
    if key not in _CACHE:
        s = sc.load(scenario, list(sets))
        parts = make_parts(s)
        _CACHE.clear()
        _CACHE[key] = Evaluator(s, parts, unc_mod.uncertainty(list(vary), s, parts))
    return _CACHE[key]


def _chunk(key: tuple, x: np.ndarray) -> tuple[np.ndarray, list[str | None], float]:
    """A Dask task: the rows of samples ``x`` (:meth:`Evaluator.evaluate_many`) and the CPU
    time they took (s)."""
    c0 = time.process_time()
    rows, errors = evaluator(*key).evaluate_many(x)
    return rows, errors, time.process_time() - c0


def evaluate_all(key: tuple, x: np.ndarray, workers: int | None,
                 note: Callable[[str], None]) -> tuple[np.ndarray, list[str | None], float]:
    """Rows of every sample, in chunks of :data:`CHUNK`; on ``workers`` Dask worker processes
    (0: here). A one-line progress bar on stderr when it is a terminal. Also returns the CPU
    time of the evaluations (s, summed over the workers: a figure the machine's load does not
    inflate). A signal (SIGINT, SIGTERM) stops it after the chunk under way: the samples not
    evaluated keep NaN rows and the error :data:`NOT_EVALUATED`."""
    import sys

    from tqdm import tqdm

    n = len(x)
    rows = np.full((n, len(COLUMNS)), np.nan)
    errors: list[str | None] = [NOT_EVALUATED] * n
    starts = list(range(0, n, CHUNK))
    cpu = 0.0
    with tqdm(total=n, desc="robust", unit="sample", disable=None, file=sys.stderr,
              leave=False) as bar:
        if workers == 0 or (workers is None and n < IN_PROCESS_BELOW):
            for i in starts:
                if interrupt.requested():
                    break
                r, e, c = _chunk(key, x[i:i + CHUNK])
                rows[i:i + len(r)], errors[i:i + len(r)] = r, e
                cpu += c
                bar.update(len(r))
                interrupt.test_hook("robust")  # tests signal here, a chunk evaluated
            return rows, errors, cpu
        from dask.distributed import as_completed

        from orchestrator.sweep.engine import _client

        t0 = time.perf_counter()
        with _client(workers, None) as client:
            note(f"robust: {n} samples on {len(client.scheduler_info()['workers'])} Dask "
                 f"workers (cluster up in {time.perf_counter() - t0:.1f} s)")
            futs = {client.submit(_chunk, key, x[i:i + CHUNK], pure=False): i for i in starts}
            for fut in as_completed(futs):
                if interrupt.requested():
                    client.cancel(list(futs))
                    break
                i = futs[fut]
                r, e, c = fut.result()
                rows[i:i + len(r)], errors[i:i + len(r)] = r, e
                cpu += c
                bar.update(len(r))
    return rows, errors, cpu


# -- the run ----------------------------------------------------------------------------------
def _components(ev: Evaluator) -> dict[str, Any]:
    """Every component once: its model, whether a spec varies it and its nominal parameters."""
    out = {}
    for name, p in ev.parts.items():
        out[name] = {"model": p.model, "varied": name in ev.varied,
                     "controller": p.model in CONTROLLERS,
                     "parameters": {k: v for k, v in p.params.items()
                                    if isinstance(v, int | float | str | bool)}}
    return out


def _specs(unc: unc_mod.Uncertainty) -> list[dict[str, Any]]:
    out = []
    for sp in unc.specs:
        lo, hi = sp.box()
        out.append({"spec": sp.text, "target": sp.target, "kind": sp.kind,
                    "controller_variation": sp.controller,
                    "coordinates": [d.label for d in sp.dims],
                    "nominal": [d.nominal for d in sp.dims],
                    "box": [[float(a), float(b)] for a, b in zip(lo, hi, strict=True)]})
    return out


def _row_dict(row: np.ndarray) -> dict[str, Any]:
    d: dict[str, Any] = {c: (None if not np.isfinite(v) else float(v))
                         for c, v in zip(COLUMNS, row, strict=True)}
    d["stable"] = None if d["stable"] is None else bool(d["stable"])
    return d


def _point(ev: Evaluator, x: np.ndarray) -> dict[str, Any]:
    """A parameter set as plain data: its coordinates, relative changes, verdict and modes."""
    rel = ev.unc.relative(x)
    try:
        row = ev.evaluate(x)
    except (ValueError, MdofError) as exc:
        return {"x": dict(zip(ev.unc.labels, map(float, x), strict=True)), "error": str(exc)}
    return {"x": dict(zip(ev.unc.labels, map(float, x), strict=True)),
            "relative": dict(zip(ev.unc.labels, [None if not np.isfinite(r) else float(r)
                                                 for r in rel], strict=True)),
            **_row_dict(row)}


def worst_case(ev: Evaluator, x_samples: np.ndarray, rho: np.ndarray, starts: int,
               maxiter: int, nominal_stable: bool) -> dict[str, Any]:
    """Multistart bounded search in the box: from the nominal and the ``starts - 1`` samples
    with the largest spectral radius (smallest, for a loop unstable at nominal), clipped into
    the box; then the radius along the optimum's direction."""
    lo, hi = ev.unc.box()
    t0 = time.perf_counter()
    pool = [ev.unc.nominal]
    if starts > 1 and len(rho):
        order = np.argsort(-rho if nominal_stable else rho)
        pool += [np.clip(x_samples[i], lo, hi) for i in order[:starts - 1]
                 if np.isfinite(rho[i])]
    runs = [local_worst(ev, x, maxiter, best_case=not nominal_stable) for x in pool[:max(starts, 1)]]
    pick = (max if nominal_stable else min)(runs, key=lambda r: r["spectral_radius"])
    out: dict[str, Any] = {
        "objective": "maximize the spectral radius" if nominal_stable
        else "minimize the spectral radius (the loop is unstable at nominal)",
        "box": {lab: [float(a), float(b)] for lab, a, b in zip(ev.unc.labels, lo, hi,
                                                               strict=True)},
        "starts": len(runs), "evaluations": int(sum(r["evaluations"] for r in runs)),
        "spectral_radius_per_start": [r["spectral_radius"] for r in runs],
        "point": _point(ev, pick["x"])}
    rad = stability_radius(ev, pick["x"], stabilize=not nominal_stable)
    key = "stability_radius" if nominal_stable else "stabilizing_radius"
    d = pick["x"] - ev.unc.nominal
    unit = ev.unc.relative(pick["x"])
    out["direction"] = dict(zip(ev.unc.labels, [None if not np.isfinite(u) else float(u)
                                                for u in unit], strict=True))
    out[key] = {"relative": rad["relative"], "t": rad["t"],
                "x": None if rad["x"] is None else dict(zip(ev.unc.labels, map(float, rad["x"]),
                                                            strict=True)),
                **{k: rad[k] for k in ("t_invalid", "scanned_to_t", "note") if k in rad}}
    out["moved"] = bool(np.any(d))
    out["wall_time_s"] = time.perf_counter() - t0
    return out


def run(cfg: Config, note: Callable[[str], None] = lambda _m: None) -> dict[str, Any]:
    """Sample, evaluate and summarize (``mdof robust`` without --simulate and the files).

    Returns
    -------
    dict
        ``result`` (plain data of ``robust.json``), and ``x``, ``rows``, ``errors``,
        ``levels`` (arrays of every sample, for ``samples.parquet``) and the ``evaluator``.
    """
    cfg.check()
    t0 = time.perf_counter()
    key = (scenario_ref(cfg.scenario), tuple(cfg.sets), tuple(cfg.vary))
    ev = evaluator(*key)
    unc = ev.unc
    nominal = _row_dict(ev.evaluate(unc.nominal))
    nominal_stable = bool(nominal["stable"])
    note(f"robust: {ev.s.name} is {'stable' if nominal_stable else 'UNSTABLE'} at nominal "
         f"(spectral radius {nominal['spectral_radius']:.6f}); {len(unc.dims)} coordinates "
         f"from {len(unc.specs)} spec(s); varied components: {', '.join(ev.varied) or 'none'}")
    rng = np.random.default_rng(cfg.seed)
    u = unc_mod.unit_draws(cfg.samples, len(unc.dims), cfg.design, rng)
    draws = [unc_mod.draw(unc, u, lev, rng) for lev in cfg.levels]
    x_all = np.vstack([d.x for d in draws])
    t1 = time.perf_counter()
    rows, errors, cpu = evaluate_all(key, x_all, cfg.workers, note)
    t_eval = time.perf_counter() - t1
    n_done = sum(e != NOT_EVALUATED for e in errors)
    each = max(n_done, 1)
    note(f"robust: {n_done} samples evaluated in {t_eval:.1f} s "
         f"({1e3 * t_eval / each:.2f} ms each; CPU {1e3 * cpu / each:.2f} ms each)")
    lev_col = np.repeat(np.arange(len(cfg.levels)), cfg.samples)
    skipped = np.array([e == NOT_EVALUATED for e in errors], dtype=bool)
    levels_out = []
    for i, (lev, d) in enumerate(zip(cfg.levels, draws, strict=True)):
        r = rows[lev_col == i]
        ok = np.isfinite(r[:, 1])
        k = int((r[ok, 0] == 0).sum())
        n = int(ok.sum())
        gone = int(skipped[lev_col == i].sum())
        entry: dict[str, Any] = {"level": lev, "samples": cfg.samples, "evaluated": n,
                                 "refused": cfg.samples - n - gone, "redrawn": d.redrawn}
        if gone:
            entry["not_evaluated"] = gone
        if n:
            entry["p_unstable"] = probability(k, n)
            entry["p_stable"] = probability(n - k, n)
            entry["spectral_radius"] = {q: float(np.percentile(r[ok, 1], p)) for q, p in
                                        (("min", 0), ("p50", 50), ("p95", 95), ("max", 100))}
            entry["modes"] = mode_distribution(r[ok])
            entry["ranking"] = ranking(d.x[ok], r[ok, 1], unc.labels)
        levels_out.append(entry)
        pu = entry.get("p_unstable", {})
        note(f"robust: level {lev:g}: {k} of {n} unstable, P = {pu.get('p', float('nan')):.4f} "
             f"[{pu.get('ci95', [math.nan, math.nan])[0]:.4f}, "
             f"{pu.get('ci95', [math.nan, math.nan])[1]:.4f}]; {d.redrawn} redrawn")
    result: dict[str, Any] = {
        "scenario": ev.s.name, "sets": cfg.sets, "design": cfg.design, "seed": cfg.seed,
        "samples_per_level": cfg.samples, "levels": cfg.levels,
        "specs": _specs(unc), "controller_variations": [sp.text for sp in unc.specs
                                                        if sp.controller],
        "components": _components(ev), "nominal": nominal, "summary": levels_out}
    done = ["the samples' evaluation"]  # the last phase completed

    def stop() -> bool:
        """A signal came: record after which phase the run stopped; the rest is skipped."""
        signum = interrupt.requested()
        if signum and "interrupted" not in result:
            result["interrupted"] = {"signal": interrupt.signal_name(signum), "after": done[-1],
                                     "not_evaluated": int(skipped.sum())}
        return bool(signum)

    if len(unc.specs) > 1 and not stop():
        per = _per_spec(key, ev, draws[-1], cfg, note)
        if not stop():  # a signal during it: its numbers are partial, left out
            result["per_spec"] = per
            done.append("each spec alone")
    if cfg.design == "sobol" and not stop():
        sob = _sobol(key, ev, cfg, note)
        if not stop():
            result["sobol"] = sob
            done.append("the Sobol indices")
    # delay margins of the worst samples (largest spectral radius, every level)
    order = [int(i) for i in np.argsort(-np.nan_to_num(rows[:, 1], nan=-1.0))
             if np.isfinite(rows[i, 1])][:cfg.margins]
    t2 = time.perf_counter()
    worst_samples = []
    for i in order:
        if stop():
            break
        entry = {"level": cfg.levels[lev_col[i]], "sample": int(i % cfg.samples),
                 **_point(ev, x_all[i])}
        try:
            entry["delay_margins"] = ev.margins(x_all[i])
        except (ValueError, MdofError) as exc:
            entry["delay_margins"] = {"error": str(exc)}
        worst_samples.append(entry)
    if worst_samples:
        note(f"robust: delay margins of the {len(worst_samples)} worst samples in "
             f"{time.perf_counter() - t2:.1f} s")
    result["worst_samples"] = worst_samples
    if worst_samples:
        done.append(f"the delay margins of {len(worst_samples)} worst samples")
    if cfg.starts and not stop():
        top = lev_col == len(cfg.levels) - 1
        wc = worst_case(ev, x_all[top], rows[top, 1], cfg.starts, cfg.maxiter, nominal_stable)
        result["worst_case"] = wc
        rad = wc.get("stability_radius") or wc.get("stabilizing_radius")
        note(f"robust: worst case in the box: spectral radius "
             f"{wc['point'].get('spectral_radius', float('nan')):.6f} "
             f"({'stable' if wc['point'].get('stable') else 'UNSTABLE'}); "
             + ("stability" if nominal_stable else "stabilizing")
             + f" radius {_pct(rad['relative'])} along it"
             + (f" ({rad['note']})" if rad.get("note") else "")
             + f"; {wc['evaluations']} evaluations in {wc['wall_time_s']:.1f} s")
    if "worst_case" in result:
        done.append("the worst-case search")
    result["smallest_flip_sample"] = (None if stop() else
                                      _smallest_flip(ev, x_all, rows, lev_col, cfg,
                                                     nominal_stable))
    result["unstable_samples"] = int(np.sum(rows[np.isfinite(rows[:, 1]), 0] == 0))
    result["wall_time_s"] = {"total": time.perf_counter() - t0, "evaluation": t_eval,
                             "evaluation_cpu": cpu}
    return {"result": result, "scenario_ref": key[0], "x": x_all, "rows": rows, "errors": errors,
            "level_index": lev_col, "evaluator": ev}


def _smallest_flip(ev: Evaluator, x: np.ndarray, rows: np.ndarray, lev_col: np.ndarray,
                   cfg: Config, nominal_stable: bool) -> dict[str, Any] | None:
    """The sample whose verdict differs from the nominal's (unstable, for a loop stable at
    nominal) with the smallest largest relative change of a coordinate: with the stability
    radius along the worst direction, a second upper bound on the smallest destabilizing
    error (a direction the search did not follow)."""
    flip = np.isfinite(rows[:, 1]) & ((rows[:, 0] == 0) if nominal_stable else (rows[:, 0] == 1))
    if not flip.any():
        return None
    rel = np.abs(ev.unc.relative(x[flip]))
    size = np.where(np.isfinite(rel), rel, 0.0).max(axis=1)
    j = int(np.argmin(size))
    i = int(np.flatnonzero(flip)[j])
    return {"level": cfg.levels[lev_col[i]], "sample": int(i % cfg.samples),
            **_point(ev, x[i]), "largest_relative_change": float(size[j])}


def _per_spec(key: tuple, ev: Evaluator, d: unc_mod.Draw, cfg: Config,
              note: Callable[[str], None]) -> list[dict[str, Any]]:
    """Each spec alone at the largest level: the same samples with every other spec at its
    nominal; P(unstable) with its interval and the spectral radius' spread (one evaluation
    per sample and spec)."""
    out = []
    cols = ev.unc.columns()
    for sp, c in zip(ev.unc.specs, cols, strict=True):
        x = np.repeat(ev.unc.nominal[None], len(d.x), axis=0)
        x[:, c] = d.x[:, c]
        ok = ev.unc.valid(x)
        rows, _, _ = evaluate_all(key, x[ok], cfg.workers, note)
        fin = np.isfinite(rows[:, 1])
        n, k = int(fin.sum()), int((rows[fin, 0] == 0).sum())
        entry: dict[str, Any] = {"spec": sp.text, "level": d.level, "evaluated": n}
        if n:
            entry["p_unstable"] = probability(k, n)
            entry["spectral_radius"] = {"p50": float(np.median(rows[fin, 1])),
                                        "max": float(rows[fin, 1].max())}
        out.append(entry)
    return sorted(out, key=lambda e: -e.get("spectral_radius", {}).get("max", 0.0))


def _pct(v: float | None) -> str:
    return "none" if v is None else f"{100 * v:.2f} %"


def _sobol(key: tuple, ev: Evaluator, cfg: Config, note: Callable[[str], None]) -> dict:
    """Sobol indices of the spectral radius at the largest level (Saltelli: A and B of
    n = 2^m rows, m the largest with 2^m <= samples / 2, and the d mixed matrices AB_i: (d + 2)
    n evaluations). A row that is not a physical plant in any of the matrices is dropped from
    all of them, and the rows kept are cut to a power of 2 (what scipy's estimator takes)."""
    d = len(ev.unc.dims)
    m = max(int(math.log2(max(cfg.samples // 2, 1))), 2)
    n = 2 ** m
    from scipy.stats import qmc

    base = qmc.Sobol(2 * d, scramble=True, seed=np.random.default_rng(cfg.seed + 1)).random(n)
    a, b = base[:, :d], base[:, d:]
    mats = [a, b] + [np.where(np.arange(d) == i, b, a) for i in range(d)]
    lev = cfg.levels[-1]
    xs = np.vstack([ev.unc.quantile(mm, lev) for mm in mats])
    valid = ev.unc.valid(xs).reshape(d + 2, n).all(axis=0)
    rows, _, _ = evaluate_all(key, xs, cfg.workers, note)
    f = rows[:, 1].reshape(d + 2, n)
    keep = valid & np.isfinite(f).all(axis=0)
    if keep.sum() < 8:
        return {"note": "too few physical rows for Sobol indices", "n": n}
    # scipy's sobol_indices takes a power of 2 rows: the first of the rows kept
    keep[np.flatnonzero(keep)[1 << (int(keep.sum()).bit_length() - 1):]] = False
    ranking_ = sobol_ranking(f[0, keep], f[1, keep], f[2:, keep], ev.unc.labels)
    return {"level": lev, "n": n, "used": int(keep.sum()), "evaluations": int((d + 2) * n),
            "indices": ranking_}
