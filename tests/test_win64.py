"""The native runtime on LP64 (linux64) and LLP64 (win64, where long is 32 bits), and the
platforms it names (docs/native.md, "Platforms and win64"):

* every translation unit of the runtime (FMI 2, FMI 3 and Model Exchange) compiles with the
  build's strict flags under gcc and x86_64-w64-mingw32-gcc;
* a failing mingw first on PATH: ``mdof build --native`` still writes the linux64 FMUs, exits
  0 and says so, naming win64 and the compiler's first error line; a working one adds win64;
* this machine's binaries are labelled by its architecture (one function, ``host_target``);
* integers in a description file beyond 32 bits, and value references beyond 2^31, get the
  same answer on linux64 and under wine.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import zipfile
import zlib
from pathlib import Path

import fmpy
import pytest

from orchestrator.errors import MdofError
from orchestrator.export import description_file, native, native_me
from orchestrator.export.models import all_cores

from .test_native import HOST_SRC, WINE, _host_args

HEADERS = native.fmi_headers()
HAS_GCC = shutil.which("gcc") is not None
HAS_MINGW = shutil.which(native.MINGW) is not None
STRICT = {"-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror"}
CORES = {c.MODEL: c for c in all_cores()}
needs_wine = pytest.mark.skipif(not (HAS_GCC and HAS_MINGW and WINE),
                                reason="needs gcc, x86_64-w64-mingw32-gcc and wine (apt-get "
                                       "install gcc-mingw-w64-x86-64 wine)")


def _units() -> dict[str, dict[str, bytes]]:
    """Every translation unit of the native runtime -> its sources (ME: a model's data)."""
    out = {m: {**native._runtime_sources(), m: (native.SOURCES / m).read_bytes()}
           for m in ("fmi2.c", "fmi3.c")}
    core = CORES["Frame"]
    for v in (2, 3):
        out[f"me_fmi{v}.c"] = native_me.me_sources(core, native_me.continuous_of(core), v)[0]
    return out


@pytest.mark.parametrize("target", ["host", "win64"])
@pytest.mark.parametrize("unit", ["fmi2.c", "fmi3.c", "me_fmi2.c", "me_fmi3.c"])
def test_every_unit_compiles_strictly(unit, target, tmp_path):
    """The build's own flags (strict C99, every warning an error) under gcc and mingw: no
    diagnostic at all."""
    cc = "gcc" if target == "host" else native.MINGW
    if shutil.which(cc) is None:
        pytest.skip(f"no {cc}")
    t = native.host_target() if target == "host" else native.WIN64
    flags = native.target_flags(t)
    assert STRICT <= set(flags) and "-ffp-contract=off" in flags
    for name, data in _units()[unit].items():
        (tmp_path / name).write_bytes(data)
    p = subprocess.run([cc, *flags, "-I", str(HEADERS), "-o", f"lib{t.ext}", unit, "-lm"],
                       cwd=tmp_path, capture_output=True, text=True)
    assert p.returncode == 0 and p.stderr == "", p.stderr


# -- a failing cross compiler --------------------------------------------------------------
STUB_ERROR = "mdof_data.c:77:39: error: the stub compiler refuses"


def _build(dest: Path, path: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PATH": path}
    return subprocess.run([sys.executable, "-m", "orchestrator", "build", "--native", "Delay",
                           "--dest", str(dest)], capture_output=True, text=True, env=env,
                          timeout=600)


def _members(fmu: Path) -> set[str]:
    return {n for n in zipfile.ZipFile(fmu).namelist() if n.startswith("binaries/")}


@pytest.mark.skipif(not HAS_GCC, reason="no gcc")
def test_failing_mingw_leaves_win64_out_and_says_so(tmp_path):
    stub = tmp_path / "stub"
    stub.mkdir()
    (stub / native.MINGW).write_text(
        "#!/bin/sh\necho 'In file included from fmi2.c:17:' >&2\n"
        f"echo '{STUB_ERROR}' >&2\necho 'cc1: all warnings being treated as errors' >&2\n"
        "exit 1\n")
    (stub / native.MINGW).chmod(0o755)
    dest = tmp_path / "out"
    p = _build(dest, f"{stub}{os.pathsep}{os.environ['PATH']}")
    assert p.returncode == 0, p.stderr
    warn = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(warn) == 1 and re.fullmatch(  # one line (fmi2.c or fmi3.c: compiled in parallel)
        re.escape(f"mdof: warning: win64: {native.MINGW} failed on ") + r"fmi[23]\.c"
        + re.escape(f": {STUB_ERROR}; the FMUs are written with their linux64 binaries only"),
        warn[0]), p.stderr
    assert "(linux64 binaries only: the win64 compile failed, warning above)" in p.stdout
    assert _members(dest / "Delay.fmu") == {"binaries/linux64/Delay.so"}
    assert _members(dest / "fmi3" / "Delay.fmu") == {"binaries/x86_64-linux/Delay.so"}
    if not HAS_MINGW:
        return
    # the real mingw: the same export gains its win64 binaries, and nothing is warned
    p = _build(dest, os.environ["PATH"])
    assert p.returncode == 0 and "warning" not in p.stderr, p.stderr
    assert _members(dest / "Delay.fmu") == {"binaries/linux64/Delay.so",
                                            "binaries/win64/Delay.dll"}
    assert _members(dest / "fmi3" / "Delay.fmu") == {"binaries/x86_64-linux/Delay.so",
                                                     "binaries/x86_64-windows/Delay.dll"}


# -- platform names --------------------------------------------------------------------------
@pytest.mark.parametrize(("machine", "fmi2", "fmi3"), [
    ("x86_64", "linux64", "x86_64-linux"),
    ("AMD64", "linux64", "x86_64-linux"),
    ("aarch64", "aarch64-linux", "aarch64-linux"),  # FMI 2.0.4: linux64 is 64-bit x86 only
    ("arm64", "aarch64-linux", "aarch64-linux"),
    ("riscv64", "riscv64-linux", "riscv64-linux"),
])
def test_host_target_names_the_architecture(monkeypatch, machine, fmi2, fmi3):
    monkeypatch.setattr(native.platform, "machine", lambda: machine)
    t = native.host_target()
    assert (t.fmi2, t.fmi3, t.ext, t.cross) == (fmi2, fmi3, ".so", False)
    assert (t.folder(2), t.folder(3)) == (fmi2, fmi3)


@pytest.mark.parametrize("machine", ["ppc64le", "i686", "armv7l", ""])
def test_host_target_refuses_an_unnamed_architecture(monkeypatch, machine):
    monkeypatch.setattr(native.platform, "machine", lambda: machine)
    with pytest.raises(MdofError) as e:
        native.host_target()
    msg = str(e.value)
    assert "\n" not in msg and "no FMI platform name" in msg and (machine or "unknown") in msg


# -- the same answer under wine --------------------------------------------------------------
@pytest.fixture(scope="module")
def wine_hosts(tmp_path_factory):
    """(linux host, win64 host under wine, environment) for tests/c_host/native_host.c."""
    d = tmp_path_factory.mktemp("hosts")
    lin, exe = d / "native_host", d / "native_host.exe"
    subprocess.run(["gcc", "-O1", "-o", str(lin), str(HOST_SRC), "-I", str(HEADERS), "-ldl",
                    "-lm"], check=True)
    subprocess.run([native.MINGW, "-O1", "-o", str(exe), str(HOST_SRC), "-I", str(HEADERS)],
                   check=True)
    env = {**os.environ, "WINEDEBUG": "-all", "WINEPREFIX": str(d / "wineprefix")}
    return lin, exe, env


def _with_crc(text: str) -> str:
    """``text`` with its closing checksum recomputed (CRC-32 up to ``end``)."""
    body = text[:text.rindex("end ")]
    return f"{body}end {zlib.crc32(body.encode()):08x}\n"


def _answer(cmd: list[str], env: dict | None) -> tuple[int, str]:
    """(exit code, the runtime's message about the description, path left out)."""
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    said = re.findall(r"description\.txt: (.*)", p.stderr)
    return p.returncode, said[0].strip() if said else ""


FORMAT = "line 1: format: {} is outside 0 .. 1000000"
COUNT = "line 6: count: {} is outside 0 .. 100000000"
BLOCK = "line 7: block field: {} is outside 0 .. 100000000"
CASES = [  # (what is edited, the value written, the answer)
    ("format", "2147483648", FORMAT.format("2147483648")),
    ("format", "100000000000", FORMAT.format("100000000000")),
    ("format", "-2147483649", FORMAT.format("-2147483649")),
    ("format", "99999999999999999999999", FORMAT.format("99999999999999999999999")),
    ("count", "2147483648", COUNT.format("2147483648")),
    ("count", "100000000000", COUNT.format("100000000000")),
    ("block", "4294967297", BLOCK.format("4294967297")),  # 2^32 + 1: 1 if it wrapped
    # the current format with leading zeros: accepted, the FMU runs
    ("format", f"{description_file.FORMAT:019d}", ""),
]


def _edit(text: str, where: str, value: str) -> str:
    lines = text.split("\n")
    if where == "format":
        lines[0] = f"mdof-description {value}"
    else:
        i, j = (5, 1) if where == "count" else (6, 2)  # the block count / a block's n_in
        words = lines[i].split(" ")
        words[j] = value
        lines[i] = " ".join(words)
    return _with_crc("\n".join(lines))


@needs_wine
def test_integers_beyond_32_bits_get_the_same_answer_on_linux64_and_win64(wine_hosts,
                                                                          tmp_path):
    lin, exe, env = wine_hosts
    native.build_all_native(tmp_path / "fmus", only=["Delay"])
    fmu = tmp_path / "fmus" / "Delay.fmu"
    for k, (where, value, want) in enumerate(CASES):
        got = []
        for plat, cmd in (("linux", [str(lin)]), ("win", [WINE, str(exe)])):
            args = _host_args(fmu, tmp_path / f"{plat}{k}", plat)
            desc = tmp_path / f"{plat}{k}" / "resources" / "description.txt"
            desc.write_text(_edit(desc.read_text(), where, value))
            got.append(_answer([*cmd, "10", "0.001", *args], env if plat == "win" else None))
        assert got[0] == got[1], (where, value, got)
        assert got[0][1] == want and (got[0][0] == 0) == (want == ""), (where, value, got)


@needs_wine
def test_me_value_references_beyond_2_31_are_refused_on_win64(wine_hosts, tmp_path):
    """A 32-bit long turned vr >= 2^31 into a negative index: a state, written out of bounds."""
    host = Path(__file__).parent / "c_host" / "me_vr_host.c"
    lin, exe = tmp_path / "me_vr_host", tmp_path / "me_vr_host.exe"
    subprocess.run(["gcc", "-O1", "-o", str(lin), str(host), "-I", str(HEADERS), "-ldl"],
                   check=True)
    subprocess.run([native.MINGW, "-O1", "-o", str(exe), str(host), "-I", str(HEADERS)],
                   check=True)
    f2, _ = native_me.build_me(CORES["Butterworth"], dest=tmp_path / "me")
    md = fmpy.read_model_description(str(f2))
    d = Path(fmpy.extract(str(f2), unzipdir=str(tmp_path / "x")))
    vrs = ["0", "2147483648", "2147483649", "4294967295"]
    env = wine_hosts[2]
    out = []
    for cmd, lib, e in (([str(lin)], "linux64/Butterworth.so", None),
                        ([WINE, str(exe)], "win64/Butterworth.dll", env)):
        p = subprocess.run([*cmd, str(d / "binaries" / lib), md.guid, *vrs],
                           capture_output=True, text=True, env=e, timeout=300)
        out.append((p.returncode, p.stdout.split("\n")))
    assert out[0] == out[1], out
    assert out[0] == (0, ["0 set 0 get 0", "2147483648 set 3 get 3", "2147483649 set 3 get 3",
                          "4294967295 set 3 get 3", ""]), out
