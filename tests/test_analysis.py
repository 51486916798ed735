"""orchestrator.analysis.frf on systems whose frequency response is known exactly."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as sig

from orchestrator.analysis import frf as an
from structure_fmu.structure import Structure

FS = 200.0


def _resonator(f0: float, zeta: float) -> tuple[np.ndarray, np.ndarray]:
    """A digital resonator (bilinear SDOF at f0, prewarped): its freqz is the reference."""
    w0 = 2 * np.pi * f0
    return sig.bilinear_zpk([], [-zeta * w0 + 1j * w0 * np.sqrt(1 - zeta**2),
                                 -zeta * w0 - 1j * w0 * np.sqrt(1 - zeta**2)], w0**2, FS)


def test_h1_estimate_matches_a_known_filter_and_ignores_output_noise():
    z, p, k = _resonator(5.0, 0.05)
    b, a = sig.zpk2tf(z, p, k)
    rng = np.random.default_rng(0)
    x = rng.standard_normal(2**16)
    y = sig.lfilter(b, a, x)
    y_noisy = y + 0.5 * np.std(y) * rng.standard_normal(len(y))  # uncorrelated output noise
    for out, (lo, hi) in ((y, (1, 40)), (y_noisy, (2, 8))):  # noisy: where the signal is
        frf = an.estimate_frf(x, out, FS, nperseg=1024)
        _, h_exact = sig.freqz(b, a, worN=frf.f, fs=FS)
        band = (frf.f > lo) & (frf.f < hi)
        err = np.abs(frf.h[band] - h_exact[band]) / np.abs(h_exact[band])
        assert np.median(err) < 0.05
        # phase too: the estimate is complex
        assert np.median(np.abs(np.angle(frf.h[band] / h_exact[band]))) < 0.05
    band = (frf.f > 1) & (frf.f < 40)
    assert np.median(an.estimate_frf(x, y, FS, nperseg=1024).coherence[band]) > 0.99
    assert np.median(an.estimate_frf(x, y_noisy, FS, nperseg=1024).coherence[band]) < 0.9


def test_peak_finder_locates_resonances_between_bins():
    f = np.arange(0, 20, 0.1)
    zeta = 0.1
    for f0 in (2.27, 6.93, 11.55):
        h = 1 / (1 - (f / f0) ** 2 + 2j * zeta * f / f0)
        (fp, mp), = an.find_peaks_in_bands(an.Frf(f, h, np.ones_like(f)), [(f0 - 1, f0 + 1)])
        f_true = f0 * np.sqrt(1 - 2 * zeta**2)  # peak of |H| of an SDOF
        assert abs(fp - f_true) < 0.02  # a fifth of the bin spacing
        assert mp == pytest.approx(1 / (2 * zeta * np.sqrt(1 - zeta**2)), rel=0.05)


def test_loop_frf_of_the_uncontrolled_frame_equals_its_transfer_function():
    """loop_frf with no gain = the absolute-acceleration FRF of eq. 2-1, via scipy's ss2tf."""
    s = Structure()
    a, _, w = s.state_space
    minv = np.linalg.inv(s.M)
    c = np.hstack([-minv @ s.K, -minv @ s.C])
    f = np.linspace(0.5, 20, 300)
    h = an.loop_frf(s, f)
    for i in range(3):
        num, den = sig.ss2tf(a, w[:, None], c[i:i + 1], np.zeros((1, 1)))
        _, ref = sig.freqs(num[0], den, 2 * np.pi * f)
        np.testing.assert_allclose(h[i], ref, rtol=1e-6)


def test_frf_of_a_simulated_frame_matches_loop_frf():
    """White noise through the frame's exact ZOH recursion, estimated, against loop_frf."""
    s = Structure()
    h = 1 / FS
    ad, bd = s.discrete(h)
    rng = np.random.default_rng(1)
    ag = sig.lfilter(*sig.butter(4, 20, fs=FS), rng.standard_normal(2**15))
    z = np.zeros(6)
    acc = np.empty((len(ag), 3))
    minv = np.linalg.inv(s.M)
    c = np.hstack([-minv @ s.K, -minv @ s.C])
    for k, u in enumerate(ag):
        acc[k] = c @ z
        z = ad @ z + bd[:, 0] * u
    for i in range(3):
        frf = an.estimate_frf(ag, acc[:, i], FS, nperseg=4096)
        band = (frf.f > 1) & (frf.f < 15) & (frf.coherence > 0.95)
        ref = an.loop_frf(s, frf.f[band])[i] * np.exp(-1j * np.pi * frf.f[band] / FS)  # ZOH: h/2
        err = np.abs(frf.h[band] - ref) / np.abs(ref)
        assert np.median(err) < 0.03
