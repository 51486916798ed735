"""Stability, closed-loop modes, delay and classical margins and white-noise rms of a scenario,
from its composed closed loop (:mod:`orchestrator.analysis.closed_loop`; ``docs/analysis.md``).

* :func:`loop_modes`: the eigenvalues of the monodromy matrix as continuous equivalents
  s = ln(mu) / (P h), the structure's modes 1-3 matched to the Frame's open-loop poles, every
  other pole labelled with the component (or delay line) it comes from;
* :func:`delay_scan` / :func:`delay_margins`: one connection's delay varied over multiples of h
  from 0 to 150 ms, everything else (the controller's compensation too) fixed;
* :func:`gain_margins`, :func:`phase_margin`: the loop broken at the controller's output;
* :func:`white_noise_rms`: steady-state rms of every output under the banded white-noise ground
  motion (discrete Lyapunov equation, with the out-of-band part removed);
* :func:`analyze`: all of it as the plain data of ``mdof analyze --json``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg as sla
from scipy.optimize import brentq, linear_sum_assignment

from fmu_kit.description import Sequence, Table
from orchestrator.analysis.closed_loop import (
    CONTROLLERS,
    SEARCH_RANGE,
    STABLE_RHO,
    Composed,
    Part,
    compose,
    make_parts,
)
from orchestrator.cosim import scenario as sc
from orchestrator.cosim.resolve import Undescribed
from orchestrator.errors import MdofError
from orchestrator.files import write_json


# -- poles and modes ----------------------------------------------------------------------
def _s_of(mu: np.ndarray, dt: float) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.log(np.asarray(mu, dtype=complex)) / dt


#: the structure models whose open-loop poles are the structural modes
STRUCTURES = ("Frame", "NonlinearFrame")


def frame_poles(parts: dict[str, Part]) -> np.ndarray:
    """The Frame's open-loop poles, one per mode (mode i: undamped shape i, the frame core's
    :class:`~structure_fmu.structure.Modal`): the pole with Im > 0 of an oscillating mode; for
    an overdamped mode (two real poles) the real -omega_i, which no oscillatory closed-loop
    pole is near, so that the mode is reported as having none."""
    from structure_fmu.frame import FrameCore

    for p in parts.values():
        if p.model == "Frame":
            m = FrameCore(p.params).structure.modal
            return np.array([pr[0] if pr[0].imag > 0 else complex(-2 * np.pi * f)
                             for pr, f in zip(m.poles, m.frequency_hz, strict=True)])
        if p.model in STRUCTURES:  # NonlinearFrame: its linearization's poles
            s = p.open_loop_poles()
            s = s[s.imag > 0]
            return s[np.argsort(np.abs(s))]
    return np.zeros(0, dtype=complex)


def _pole(s: complex | None, mode: int | None = None) -> dict[str, Any]:
    """A continuous-equivalent pole as plain data (frequency |s|/2pi, damping -Re s/|s|)."""
    out: dict[str, Any] = {} if mode is None else {"mode": mode}
    if s is None or not np.isfinite(s):
        out.update(frequency_hz=None, damping_pct=None, rate_per_s=None)
    else:
        out.update(frequency_hz=float(abs(s) / (2 * np.pi)),
                   damping_pct=float(-100 * s.real / abs(s)) if abs(s) else None,
                   rate_per_s=float(s.real))
    return out


@dataclass
class LoopModes:
    """The closed loop's poles, classified."""

    mu: np.ndarray  # eigenvalues of the monodromy matrix
    s: np.ndarray  # continuous equivalents (period P h)
    mode_s: list[complex | None]  # the structure's modes 1..n (None: no oscillatory pole)
    mode_index: list[int | None]  # index into mu of each mode's pole
    origin: list[str]  # per eigenvalue: "mode i" or the component / delay line it comes from
    spectral_radius: float

    @property
    def stable(self) -> bool:
        return self.spectral_radius < STABLE_RHO

    def least_decaying(self) -> tuple[str, float]:
        """(origin, rate 1/s) of the least decaying (or fastest-growing) pole: the largest |mu|."""
        i = int(np.argmax(np.abs(self.mu)))
        return self.origin[i], float(self.s[i].real) if np.isfinite(self.s[i]) else -np.inf


def _assign(cand: np.ndarray, refs: np.ndarray) -> list[int | None]:
    """Index into ``cand`` of the candidate nearest (relative distance) to each reference."""
    if not len(cand) or not len(refs):
        return [None] * len(refs)
    cost = np.abs(cand[None, :] - refs[:, None]) / np.abs(refs)[:, None]
    rows, cols = linear_sum_assignment(cost)
    out: list[int | None] = [None] * len(refs)
    for r, c in zip(rows, cols, strict=True):
        out[r] = int(c)
    return out


def filter_poles(parts) -> np.ndarray:
    """Every non-Frame component's oscillatory open-loop poles (a filter's, Im s > 0): they
    compete with the Frame's as references so that none is taken for a structural mode."""
    others: list[complex] = []
    for p in parts:
        if p.model not in STRUCTURES:
            o = p.open_loop_poles()
            others += list(o[(o.imag > 0) & np.isfinite(o)])
    return np.array(others, dtype=complex)


def match_modes(s: np.ndarray, refs: np.ndarray, others: np.ndarray) -> list[int | None]:
    """Index into ``s`` (closed-loop poles) of each structural mode's pole: the oscillatory
    poles nearest, one to one and in relative distance, to ``refs`` (the Frame's open-loop
    poles) with ``others`` (:func:`filter_poles`) competing as references."""
    cand_idx = np.flatnonzero((s.imag > 0) & np.isfinite(s))
    pick = _assign(s[cand_idx], np.concatenate([refs, others]))
    return [None if j is None else int(cand_idx[j]) for j in pick[:len(refs)]]


def loop_modes(cl: Composed, parts: dict[str, Part],
               refs: tuple[np.ndarray, np.ndarray] | None = None) -> LoopModes:
    """Classify the closed loop's poles.

    The structure's modes: the oscillatory closed-loop poles (Im s > 0) nearest, one to one and
    in relative distance, to the Frame's open-loop poles, with every other component's
    oscillatory open-loop poles (a filter's) competing as references so that none is taken for
    a structural mode. Every pole is also labelled with the open-loop pole it is nearest to in
    the z-plane (one to one over all poles: each component's own, held outputs and delay
    cells at z = 0), so a filter, servo, sensor or delay-line pole is named as such.
    ``refs``: ``(frame_poles(parts), filter_poles(parts.values()))`` when already known.
    """
    mu = cl.eigenvalues()
    s = _s_of(mu, cl.dt)
    refs = refs or (frame_poles(parts), filter_poles(parts.values()))
    mode_index = match_modes(s, *refs)
    mode_s = [None if j is None else complex(s[j]) for j in mode_index]
    # origins: one-to-one with the open-loop poles, mapped to the period P h
    ol, labels = [], []
    for n, p in parts.items():
        o = p.open_loop_z(cl.period)
        ol += list(o)
        labels += [f"{n} ({p.model})"] * len(o)
    n_extra = len(mu) - len(ol)
    extra = [lab for lab in cl.origin if lab.startswith(("hold ", "delay "))]
    ol += [0.0] * n_extra
    labels += extra[:n_extra] + ["?"] * (n_extra - len(extra))
    origin = ["?"] * len(mu)
    if len(mu):
        cost = np.abs(mu[:, None] - np.array(ol, dtype=complex)[None, :])
        rows, cols = linear_sum_assignment(cost)
        for r, c in zip(rows, cols, strict=True):
            origin[r] = labels[c]
    for i, j in enumerate(mode_index):
        if j is not None:
            origin[j] = f"mode {i + 1}"
            for k in range(len(mu)):  # the conjugate
                if k != j and abs(mu[k] - np.conj(mu[j])) <= 1e-12 * max(1.0, abs(mu[j])) \
                        and origin[k] != f"mode {i + 1}":
                    origin[k] = f"mode {i + 1}"
                    break
    rho = float(np.abs(mu).max()) if len(mu) else 0.0
    return LoopModes(mu, s, mode_s, mode_index, origin, rho)


def modes_data(lm: LoopModes) -> tuple[list[dict], list[dict]]:
    """(structural modes, other poles) as plain data; the other poles' conjugates omitted."""
    modes = [_pole(sv, i + 1) for i, sv in enumerate(lm.mode_s)]
    for m in modes:
        if m["frequency_hz"] is None:
            m["note"] = "no oscillatory pole: the mode is overdamped (two real poles)"
    taken = {j for j in lm.mode_index if j is not None}
    other = []
    for k, (m, sv) in enumerate(zip(lm.mu, lm.s, strict=True)):
        if lm.origin[k].startswith("mode ") or k in taken or m.imag < 0:
            continue
        d = _pole(sv if np.isfinite(sv) else None)
        d.update(origin=lm.origin[k], z=[float(m.real), float(m.imag)],
                 oscillatory=bool(m.imag > 0))
        other.append(d)
    other.sort(key=lambda d: -math.hypot(*d["z"]))
    return modes, other


# -- delay margins ------------------------------------------------------------------------
@dataclass
class DelayScan:
    """One connection's delay varied over n h, n = 0 .. N."""

    label: str
    nominal_s: float
    delays_s: np.ndarray
    spectral_radius: np.ndarray
    frequency_hz: np.ndarray  # (N+1, modes)
    damping_pct: np.ndarray
    rate_per_s: np.ndarray

    @property
    def stable(self) -> np.ndarray:
        return self.spectral_radius < STABLE_RHO

    def intervals(self) -> list[tuple[float, float]]:
        """Every maximal run of stable delays as (first, last) in s."""
        out, start = [], None
        st = self.stable
        for i, ok in enumerate(st):
            if ok and start is None:
                start = i
            if start is not None and (not ok or i == len(st) - 1):
                end = i if ok else i - 1
                out.append((round(float(self.delays_s[start]), 12),
                            round(float(self.delays_s[end]), 12)))
                start = None
        return out

    def margin(self) -> dict[str, Any]:
        """``mdof analyze --json``'s entry for this connection."""
        iv = self.intervals()
        hit = [r for r in iv if r[0] - 1e-12 <= self.nominal_s <= r[1] + 1e-12]
        return {"delay_s": self.nominal_s,
                "stable_from_s": hit[0][0] if hit else None,
                "stable_to_s": hit[0][1] if hit else None,
                "stable_intervals_s": [list(r) for r in iv],
                "search_range_s": [float(self.delays_s[0]), float(self.delays_s[-1])]}


def delay_scan(s: sc.Scenario, parts: dict[str, Part], label: str,
               search: tuple[float, float] = SEARCH_RANGE, stride: int = 1) -> DelayScan:
    """Spectral radius and modes with the delay of connection ``label`` at every multiple of
    h in ``search`` (every ``stride``-th; the nominal delay always included)."""
    h = s.step
    conn = {c.label: c for c in s.connections}[label]
    lo, hi = round(search[0] / h), max(round(search[1] / h), sc.multiple_of(conn.delay, h))
    ns = sorted(set(range(lo, hi + 1, stride)) | {hi, sc.multiple_of(conn.delay, h)})
    refs = frame_poles(parts), filter_poles(parts.values())  # the same at every delay
    nm = len(refs[0])
    rho = np.empty(len(ns))
    f, z, r = (np.full((len(ns), nm), np.nan) for _ in range(3))
    for i, n in enumerate(ns):
        try:
            lm = loop_modes(compose(s, parts, delays={label: n}), parts, refs)
        except MdofError:  # an algebraic loop at zero delay: no discrete system
            rho[i] = np.inf
            continue
        rho[i] = lm.spectral_radius
        for j, sv in enumerate(lm.mode_s):
            if sv is not None:
                f[i, j], z[i, j], r[i, j] = abs(sv) / (2 * np.pi), -100 * sv.real / abs(sv), \
                    sv.real
    return DelayScan(label, float(conn.delay), np.array(ns) * h, rho, f, z, r)


def delay_margins(s: sc.Scenario, parts: dict[str, Part],
                  search: tuple[float, float] = SEARCH_RANGE) -> dict[str, DelayScan]:
    """:func:`delay_scan` of every connection with a delay, one at a time."""
    return {c.label: delay_scan(s, parts, c.label, search) for c in s.connections if c.delay > 0}


def controlled_connection(s: sc.Scenario, parts: dict[str, Part]) -> str | None:
    """The delayed connection on the controller's command path (the first delayed connection
    from a controller's output, else the first delayed connection)."""
    delayed = [c for c in s.connections if c.delay > 0]
    for c in delayed:
        if parts[c.src].model in CONTROLLERS:
            return c.label
    return delayed[0].label if delayed else None


# -- classical margins --------------------------------------------------------------------
def controller_outputs(s: sc.Scenario, parts: dict[str, Part]) -> list[str]:
    """Connections leaving a controller's output: where the loop is broken."""
    return [c.label for c in s.connections if parts[c.src].model in CONTROLLERS]


def _rho_gain(s, parts, label, k) -> tuple[float, complex]:
    cl = compose(s, parts, gains={label: k})
    mu = cl.eigenvalues()
    i = int(np.argmax(np.abs(mu)))
    return float(abs(mu[i])), complex(mu[i])


def gain_margins(s: sc.Scenario, parts: dict[str, Part], label: str,
                 k_range: tuple[float, float] = (1e-3, 1e3)) -> dict[str, Any]:
    """The stable interval of a gain k on connection ``label`` that contains k = 1.

    Returns
    -------
    dict
        ``upper_db`` (20 log10 k_hi, None if stable up to the end of ``k_range``),
        ``upper_frequency_hz`` (the frequency of the pole that leaves the unit circle there),
        ``lower_db``, ``lower_frequency_hz`` likewise for k_lo (None: stable down to the
        range's low end), ``range``; all None when unstable at k = 1.
    """
    out: dict[str, Any] = {"upper_db": None, "upper_frequency_hz": None, "lower_db": None,
                           "lower_frequency_hz": None, "gain_range": list(k_range)}
    cl_dt = compose(s, parts).dt
    if _rho_gain(s, parts, label, 1.0)[0] >= STABLE_RHO:
        out["note"] = "unstable at the nominal gain"
        return out
    for side, grid in (("upper", np.geomspace(1.0, k_range[1], 25)),
                       ("lower", np.geomspace(1.0, k_range[0], 25))):
        prev = 1.0
        for k in grid[1:]:
            if _rho_gain(s, parts, label, k)[0] >= STABLE_RHO:
                a, b = math.log(prev), math.log(k)
                for _ in range(40):
                    m = 0.5 * (a + b)
                    if _rho_gain(s, parts, label, math.exp(m))[0] < STABLE_RHO:
                        a = m
                    else:
                        b = m
                mu = _rho_gain(s, parts, label, math.exp(b))[1]
                out[f"{side}_db"] = 20 * 0.5 * (a + b) / math.log(10)
                out[f"{side}_frequency_hz"] = abs(np.angle(mu)) / (2 * np.pi * cl_dt)
                break
            prev = k
    return out


def _schur_frf(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray):
    """A function z -> C (zI - A)^-1 B + D (complex Schur form: one triangular solve per z)."""
    t, q = sla.schur(a.astype(complex), output="complex")
    qb, cq = q.conj().T @ b, c @ q
    eye = np.eye(a.shape[0])

    def frf(z: complex) -> np.ndarray:
        return cq @ sla.solve_triangular(z * eye - t, qb) + d

    return frf


def phase_margin(s: sc.Scenario, parts: dict[str, Part], label: str) -> dict[str, Any]:
    """Phase margin with the loop broken at connection ``label`` (single-rate loops).

    L(z) = -T(z), T the transfer from the signal injected at the break to the controller's
    output (so that closing the loop is 1 + L = 0); at every gain crossover |L| = 1 the margin
    is 180 deg + arg L; the smallest in magnitude is reported with its frequency.
    """
    cl = compose(s, parts, cut=label)
    if cl.period > 1:
        return {"phase_margin_deg": None, "phase_margin_frequency_hz": None,
                "note": "periodic (multi-rate) loop: no single-input frequency response"}
    conn = {c.label: c for c in s.connections}[label]
    a, b, c, d = cl.phases[0]
    yi = cl.outputs.index(f"{conn.src}.{conn.src_var}")
    frf = _schur_frf(a, b[:, -1:], c[yi:yi + 1], d[yi:yi + 1, -1:])
    h = s.step

    def loop(f: float) -> complex:
        return complex(-frf(np.exp(2j * np.pi * f * h))[0, 0])

    fn = 0.5 / h
    f = np.unique(np.concatenate([np.linspace(1e-3, min(40.0, fn), 6000),
                                  np.geomspace(min(40.0, fn), fn * 0.999, 300)]))
    mag = np.array([abs(loop(x)) for x in f]) - 1.0
    best = None
    for i in np.flatnonzero(np.sign(mag[:-1]) != np.sign(mag[1:])):
        fc = brentq(lambda x: abs(loop(x)) - 1.0, f[i], f[i + 1], xtol=1e-10)
        pm = (180.0 + np.degrees(np.angle(loop(fc))) + 180.0) % 360.0 - 180.0
        if best is None or abs(pm) < abs(best[0]):
            best = (pm, fc)
    if best is None:
        return {"phase_margin_deg": None, "phase_margin_frequency_hz": None,
                "note": "no gain crossover (|L| never 1)"}
    return {"phase_margin_deg": float(best[0]), "phase_margin_frequency_hz": float(best[1])}


# -- white-noise rms ----------------------------------------------------------------------
def _noise_inputs(cl: Composed, parts: dict[str, Part]) -> tuple[np.ndarray, dict[str, Any]]:
    """The covariance of the exogenous inputs per step and what it assumes.

    A banded white-noise ground motion (GroundMotion ``record = "whitenoise"``, band
    [f_l, f_h], rms sigma, samples every ``wn_dt`` = h) has the one-sided density
    S0 = sigma^2 / (f_h - f_l) inside its band and none outside. A white sequence of variance
    S0 / (2 h) has that density over the whole band 0 .. 1/(2h); the Lyapunov solution with it
    is corrected by removing the response to the parts outside the band
    (:func:`white_noise_rms`). Sensor noise (a Sequence of unit normals times the rms) is white
    with variance rms^2. Any other source (a record) has no covariance here.
    """
    w = np.zeros(len(cl.inputs))
    info: dict[str, Any] = {}
    for n, p in parts.items():
        if p.desc is None:
            continue
        for b in p.desc.blocks:
            if isinstance(b, Table) and p.model == "GroundMotion" \
                    and p.params.get("record") == "whitenoise":
                gp = {pp.name: pp.start for pp in _core_ports(p)}
                gp.update(p.params)
                fl, fh = float(gp["wn_f_low"]), float(gp["wn_f_high"])
                sigma = float(gp["wn_rms"]) * float(gp["scale"])
                wdt = float(gp["wn_dt"])
                i = cl.inputs.index(f"{n}.{b.output}")
                w[i] = sigma ** 2 / (fh - fl) / (2 * cl.h)
                info[f"{n}.{b.output}"] = {
                    "band_hz": [fl, fh], "rms": sigma, "density": sigma ** 2 / (fh - fl),
                    "white_variance": float(w[i]),
                    "exact": bool(abs(wdt - cl.h) <= 1e-12 and int(gp.get("table_order", 0)) == 0
                                  and float(gp.get("time_scale", 1.0)) == 1.0)}
            elif isinstance(b, Sequence):
                for sig, sc_ in zip(b.outputs, b.scale, strict=True):
                    i = cl.inputs.index(f"{n}.{sig}")
                    w[i] = float(sc_) ** 2
                    info[f"{n}.{sig}"] = {"white_variance": float(w[i])}
    return w, info


def _core_ports(p: Part):
    from orchestrator.cosim.resolve import core_of

    return core_of(p.model).ports()


def white_noise_rms(cl: Composed, parts: dict[str, Part],
                    record: tuple[float, float] | None = None) -> dict[str, Any] | None:
    """Steady-state rms of every output under the scenario's white-noise inputs, or None.

    The discrete Lyapunov equation of the (lifted) loop gives the state covariance for the
    white equivalent of the inputs (:func:`_noise_inputs`); each phase's output covariance is
    C S C' + D W D', averaged over the period. For a banded ground motion the response to the
    density outside the band, S0 times the integral of |H(f)|^2 over [0, f_l] and
    [f_h, 1/(2h)], is subtracted (single-rate loops; in a multi-rate loop the full-band value
    is given and marked). With ``record`` = (start, stop) of a run, also the steady-state rms
    for the record itself and the ensemble scatter of a record that long
    (:func:`_record_rms`).
    """
    w, info = _noise_inputs(cl, parts)
    if not w.any():
        return None
    nz = len(cl.states)
    wm = np.diag(w)
    # state covariance at phase 0 of the lifted map, then propagated over the phases
    a_l, b_l, _, _ = cl.lifted()
    wl = np.kron(np.eye(cl.period), wm)
    s0 = sla.solve_discrete_lyapunov(a_l, b_l @ wl @ b_l.T) if nz else np.zeros((0, 0))
    var = np.zeros(len(cl.outputs))
    sx = s0
    for a, b, c, d in cl.phases:
        var += np.einsum("ij,jk,ik->i", c, sx, c) + np.einsum("ij,j,ij->i", d, w, d)
        sx = a @ sx @ a.T + b @ wm @ b.T
    var /= cl.period
    corrected = False
    if cl.period == 1:
        for name, v in info.items():
            if "band_hz" not in v:
                continue
            j = cl.inputs.index(name)
            a, b, c, d = cl.phases[0]
            frf = _schur_frf(a, b[:, j:j + 1], c, d[:, j:j + 1])
            fl, fh = v["band_hz"]
            fn = 0.5 / cl.h
            out_band = np.zeros(len(cl.outputs))
            x, wt = np.polynomial.legendre.leggauss(16)
            for lo, hi, n in ((0.0, fl, 10), (fh, fn, 250)):
                if hi <= lo:
                    continue
                edges = np.linspace(lo, hi, n + 1)  # composite 16-point Gauss-Legendre
                half = 0.5 * np.diff(edges)
                fx = (half[:, None] * x + 0.5 * (edges[1:] + edges[:-1])[:, None]).ravel()
                wx = (half[:, None] * wt).ravel()
                hz = np.array([frf(np.exp(2j * np.pi * fk * cl.h))[:, 0] for fk in fx])
                out_band += (wx[:, None] * np.abs(hz) ** 2).sum(axis=0)
            var -= v["density"] * out_band
            corrected = True
    out = {"rms": {n: float(np.sqrt(max(v, 0.0))) for n, v in zip(cl.outputs, var, strict=True)},
           "inputs": info, "out_of_band_removed": corrected}
    if record is not None and cl.period == 1:
        out.update(_record_rms(cl, parts, info, var, record))
    return out


def _record_rms(cl: Composed, parts: dict[str, Part], info: dict[str, Any], var: np.ndarray,
                span: tuple[float, float]) -> dict[str, Any]:
    """The steady-state rms for the banded record itself, and the scatter a record of that
    length has about the ensemble value.

    The white-noise record is drawn by an FFT mask over its own length, so over a run of the
    same length it is exactly periodic: the steady-state response is Y_j = H(f_j) X_j at its
    DFT bins, and its mean square is sum |Y_j|^2 / n^2 (the response from rest differs by the
    initial transient only). The ensemble rms of a record of length T scatters by about
    0.5 sqrt(int S_y(f)^2 df / T) / sigma_y^2 (a Gaussian process' sample variance).
    """
    a, b, c, d = cl.phases[0]
    rec = np.zeros(len(cl.outputs))
    scatter = np.zeros(len(cl.outputs))
    t0, t1 = span
    n = int(round((t1 - t0) / cl.h)) + 1
    tk = t0 + cl.h * np.arange(n)
    for name, v in info.items():
        if "band_hz" not in v:
            continue
        comp, sig = name.split(".", 1)
        tab = next(bk for bk in parts[comp].desc.blocks if isinstance(bk, Table)
                   and bk.output == sig)
        x = np.interp(tk, tab.times * tab.time_scale, tab.values * tab.scale, left=0.0,
                      right=0.0)
        xf = np.fft.fft(x)
        j = cl.inputs.index(name)
        frf = _schur_frf(a, b[:, j:j + 1], c, d[:, j:j + 1])
        big = np.flatnonzero(np.abs(xf) > 1e-9 * np.abs(xf).max())
        half = big[big <= n // 2]
        hz = np.array([frf(np.exp(2j * np.pi * k / n))[:, 0] for k in half])
        wk = np.where((half == 0) | (2 * half == n), 1.0, 2.0)  # the mirrored bins
        rec += (wk[:, None] * np.abs(hz * xf[half, None]) ** 2).sum(axis=0) / n ** 2
        fk = half / (n * cl.h)
        inband = (fk >= v["band_hz"][0]) & (fk <= v["band_hz"][1])
        sy = v["density"] * np.abs(hz[inband]) ** 2  # one-sided output density
        scatter += (sy ** 2).sum(axis=0) / (n * cl.h)  # df = 1 / T
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = 0.5 * np.sqrt(scatter / (n * cl.h)) / np.where(var > 0, var, np.nan)
    return {"record_rms": {k: float(np.sqrt(v)) for k, v in zip(cl.outputs, rec, strict=True)},
            "record_span_s": [t0, t1],
            "ensemble_scatter": {k: (None if not np.isfinite(v) else float(v))
                                 for k, v in zip(cl.outputs, rel, strict=True)}}


# -- everything -----------------------------------------------------------------------------
def analyze(s: sc.Scenario, parts: dict[str, Part] | None = None, margins: bool = True,
            classical: bool = True, rms: bool = True) -> dict[str, Any]:
    """``mdof analyze`` of a resolved scenario as plain data (the ``--json`` shape).

    Keys: ``stable``, ``spectral_radius``, ``period_steps``, ``period_s``, ``small_signal``
    (components whose limits were taken as inactive, and nonlinear ones), ``nonlinear``
    (component -> the marker of its linearization), ``modes`` (the structure's modes 1-3),
    ``other_poles``, ``least_decaying`` (the least-decaying pole), ``delay_margins`` (per delayed
    connection), ``classical_margins`` (per controller output), ``rms`` (white-noise runs).
    """
    parts = make_parts(s) if parts is None else parts
    cl = compose(s, parts)
    lm = loop_modes(cl, parts)
    modes, other = modes_data(lm)
    origin, rate = lm.least_decaying()
    out: dict[str, Any] = {
        "scenario": s.name, "stable": lm.stable, "spectral_radius": lm.spectral_radius,
        "step_s": s.step, "period_steps": cl.period, "period_s": cl.dt,
        "states": len(cl.states), "small_signal": cl.small_signal,
        "nonlinear": cl.nonlinear, "exact": not cl.small_signal,
        "modes": modes, "other_poles": other,
        "least_decaying": {"origin": origin, "rate_per_s": rate},
    }
    if margins:
        out["delay_margins"] = {k: v.margin() for k, v in delay_margins(s, parts).items()}
    if classical:
        cm = {}
        for label in controller_outputs(s, parts):
            cm[label] = {**gain_margins(s, parts, label), **phase_margin(s, parts, label)}
        out["classical_margins"] = cm
    if rms:
        out["rms"] = white_noise_rms(cl, parts, (s.start, s.stop))
    return out


def load_analysis(ref: str | Path | sc.Scenario, overrides: list[str] | None = None,
                  **kw: Any) -> dict[str, Any]:
    """:func:`analyze` of a scenario by name, path or resolved Scenario, with ``--set``."""
    s = ref if isinstance(ref, sc.Scenario) else sc.load(ref, overrides)
    return analyze(s, **kw)


def state_space(s: sc.Scenario, parts: dict[str, Part] | None = None) -> dict[str, Any]:
    """The closed loop as one discrete state-space model over its period.

    Returns
    -------
    dict
        ``A``, ``B``, ``C``, ``D`` (the lifted map over P steps: x_(k+P) = A x_k + B W,
        Y = C x_k + D W, with W and Y the P steps' inputs and outputs stacked), ``dt`` (P h),
        ``states``, ``inputs``, ``outputs`` (names; with P > 1 suffixed ``@i`` by step).
    """
    parts = make_parts(s) if parts is None else parts
    cl = compose(s, parts)
    a, b, c, d = cl.lifted()
    if cl.period == 1:
        ins, outs = cl.inputs, cl.outputs
    else:
        ins = [f"{n}@{i}" for i in range(cl.period) for n in cl.inputs]
        outs = [f"{n}@{i}" for i in range(cl.period) for n in cl.outputs]
    return {"A": a, "B": b, "C": c, "D": d, "dt": cl.dt, "states": cl.states, "inputs": ins,
            "outputs": outs, "small_signal": cl.small_signal}


def write_state_space(ss: dict[str, Any], out: Path) -> tuple[Path, Path]:
    """``closed_loop.npz`` (A, B, C, D, dt) and ``closed_loop.json`` (names) in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    npz, js = out / "closed_loop.npz", out / "closed_loop.json"
    np.savez(npz, A=ss["A"], B=ss["B"], C=ss["C"], D=ss["D"], dt=ss["dt"])
    write_json(js, {k: ss[k] for k in ("dt", "states", "inputs", "outputs", "small_signal")}, 1)
    return npz, js


def plot_stability_map(scans: dict[str, DelayScan], path: Path, title: str = "") -> Path:
    """Damping of each structural mode against the delay, one panel per scenario, the
    scenario's delay marked and the unstable delays shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(scans)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 3.6), squeeze=False, sharey=True)
    for ax, (name, sc_) in zip(axes[0], scans.items(), strict=True):
        ms = 1e3 * sc_.delays_s
        for j in range(sc_.damping_pct.shape[1]):
            ax.plot(ms, sc_.damping_pct[:, j], label=f"mode {j + 1}")
        bad = ~sc_.stable
        ax.fill_between(ms, 0, 1, where=bad, color="0.85", transform=ax.get_xaxis_transform(),
                        step="mid", label="unstable")
        ax.axhline(0.0, color="k", lw=0.6)
        ax.axvline(1e3 * sc_.nominal_s, color="r", ls="--", lw=1, label="scenario's delay")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel(f"delay on {sc_.label.split(' -> ')[0]} (ms)")
        ax.set_xlim(ms[0], ms[-1])
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("closed-loop damping (%)")
    axes[0][0].legend(fontsize=7, loc="best")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def preflight(s: sc.Scenario) -> dict[str, Any]:
    """The predicted verdict of a scenario before ``mdof run`` starts it (poles only).

    Returns
    -------
    dict
        ``stable`` (None when the loop cannot be composed, ``reason`` then says why),
        ``spectral_radius``, ``least_decaying`` ({origin, rate_per_s}), ``small_signal``, and
        ``warning``: one line when the loop is known to be unstable, else None.
    """
    try:
        parts = make_parts(s)
        cl = compose(s, parts)
        lm = loop_modes(cl, parts)
    except MdofError as exc:  # a stale or damaged FMU of ours is named, not passed over
        return {"stable": None, "reason": str(exc), "warning": (
            f"mdof: warning: no stability prediction: {exc}"
            if isinstance(exc, Undescribed) else None)}
    origin, rate = lm.least_decaying()
    out = {"stable": lm.stable, "spectral_radius": lm.spectral_radius,
           "least_decaying": {"origin": origin, "rate_per_s": rate}, "small_signal": cl.small_signal,
           "nonlinear": cl.nonlinear, "warning": None}
    if not lm.stable:
        kind = " (small-signal)" if cl.small_signal else ""
        out["warning"] = (f"mdof: warning: {s.name} is predicted unstable{kind}: {origin} grows "
                          f"at {rate:+.3f} 1/s (spectral radius {lm.spectral_radius:.6f}); "
                          "running as asked")
    return out
