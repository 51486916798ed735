"""Frequency-response analysis of recorded runs (the report's Figs 5-5 to 5-7, 5-15 to 5-17).

* :func:`estimate_frf`: the H1 estimate H = P_xy / P_xx (scipy.signal.csd and welch, Hann
  windows, 50 % overlap) with the coherence, from an input and an output record;
* :func:`acceleration_frfs`: the absolute acceleration FRF of each floor against the ground
  acceleration, from a :class:`~orchestrator.cosim.results.Result` of a white-noise run;
* :func:`find_peaks_in_bands`: the peak of |H| in given frequency bands (one per mode);
* :func:`loop_frf`: the exact frequency response of the frame under a delayed (and filtered)
  linear state feedback, the analytic reference the estimates are compared with;
* :func:`loop_input_frf`: the exact FRF of a scenario's composed sampled loop from a signal
  injected at a connection (e.g. the actuator's command) to any outputs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg as sla

from structure_fmu.structure import Structure

if TYPE_CHECKING:
    from orchestrator.cosim.results import Result


@dataclass(frozen=True)
class Frf:
    """A frequency response estimate."""

    f: np.ndarray  # Hz
    h: np.ndarray  # complex H(f), output per input
    coherence: np.ndarray  # magnitude-squared coherence, 0..1

    @property
    def magnitude(self) -> np.ndarray:
        return np.abs(self.h)


def estimate_frf(x: np.ndarray, y: np.ndarray, fs: float, nperseg: int | None = None,
                 detrend: str | bool = "constant") -> Frf:
    """H1 estimate of the FRF from input ``x`` to output ``y`` sampled at ``fs``.

    Parameters
    ----------
    x, y : arrays
        Input and output records of equal length.
    fs : float
        Sample rate (Hz).
    nperseg : int, optional
        Segment length (default: 1/8 of the record, at least 256): frequency resolution
        fs / nperseg.
    detrend : str or False
        Passed to scipy.signal (default: remove each segment's mean).

    Returns
    -------
    Frf
        H1 = P_xy / P_xx (unbiased by noise on the output) and the coherence
        |P_xy|^2 / (P_xx P_yy).
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"input and output must be 1-D and of equal length, got {x.shape}, "
                         f"{y.shape}")
    nperseg = nperseg or max(256, len(x) // 8)
    kw = {"fs": fs, "nperseg": nperseg, "window": "hann", "detrend": detrend}
    import scipy.signal as sig  # here, not at the top: importing it takes about 1 s

    f, pxx = sig.welch(x, **kw)
    _, pyy = sig.welch(y, **kw)
    _, pxy = sig.csd(x, y, **kw)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = pxy / pxx
        coh = np.abs(pxy) ** 2 / (pxx * pyy)
    return Frf(f, h, np.nan_to_num(coh))


def acceleration_frfs(res: Result, ground: str = "ground.ag", floors: str = "frame.a[{i}]",
                      n: int = 3, nperseg: int | None = None) -> dict[str, Frf]:
    """Absolute floor acceleration FRFs against the ground acceleration of a recorded run.

    The record must be uniformly sampled (``output_interval``); returns {floor name: Frf}.
    """
    t = res.time
    dt = np.diff(t)
    if len(t) < 16 or not np.allclose(dt, dt[0], rtol=1e-6):
        raise ValueError("acceleration_frfs needs a uniformly sampled record")
    x = res[ground]
    return {floors.format(i=i): estimate_frf(x, res[floors.format(i=i)], 1.0 / dt[0], nperseg)
            for i in range(1, n + 1)}


def find_peaks_in_bands(frf: Frf, bands: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """(frequency, |H|) of the largest |H| in each band (f_low, f_high), Hz.

    The peak frequency is refined by a parabola through the three bins around the maximum
    (log magnitude), so it is not limited to the bin spacing.
    """
    out = []
    mag = frf.magnitude
    for lo, hi in bands:
        idx = np.flatnonzero((frf.f >= lo) & (frf.f <= hi))
        if idx.size == 0:
            raise ValueError(f"no frequency bin in the band {lo}-{hi} Hz")
        k = idx[np.argmax(mag[idx])]
        f_pk, m_pk = frf.f[k], mag[k]
        if 0 < k < len(mag) - 1 and mag[k - 1] > 0 and mag[k + 1] > 0:
            a, b, c = np.log(mag[k - 1:k + 2])
            den = a - 2 * b + c
            if den < 0:
                p = 0.5 * (a - c) / den
                f_pk = frf.f[k] + p * (frf.f[1] - frf.f[0])
                m_pk = float(np.exp(b - 0.25 * (a - c) * p))
        out.append((float(f_pk), float(m_pk)))
    return out


def loop_frf(s: Structure, f_hz: np.ndarray, gain: np.ndarray | None = None, delay: float = 0.0,
             filter_tf: tuple[np.ndarray, np.ndarray] | None = None,
             b: np.ndarray | None = None) -> np.ndarray:
    """Exact absolute-acceleration FRFs (n x len(f)) of the frame under delayed feedback.

    The continuous plant z' = A z + B F + w ag (eq. 2-1), the command c = -G z delayed by
    ``delay`` (e^{-s tau}) and filtered by the analog filter ``filter_tf`` = (num, den) if
    given, the floor force F = b c (default: the tendon, b = [4 kc cos(alpha), 0, 0]).
    Output: absolute acceleration M^-1 (F - C v - K x) per unit ground acceleration.
    ``gain`` None gives the uncontrolled frame.
    """
    a, bf, w = s.state_space
    n = s.n
    if b is None:
        b = np.zeros(n)
        b[0] = s.tendon_gain
    g = np.zeros((1, 2 * n)) if gain is None else np.atleast_2d(gain)
    bu = bf @ b  # state input per unit command
    minv = np.linalg.inv(s.M)
    c_acc = np.hstack([-minv @ s.K, -minv @ s.C])
    out = np.empty((n, len(np.atleast_1d(f_hz))), dtype=complex)
    for j, f in enumerate(np.atleast_1d(f_hz)):
        sj = 2j * np.pi * f
        loop = np.exp(-sj * delay)
        if filter_tf is not None:
            loop *= np.polyval(filter_tf[0], sj) / np.polyval(filter_tf[1], sj)
        k = loop * g  # c = -k z
        z = np.linalg.solve(sj * np.eye(2 * n) - a + np.outer(bu, k[0]), w)
        c = -(k @ z)[0]
        out[:, j] = c_acc @ z + minv @ b * c
    return out


def loop_input_frf(scenario: str, sets: list[str], cut: str, outputs: list[str],
                   f_hz: np.ndarray) -> dict[str, np.ndarray]:
    """Exact frequency responses of a scenario's composed discrete loop (``mdof analyze``'s
    engine) from the signal injected at connection ``cut`` (the loop broken there, the
    connection's delay kept) to each of ``outputs`` ("comp.var"), at ``f_hz`` (Hz):
    H(e^(j w h)) of the sampled system (single-rate loops).
    """
    from orchestrator.analysis.closed_loop import compose, make_parts
    from orchestrator.cosim import scenario as sc

    s = sc.load(scenario, sets)
    cl = compose(s, make_parts(s), cut=cut)
    if cl.period != 1:
        raise ValueError(f"{scenario}: loop_input_frf needs a single-rate loop")
    a, b, c, d = cl.phases[0]
    i = cl.inputs.index(f"break:{cut}")
    rows = [cl.outputs.index(o) for o in outputs]
    t, q = sla.schur(a.astype(complex), output="complex")  # one triangular solve per frequency
    qb, cq = q.conj().T @ b[:, i], c[rows] @ q
    eye = np.eye(len(a))
    z = np.exp(2j * np.pi * np.asarray(f_hz, dtype=float) * cl.h)
    h = np.array([cq @ sla.solve_triangular(zk * eye - t, qb) for zk in z]).T
    h = h + d[rows, i][:, None]
    return {o: h[k] for k, o in enumerate(outputs)}
