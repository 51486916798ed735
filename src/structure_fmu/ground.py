"""Ground motion: PEER .AT2 and CSV records, the built-in El Centro 1940 NS, banded white noise.

The report (Section 5.2) drives the table with the El Centro NS record scaled to 25 % and with
banded white noise. Records are in g; the FMU output is m/s^2 (g0 = 9.80665 m/s^2).

Optionally (``table_order`` > 0) the shaking table's limited tracking bandwidth: an analog
Butterworth low-pass of that order and cutoff applied to the piecewise-linear signal, computed
exactly at the signal's own sample instants (:func:`table_motion`); the output reads that
filtered table by the same linear interpolation.
"""

from __future__ import annotations

import math
import re
import stat
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import scipy.linalg as sla

from fmu_kit.description import Description, Table
from fmu_kit.ports import Core, Port
from fmu_kit.units import G0

from .butterworth import analog_ss

BUILTIN = {"elcentro": "elcentro_1940_ns.csv", "elcentro-nga": "RSN6_IMPVALL_I-ELC180.AT2"}
#: data files (relative to this package) an FMU of a core importing this module carries
PACKAGE_DATA = ("data/elcentro_1940_ns.csv", "data/RSN6_IMPVALL_I-ELC180.AT2")
WHITE_NOISE = "whitenoise"
#: the largest record file read: orchestrator.files.MAX_BYTES (this package cannot import it;
#: tests/test_user_files.py keeps them equal)
MAX_RECORD_BYTES = 64 * 2**20


class RecordError(ValueError):
    """A record file that cannot be read; the message names the file and the line."""


@dataclass(frozen=True)
class Record:
    """A ground-acceleration record, uniformly or non-uniformly sampled."""

    name: str
    t: np.ndarray  # s
    ag: np.ndarray  # g

    @property
    def dt(self) -> float:
        return float(np.median(np.diff(self.t)))

    @property
    def duration(self) -> float:
        return float(self.t[-1])


_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eEdD][-+]?\d+)?"
_OLD_HDR = re.compile(rf"NPTS\s*=\s*(\d+)\s*,\s*DT\s*=\s*({_NUM})", re.I)
_NEW_HDR = re.compile(rf"^\s*(\d+)\s+({_NUM})\s+NPTS\s*,\s*DT", re.I)


def _number(text: str, where: str) -> float:
    try:
        v = float(text.replace("D", "E").replace("d", "e"))
    except ValueError:
        raise RecordError(f"{where}: not a number: {text!r}") from None
    if not math.isfinite(v):
        raise RecordError(f"{where}: non-finite value {text!r}")
    return v


def _text(path: Path) -> str:
    """A record file's UTF-8 text, a byte-order mark dropped; RecordError if it is not UTF-8,
    cannot be read, is not a regular file or has more than :data:`MAX_RECORD_BYTES` (checked
    before it is read)."""
    try:
        st = path.stat()
        if not stat.S_ISREG(st.st_mode):
            raise RecordError(f"{path}: not a regular file (a pipe or a device is not read)")
        if st.st_size > MAX_RECORD_BYTES:
            raise RecordError(f"{path}: {st.st_size} bytes, more than the {MAX_RECORD_BYTES} "
                              "bytes a record file may have")
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise RecordError(f"{path}: not UTF-8 text (byte {exc.start}); save the file as "
                          "UTF-8") from None
    except OSError as exc:
        raise RecordError(f"{path}: cannot read: {exc.strerror}") from None
    return text.removeprefix("\ufeff")


def read_at2(path: str | Path) -> Record:
    """Read a PEER .AT2 file (old ``NPTS= n, DT= dt SEC`` or NGA-West2 ``n dt NPTS, DT``).

    Raises
    ------
    RecordError
        Missing header, a count that differs from NPTS, a non-numeric or non-finite value.
    """
    path = Path(path)
    lines = _text(path).splitlines()  # LF or CRLF
    for i, line in enumerate(lines[:6]):
        m = _OLD_HDR.search(line) or _NEW_HDR.search(line)
        if m:
            npts, dt = int(m.group(1)), _number(m.group(2), f"{path}:{i + 1}")
            break
    else:
        raise RecordError(f"{path}:1: no 'NPTS=.., DT=..' or 'n dt NPTS, DT' header "
                          "in the first 6 lines")
    if dt <= 0:
        raise RecordError(f"{path}:{i + 1}: DT must be positive, got {dt}")
    values: list[float] = []
    for j, line in enumerate(lines[i + 1:], start=i + 2):
        values.extend(_number(tok, f"{path}:{j}") for tok in line.split())
    if len(values) != npts:
        raise RecordError(f"{path}:{i + 1}: header says NPTS={npts} but the file holds "
                          f"{len(values)} values")
    return Record(path.name, dt * np.arange(npts), np.array(values))


def read_csv(path: str | Path) -> Record:
    """Read a two-column CSV record: time (s), acceleration (g); an optional header line."""
    path = Path(path)
    t: list[float] = []
    a: list[float] = []
    for j, line in enumerate(_text(path).splitlines(), start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        cols = [c.strip() for c in line.split(",")]
        if j == 1 and not re.fullmatch(_NUM, cols[0]):
            continue  # header
        if len(cols) != 2:
            raise RecordError(f"{path}:{j}: {len(cols)} column{'s' * (len(cols) != 1)}, "
                              "expected 2 (time s, acceleration g)")
        t.append(_number(cols[0], f"{path}:{j}"))
        a.append(_number(cols[1], f"{path}:{j}"))
        if len(t) > 1 and t[-1] <= t[-2]:
            raise RecordError(f"{path}:{j}: time {t[-1]} does not increase")
    if len(t) < 2:
        raise RecordError(f"{path}:1: fewer than 2 samples")
    return Record(path.name, np.array(t), np.array(a))


def _read_builtin(name: str) -> Record:
    # this module's own package: an FMU carries it under another name (docs/hosts.md)
    ref = resources.files(__package__) / "data" / BUILTIN[name]
    with resources.as_file(ref) as p:
        rec = read_at2(p) if p.suffix == ".AT2" else read_csv(p)
    return Record(name, rec.t, rec.ag)


# Read at import: an FMU's extracted resources folder (where this module may have been imported
# from) can be deleted by the host while the module stays loaded.
_BUILTIN_RECORDS = {name: _read_builtin(name) for name in BUILTIN}


def load_record(name_or_path: str) -> Record:
    """A built-in record by name (``elcentro``) or a .AT2 / .csv file path."""
    if name_or_path in _BUILTIN_RECORDS:
        return _BUILTIN_RECORDS[name_or_path]
    path = Path(name_or_path)
    if not path.is_file():
        raise RecordError(f"{name_or_path}: no such record file (built-in names: "
                          f"{', '.join([*BUILTIN, WHITE_NOISE])})")
    if path.suffix.lower() == ".at2":
        return read_at2(path)
    return read_csv(path)


def banded_white_noise(f_low: float, f_high: float, rms: float, duration: float, seed: int,
                       dt: float = 0.001) -> np.ndarray:
    """Gaussian noise band-limited to [f_low, f_high] Hz by an FFT mask, scaled to ``rms``.

    Bit-for-bit reproducible from ``seed`` (numpy's PCG64 default generator).
    """
    if not duration > 0:
        raise ValueError(f"white noise duration (wn_duration) must be > 0 s, got {duration}")
    if not dt > 0:
        raise ValueError(f"white noise sample interval (wn_dt) must be > 0 s, got {dt}")
    if not rms >= 0:
        raise ValueError(f"white noise rms (wn_rms) must be >= 0, got {rms}")
    if not 0 <= f_low < f_high:
        raise ValueError(f"white noise band must satisfy 0 <= f_low < f_high, got "
                         f"{f_low}, {f_high}")
    if f_high > 0.5 / dt:
        raise ValueError(f"white noise f_high={f_high} Hz is above the Nyquist frequency "
                         f"{0.5 / dt} Hz of dt={dt}")
    n = int(round(duration / dt)) + 1
    x = np.random.default_rng(seed).standard_normal(n)
    spec = np.fft.rfft(x)
    f = np.fft.rfftfreq(n, dt)
    spec[(f < f_low) | (f > f_high)] = 0.0
    y = np.fft.irfft(spec, n)
    power = float(np.mean(y**2))
    if not power > 0:  # was: a division by zero, then a NaN record (or one of one sample)
        raise ValueError(f"white noise: no frequency of a {duration:g} s record sampled every "
                         f"{dt:g} s (steps of {1 / (n * dt):g} Hz) lies in the band "
                         f"[{f_low:g}, {f_high:g}] Hz: lengthen wn_duration or widen the band")
    return y * (rms / math.sqrt(power))


TABLE_MAX_ORDER = 10
#: the highest frequency (Hz) a ground motion or a table filter is given at: the Nyquist
#: frequency of a 1 ms record (docs/models.md, "Ranges")
F_MAX = 500.0
#: a random seed is an FMI 2 Integer (int32) >= 0 (numpy refuses a negative one)
SEED_MAX = 2**31 - 1
TABLE_CUTOFF_DEFAULT = 20.0  # Hz; not from the report, which gives no table bandwidth


def table_motion(t: np.ndarray, a: np.ndarray, order: int, cutoff_hz: float) -> np.ndarray:
    """The analog Butterworth low-pass of ``order`` and ``cutoff_hz`` driven by the
    piecewise-linear signal through (t_k, a_k), at the instants t_k, from rest at t_0.

    Exact for that input (first-order hold): on [t_k, t_(k+1)] with step d the input is
    a_k + (a_(k+1) - a_k) s / d, and one matrix exponential of the augmented system
    [[A d, B d, 0], [0, 0, 1], [0, 0, 0]] (state [x, u, u_(k+1) - u_k], tau = s / d) gives
    x_(k+1) = Phi x_k + (G0 - G1) a_k + G1 a_(k+1), computed once per distinct step. The
    filter is the prototype of cutoff 1 rad/s with its time scaled by w_c = 2 pi cutoff
    (A = w_c A_1, B = w_c B_1), which keeps the state space well scaled at any cutoff.
    """
    an, bn, cn, dn = analog_ss(int(order), 1.0 / (2.0 * np.pi))
    wc = 2.0 * np.pi * float(cutoff_hz)
    a_c, b_c, c_c = wc * an, wc * bn[:, 0], cn[0]
    d_c = float(np.ravel(dn)[0])
    n = a_c.shape[0]
    steps, which = np.unique(np.diff(t), return_inverse=True)
    maps = []
    for d in steps:
        aug = np.zeros((n + 2, n + 2))
        aug[:n, :n] = a_c * d
        aug[:n, n] = b_c * d
        aug[n, n + 1] = 1.0
        e = sla.expm(aug)
        maps.append((e[:n, :n], e[:n, n] - e[:n, n + 1], e[:n, n + 1]))
    x = np.zeros(n)
    y = np.empty(len(a))
    y[0] = d_c * a[0]
    for k in range(len(a) - 1):
        phi, g_now, g_next = maps[which[k]]
        x = phi @ x + g_now * a[k] + g_next * a[k + 1]
        y[k + 1] = c_c @ x + d_c * a[k + 1]
    return y


class GroundMotionCore(Core):
    """Ground acceleration from a record or from banded white noise."""

    MODEL = "GroundMotion"
    DESCRIPTION = "Ground acceleration: El Centro 1940 NS, PEER .AT2 / CSV file, or white noise"
    DEFAULT_EXPERIMENT = (0.0, 31.18, 0.001)

    @classmethod
    def ports(cls) -> list[Port]:
        return [
            Port("record", "parameter", "", "Built-in record name (elcentro), 'whitenoise', or "
                 "the path of a PEER .AT2 or two-column CSV file (time s, acceleration g)",
                 "elcentro", type="String"),
            Port("scale", "parameter", "1", "Amplitude scale factor (0.25 in the report)", 1.0,
                 min=-10.0, max=10.0),
            Port("time_scale", "parameter", "1", "Time scale factor of the record's time axis", 1.0,
                 min=0.01, max=100.0),
            Port("wn_f_low", "parameter", "Hz", "White noise: lower band edge", 0.5, min=0.0,
                 max=F_MAX),
            Port("wn_f_high", "parameter", "Hz", "White noise: upper band edge", 20.0, min=0.01,
                 max=F_MAX),
            Port("wn_rms", "parameter", "m/s2", "White noise: rms acceleration (before scale)",
                 0.5, min=0.0, max=100.0),
            Port("wn_duration", "parameter", "s", "White noise: duration", 60.0, min=0.01,
                 max=600.0),
            Port("wn_seed", "parameter", "", "White noise: random seed", 1, type="Integer",
                 min=0, max=SEED_MAX),
            Port("wn_dt", "parameter", "s", "White noise: sample interval", 0.001, min=1e-4,
                 max=0.1),
            Port("ag", "output", "m/s2", "Ground acceleration"),
            Port("duration", "calculatedParameter", "s", "Duration of the excitation", 0.0),
            Port("table_order", "parameter", "", "Shaking table tracking: order of the analog "
                 "Butterworth low-pass applied to the signal (0: off, the signal itself; at "
                 f"most {TABLE_MAX_ORDER})", 0, type="Integer", min=0, max=TABLE_MAX_ORDER),
            Port("table_cutoff", "parameter", "Hz", "Shaking table tracking: cutoff (-3 dB) of "
                 "that low-pass (used when table_order > 0)", TABLE_CUTOFF_DEFAULT, min=0.1,
                 max=F_MAX),
        ]

    def setup(self) -> None:
        p = self.params
        ts = float(p["time_scale"])
        if ts <= 0:
            raise ValueError(f"time_scale must be positive, got {ts}")
        if p["record"] == WHITE_NOISE:
            acc = banded_white_noise(float(p["wn_f_low"]), float(p["wn_f_high"]),
                                     float(p["wn_rms"]), float(p["wn_duration"]),
                                     int(p["wn_seed"]), float(p["wn_dt"]))
            t = float(p["wn_dt"]) * np.arange(acc.size)
        else:
            rec = load_record(str(p["record"]))
            t, acc = rec.t, rec.ag * G0
        self._t_raw, self._a_raw = t, acc
        self._t = t * ts
        self._a = acc * float(p["scale"])
        order, cutoff = p["table_order"], float(p["table_cutoff"])
        if isinstance(order, bool) or int(order) != order or not 0 <= order <= TABLE_MAX_ORDER:
            raise ValueError(f"table_order = {order!r}: must be an integer 0 <= table_order <= "
                             f"{TABLE_MAX_ORDER} (0: no table filter)")
        if int(order) > 0:
            if not (math.isfinite(cutoff) and cutoff > 0):
                raise ValueError(f"table_cutoff = {cutoff!r}: must be > 0 Hz when "
                                 "table_order > 0")
            self._a = table_motion(self._t, self._a, int(order), cutoff)
        elif cutoff != TABLE_CUTOFF_DEFAULT:
            raise ValueError(f"table_cutoff = {cutoff!r} has no effect with table_order = 0 "
                             "(no table filter): also set table_order > 0")
        self._tl, self._al = self._t.tolist(), self._a.tolist()
        self._i = 0  # segment of the last query (queries move forward in time)

    def value(self, t: float) -> float:
        """Ground acceleration (m/s^2) at time ``t``, linear between samples, 0 outside."""
        tl, al = self._tl, self._al
        if not tl[0] <= t <= tl[-1]:
            return 0.0
        i = self._i
        if not tl[i] <= t:
            i = 0
        while tl[i + 1] < t:
            i += 1
        self._i = i
        if t == tl[i + 1]:
            return al[i + 1]
        w = (t - tl[i]) / (tl[i + 1] - tl[i])
        return al[i] + w * (al[i + 1] - al[i])

    def outputs(self, u: np.ndarray) -> np.ndarray:
        return np.array([self.value(self.t)])

    def advance(self, t: float, h: float, u: np.ndarray) -> None:
        pass

    def describe(self, h: float, stop: float | None = None) -> Description:
        """One Table: the record (or the white noise drawn from its seed and band, its rms
        included) in m/s^2, with ``scale`` and ``time_scale`` as the Table's scales; with the
        table filter (``table_order`` > 0) the filtered signal itself, scales baked."""
        p = self.params
        if int(p["table_order"]) > 0:  # the table's tracking filter: scale and time enter it
            tab = Table("record", "ag", self._t, self._a)
            return Description(self.MODEL, h, self.t, [], ["ag"], [tab])
        tab = Table("record", "ag", self._t_raw, self._a_raw, float(p["scale"]),
                    float(p["time_scale"]))
        return Description(self.MODEL, h, self.t, [], ["ag"], [tab],
                           {"scale": "record.scale", "time_scale": "record.time_scale"})

    def calculated(self) -> dict[str, float]:
        return {"duration": float(self._t[-1])}
