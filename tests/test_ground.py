"""Record readers, the built-in El Centro, white noise and the GroundMotion FMU."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as sig
from fmpy import simulate_fmu

from fmu_kit.units import G0
from structure_fmu.ground import (
    GroundMotionCore,
    RecordError,
    banded_white_noise,
    load_record,
    read_at2,
    read_csv,
)

OLD_HEADER = """PEER STRONG MOTION DATABASE RECORD
SYNTHETIC, TEST
ACCELERATION TIME SERIES IN UNITS OF G
NPTS=    7, DT=   .0200 SEC
   .1000000E-01   .2000000E-01  -.3000000E-01   .4000000E-01
   .5000000E-01   .0000000E+00  -.1000000E-01
"""
NEW_HEADER = """PEER NGA STRONG MOTION DATABASE RECORD
SYNTHETIC, TEST
ACCELERATION TIME SERIES IN UNITS OF G
    7    0.0200    NPTS, DT
  1.0000000E-02  2.0000000E-02 -3.0000000E-02  4.0000000E-02  5.0000000E-02
  0.0000000E+00 -1.0000000E-02
"""
VALUES = [0.01, 0.02, -0.03, 0.04, 0.05, 0.0, -0.01]


@pytest.mark.parametrize("text", [OLD_HEADER, NEW_HEADER])
@pytest.mark.parametrize("newline", ["\n", "\r\n"])
def test_at2_both_header_forms(tmp_path, text, newline):
    p = tmp_path / "rec.AT2"
    p.write_bytes(text.replace("\n", newline).encode())
    r = read_at2(p)
    np.testing.assert_allclose(r.ag, VALUES)
    np.testing.assert_allclose(r.t, 0.02 * np.arange(7))


def test_shipped_records():
    ec = load_record("elcentro")
    assert ec.t[-1] == pytest.approx(31.18) and ec.dt == pytest.approx(0.02)
    assert 0.30 < np.abs(ec.ag).max() < 0.36  # El Centro NS peak about 0.32-0.35 g
    nga = load_record("elcentro-nga")  # the PEER AT2, old header form, CRLF
    assert nga.t.size == 5372 and nga.dt == pytest.approx(0.01)


def test_csv_reader(tmp_path):
    p = tmp_path / "r.csv"
    p.write_text("time,acc (g)\n0,0\n0.01,0.1\n0.02,-0.2\n")
    r = read_csv(p)
    np.testing.assert_allclose(r.ag, [0, 0.1, -0.2])


@pytest.mark.parametrize("text, line, what", [
    ("junk\nmore junk\n 0.1 0.2\n", 1, "no 'NPTS"),
    (OLD_HEADER.replace("NPTS=    7", "NPTS=    8"), 4, "NPTS=8"),
    (OLD_HEADER.replace("-.3000000E-01", "abc"), 5, "not a number"),
    (OLD_HEADER.replace("-.3000000E-01", "NaN"), 5, "non-finite"),
])
def test_bad_at2_files_name_file_and_line(tmp_path, text, line, what):
    p = tmp_path / "bad.AT2"
    p.write_text(text)
    with pytest.raises(RecordError) as e:
        read_at2(p)
    assert f"{p}:{line}:" in str(e.value) and what in str(e.value)


@pytest.mark.parametrize("text, line, what", [
    ("time,acc\n0,0\n0.01,x\n", 3, "not a number"),
    ("time,acc\n0,0\n0.01,nan\n", 3, "non-finite"),
    ("0,0\n0.01\n", 2, "1 column, expected 2"),
    ("0,0\n0.02,1\n0.01,1\n", 3, "does not increase"),
])
def test_bad_csv_files_name_file_and_line(tmp_path, text, line, what):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(RecordError) as e:
        read_csv(p)
    assert f"{p}:{line}:" in str(e.value) and what in str(e.value)


def test_missing_record_is_clear():
    with pytest.raises(RecordError, match="no such record file"):
        load_record("/nonexistent/file.AT2")


def test_white_noise_band_rms_and_seed():
    x = banded_white_noise(1.0, 15.0, 0.5, 60.0, seed=7)
    assert np.array_equal(x, banded_white_noise(1.0, 15.0, 0.5, 60.0, seed=7))
    assert not np.array_equal(x, banded_white_noise(1.0, 15.0, 0.5, 60.0, seed=8))
    f, p = sig.welch(x, fs=1000.0, nperseg=8192)
    inside = (f >= 1.0) & (f <= 15.0)
    df = f[1] - f[0]
    assert abs(np.sqrt(p.sum() * df) / 0.5 - 1) < 0.05
    assert p[inside].sum() / p.sum() > 0.95
    # flat inside the band: the half-power edges are within 5 % of the band edges
    level = np.median(p[inside])
    above = f[p > level / 2]
    assert abs(above.min() / 1.0 - 1) < 0.05 + df and abs(above.max() / 15.0 - 1) < 0.05


def test_groundmotion_fmu_scale_and_white_noise(fmu_dir):
    res = simulate_fmu(str(fmu_dir / "GroundMotion.fmu"), stop_time=10.0, step_size=0.001,
                       output_interval=0.001, start_values={"scale": 0.25})
    ec = load_record("elcentro")
    ref = 0.25 * G0 * np.interp(res["time"], ec.t, ec.ag)
    np.testing.assert_allclose(res["ag"], ref, rtol=1e-12, atol=1e-15)
    wn = simulate_fmu(str(fmu_dir / "GroundMotion.fmu"), stop_time=60.0, step_size=0.001,
                      output_interval=0.001,
                      start_values={"record": "whitenoise", "wn_rms": 0.4, "wn_seed": 3})
    assert abs(np.sqrt(np.mean(wn["ag"] ** 2)) / 0.4 - 1) < 0.05
    core = GroundMotionCore({"record": "elcentro", "time_scale": 0.5})
    assert core.calculated()["duration"] == pytest.approx(31.18 / 2)


@pytest.mark.parametrize("args", [(0.5, 0.6, 0.5, 1.0, 1), (0.5, 5.0, 0.5, 0.01, 1, 0.1)],
                         ids=["band-between-bins", "one-sample"])
def test_white_noise_with_no_frequency_in_its_band_is_refused(args):
    """Every parameter inside its range, but no FFT bin of the record in the band (was: a
    division by zero and a NaN record, then an IndexError in the FMU)."""
    with pytest.raises(ValueError, match="no frequency of a .* lies in the band"):
        banded_white_noise(*args)
