"""Closed loops of sampled plants: verdicts, modes, the worst case and the stability radius.

:class:`Evaluator` holds a scenario's nominal linearizations (:func:`make_parts`: the
controllers designed once, for the nominal model) and, per sample, describes only the
components a spec varies (:mod:`orchestrator.analysis.uncertainty`), swaps them in, sets the
varied delays and composes the loop (:func:`compose`). Its verdict and modes are those of
``mdof analyze`` (:mod:`orchestrator.analysis.stability`). The statistics of a set of samples
(:func:`probability`, :func:`mode_distribution`, :func:`ranking`, :func:`sobol_ranking`), the
worst case in the specs' box (:func:`local_worst`, multistart L-BFGS-B) and the stability
radius along it (:func:`stability_radius`, bisection) complete ``mdof robust``
(``docs/robust.md``).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
from scipy.optimize import minimize
from scipy.stats import binomtest, sobol_indices, spearmanr

from fmu_kit.description import NotDescribable, linearize_periodic
from orchestrator.analysis.closed_loop import STABLE_RHO, Part, compose
from orchestrator.analysis.stability import (
    delay_margins,
    filter_poles,
    frame_poles,
    match_modes,
)
from orchestrator.analysis.uncertainty import Uncertainty
from orchestrator.cosim import scenario as sc
from orchestrator.cosim.resolve import core_of
from orchestrator.errors import MdofError

#: the structural modes reported per sample
N_MODES = 3
#: columns of a sample's result row
COLUMNS = ["stable", "spectral_radius", "rate_per_s",
           *[f"mode{i}_{q}" for i in range(1, N_MODES + 1)
             for q in ("frequency_hz", "damping_pct", "rate_per_s")]]
#: the stability radius' scan along the worst direction (multiples of the worst perturbation)
RAY = (*np.round(np.arange(0.05, 1.0001, 0.05), 10), 1.25, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0,
       8.0, 10.0)


def _ports_once(cls: type) -> type:
    """``cls`` with its port declarations computed once: a core builds its ports (a Frame: the
    default structure's modes) at every construction, half the cost of a sample; the
    subclass's equations are the core's own (nothing else is overridden)."""
    ports = cls.ports()
    return type(cls.__name__, (cls,), {"ports": classmethod(lambda _c: list(ports)),
                                       "__module__": cls.__module__})


class Evaluator:
    """A scenario's closed loop at sampled coordinates x (one row of an :class:`Uncertainty`).

    Parameters
    ----------
    s : Scenario
        The nominal scenario (with ``--set``).
    parts : dict
        :func:`make_parts` of ``s``: every component linearized once, at nominal.
    unc : Uncertainty
        What varies.
    """

    def __init__(self, s: sc.Scenario, parts: dict[str, Part], unc: Uncertainty) -> None:
        self.s, self.parts, self.unc = s, parts, unc
        self.varied = sorted({sp.component for sp in unc.specs if sp.component is not None})
        self.cls = {c: _ports_once(core_of(s.components[c].fmu, s.base_dir))
                    for c in self.varied}
        self._fixed = filter_poles([p for n, p in parts.items() if n not in self.varied])

    def loop(self, x: np.ndarray) -> tuple[sc.Scenario, dict[str, Part]]:
        """The sample's scenario (its delays) and linearizations (the varied components
        described at their sampled parameters, every other one the nominal's).

        Raises
        ------
        ValueError
            A parameter the component's core refuses (or an element no description expresses).
        """
        params, delays = self.unc.values(np.asarray(x, dtype=float))
        parts = dict(self.parts)
        s = self.s
        for c, vals in params.items():
            p0 = self.parts[c]
            pv = {**p0.params, **vals}
            try:
                desc = self.cls[c](pv, start_time=s.start).describe(p0.multiple * s.step, s.stop)
                pieces = linearize_periodic(desc)
            except (NotDescribable, KeyError) as exc:
                raise ValueError(str(exc)) from None
            parts[c] = Part(c, p0.model, p0.multiple, pieces, pv, desc)
        if delays:
            s = dataclasses.replace(s, connections=[
                dataclasses.replace(cn, delay=delays.get(cn.label, cn.delay))
                for cn in s.connections])
        return s, parts

    def evaluate(self, x: np.ndarray) -> np.ndarray:
        """One row of :data:`COLUMNS` (NaN where there is no value); ValueError for a plant
        the model refuses."""
        s, parts = self.loop(x)
        cl = compose(s, parts)
        mu = cl.eigenvalues()
        rho = float(np.abs(mu).max()) if mu.size else 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            sv = np.log(mu.astype(complex)) / cl.dt
        others = np.concatenate([self._fixed, filter_poles(
            [parts[c] for c in self.varied if parts[c].model != "Frame"])])
        row = np.full(len(COLUMNS), np.nan)
        row[0], row[1] = float(rho < STABLE_RHO), rho
        row[2] = math.log(rho) / cl.dt if rho > 0 else np.nan
        for i, j in enumerate(match_modes(sv, frame_poles(parts), others)[:N_MODES]):
            if j is not None and np.isfinite(sv[j]):
                z = complex(sv[j])
                row[3 + 3 * i:6 + 3 * i] = (abs(z) / (2 * np.pi), -100 * z.real / abs(z), z.real)
        return row

    def evaluate_many(self, x: np.ndarray) -> tuple[np.ndarray, list[str | None]]:
        """Rows of :data:`COLUMNS` for every row of ``x``, and each row's error (None: ok;
        a refused plant's row is NaN)."""
        out = np.full((len(x), len(COLUMNS)), np.nan)
        errors: list[str | None] = [None] * len(x)
        for i, row in enumerate(np.atleast_2d(x)):
            try:
                out[i] = self.evaluate(row)
            except (ValueError, MdofError) as exc:
                errors[i] = str(exc).splitlines()[0]
        return out, errors

    def rho(self, x: np.ndarray) -> float | None:
        """The spectral radius at ``x``; None when it is not a physical plant."""
        if not self.unc.valid(np.atleast_2d(x))[0]:
            return None
        try:
            return float(self.evaluate(x)[1])
        except (ValueError, MdofError):
            return None

    def margins(self, x: np.ndarray) -> dict[str, Any]:
        """Delay margins (:func:`orchestrator.analysis.stability.delay_margins`) of the loop
        at ``x``, per delayed connection."""
        s, parts = self.loop(x)
        return {k: v.margin() for k, v in delay_margins(s, parts).items()}


# -- statistics of a set of samples -------------------------------------------------------------
def probability(k: int, n: int) -> dict[str, Any]:
    """k of n with the exact (Clopper-Pearson) 95 % interval of scipy's binomtest."""
    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact")
    return {"k": int(k), "n": int(n), "p": k / n, "ci95": [float(ci.low), float(ci.high)]}


def mode_distribution(rows: np.ndarray) -> list[dict[str, Any]]:
    """Per structural mode: mean, standard deviation and percentiles (0, 1, 5, 50, 95, 99,
    100) of its damping (%) and frequency (Hz) over the rows that have it."""
    out = []
    pct = (0, 1, 5, 50, 95, 99, 100)
    for i in range(N_MODES):
        entry: dict[str, Any] = {"mode": i + 1}
        for q in ("damping_pct", "frequency_hz"):
            v = rows[:, COLUMNS.index(f"mode{i + 1}_{q}")]
            v = v[np.isfinite(v)]
            entry[q] = ({"n": int(v.size), "mean": float(v.mean()), "std": float(v.std()),
                         **{f"p{p}": float(np.percentile(v, p)) for p in pct}}
                        if v.size else {"n": 0})
        out.append(entry)
    return out


def ranking(x: np.ndarray, rho: np.ndarray, labels: list[str]) -> list[dict[str, Any]]:
    """The varied coordinates by their effect on the spectral radius: Spearman's rank
    correlation of each with rho, by decreasing magnitude (None for a constant one)."""
    out = []
    for j, lab in enumerate(labels):
        if np.ptp(x[:, j]) == 0 or np.ptp(rho) == 0:
            out.append({"parameter": lab, "spearman": None, "p_value": None})
            continue
        r = spearmanr(x[:, j], rho)
        out.append({"parameter": lab, "spearman": float(r.statistic),
                    "p_value": float(r.pvalue)})
    return sorted(out, key=lambda e: -abs(e["spearman"] or 0.0))


def sobol_ranking(f_a: np.ndarray, f_b: np.ndarray, f_ab: np.ndarray,
                  labels: list[str]) -> list[dict[str, Any]]:
    """First-order and total Sobol indices of the spectral radius (scipy.stats.sobol_indices
    on the Saltelli design's evaluations f(A), f(B), f(AB_i)), by decreasing total index."""
    res = sobol_indices(func={"f_A": f_a[None], "f_B": f_b[None], "f_AB": f_ab[:, None]},
                        n=len(f_a))
    first, total = np.atleast_1d(res.first_order), np.atleast_1d(res.total_order)
    out = [{"parameter": lab, "first_order": float(first[j]), "total": float(total[j])}
           for j, lab in enumerate(labels)]
    return sorted(out, key=lambda e: -e["total"])


# -- the worst case and the stability radius ----------------------------------------------------
def local_worst(ev: Evaluator, start: np.ndarray, maxiter: int,
                best_case: bool = False) -> dict[str, Any]:
    """Maximize the spectral radius in the specs' box from ``start`` (coordinates x):
    L-BFGS-B over the box scaled to [0, 1] (finite-difference gradient), then each grid
    coordinate scanned over its grid at the optimum (a gradient does not move it).
    ``best_case``: minimize it instead (a loop unstable at nominal: the most stabilizing
    error).

    Returns
    -------
    dict
        ``x`` (the optimum), ``spectral_radius``, ``evaluations``.
    """
    lo, hi = ev.unc.box()
    span = hi - lo  # 0 for a coordinate the box fixes
    count = [0]

    sign = -1.0 if best_case else 1.0

    def rho_v(v: np.ndarray) -> float:
        """The objective (rho, or -rho for the best case); -1e3, far below any, off the physical
        plants."""
        count[0] += 1
        r = ev.rho(lo + np.clip(v, 0.0, 1.0) * span)
        return -1e3 if r is None else sign * r

    with np.errstate(divide="ignore", invalid="ignore"):
        v0 = np.clip(np.where(span > 0, (np.asarray(start, dtype=float) - lo) / span, 0.0),
                     0.0, 1.0)
    res = minimize(lambda v: -rho_v(v), v0, method="L-BFGS-B", bounds=[(0.0, 1.0)] * len(v0),
                   options={"maxiter": maxiter})
    v, best = res.x, -float(res.fun)
    r0 = rho_v(v0)
    if r0 > best:  # a start no step improved on
        v, best = v0, r0
    j0 = 0
    for sp in ev.unc.specs:
        for j in range(j0, j0 + len(sp.dims)):
            if sp.kind == "grid":
                for g in np.arange(round(lo[j] / sp.step), round(hi[j] / sp.step) + 1):
                    w = v.copy()
                    w[j] = (g * sp.step - lo[j]) / span[j] if span[j] > 0 else 0.0
                    r = rho_v(w)
                    if r > best:
                        v, best = w, r
        j0 += len(sp.dims)
    x = ev.unc.snap(lo + v * span)[0]
    return {"x": x, "spectral_radius": sign * best, "evaluations": count[0]}


def stability_radius(ev: Evaluator, x_worst: np.ndarray, rtol: float = 1e-6,
                     stabilize: bool = False) -> dict[str, Any]:
    """The smallest perturbation along the worst direction that destabilizes the loop
    (``stabilize``: along the best direction, that stabilizes a loop unstable at nominal).

    The ray x(t) = x0 + t (x_worst - x0) from the nominal x0 is scanned at :data:`RAY`
    (t = 1 is the worst case in the box; beyond it the same direction, further) up to the
    first unstable point, then bisected to ``rtol`` in t. The radius is the largest relative
    change of a coordinate there (``relative``); ``t`` the multiple of the worst perturbation.
    The scan stops where the plant stops being physical (``t_invalid``).
    """
    x0 = ev.unc.nominal
    d = np.asarray(x_worst, dtype=float) - x0
    out: dict[str, Any] = {"t": None, "relative": None, "x": None, "t_invalid": None,
                           "scanned_to_t": None}
    if not np.any(d):
        out["note"] = "the worst case is the nominal plant: no direction to follow"
        return out
    prev = 0.0
    for t in RAY:
        r = ev.rho(x0 + t * d)
        out["scanned_to_t"] = float(t)
        if r is None:
            out["t_invalid"] = float(t)
            out["note"] = (f"no verdict change along the direction before the plant stops "
                           f"being physical (t = {t:g})")
            return out
        if (r < STABLE_RHO) == stabilize:
            a, b = prev, float(t)
            while b - a > rtol * b:
                m = 0.5 * (a + b)
                rm = ev.rho(x0 + m * d)
                if rm is not None and (rm < STABLE_RHO) == stabilize:
                    b = m
                else:
                    a = m
            x = ev.unc.snap(x0 + b * d)[0]
            rel = ev.unc.relative(x)
            out.update(t=b, x=x, relative=float(np.nanmax(np.abs(rel)))
                       if np.isfinite(rel).any() else None)
            return out
        prev = float(t)
    out["note"] = (f"{'unstable' if stabilize else 'stable'} along the direction up to "
                   f"t = {RAY[-1]:g}")
    return out
