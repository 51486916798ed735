"""The linux FMU binary for hosts without Python: a C shim in front of pythonfmu's library.

``mdof build`` compiles ``c/fmi2_shim.c`` once (cached by the hash of its sources, flags and
headers) and installs it as ``binaries/linux64/<model>.so``; pythonfmu's own library goes next to
it as ``binaries/linux64/libpythonfmu-export.so``, and ``resources/mdof_python.txt`` names the
Python the FMU needs (version, libpython, the build environment's python). ``mdof build3`` does
the same with ``c/fmi3_shim.c`` and pythonfmu3: ``binaries/x86_64-linux/<model>.so`` and
``binaries/x86_64-linux/libpythonfmu3-export.so``. Both shims share ``c/python_embed.h``. How
the shims work and why: ``docs/hosts.md``, ``docs/fmi3.md``.

Without a C compiler, Python headers or a shared libpython, the build falls back to pythonfmu's
binary alone (the FMU then runs in Python hosts only) and says so.
"""

from __future__ import annotations

import functools
import importlib.metadata
import platform
import sys
import sysconfig
from dataclasses import dataclass
from pathlib import Path

import fmpy

from orchestrator import ccompile
from orchestrator.errors import MdofError

C_DIR = Path(__file__).resolve().parent / "c"
#: the shim's source per FMI major version
SOURCES = {2: C_DIR / "fmi2_shim.c", 3: C_DIR / "fmi3_shim.c"}
SOURCE = SOURCES[2]
COMMON = C_DIR / "python_embed.h"
#: pythonfmu's (FMI 2) and pythonfmu3's (FMI 3) library, next to the shim in the FMU
PYTHONFMU_LIB = "libpythonfmu-export.so"
PYTHONFMU3_LIB = "libpythonfmu3-export.so"
CONFIG = "resources/mdof_python.txt"
FLAGS = ("-O2", "-std=c99", "-Wall", "-Wextra", "-pedantic", "-fPIC", "-shared",
         "-fvisibility=hidden", "-s")
LIBS = ("-ldl", "-lpthread")
PACKAGES = ("numpy", "scipy")


@dataclass(frozen=True)
class PythonNeeds:
    """The Python an FMU needs outside a Python host (written to ``resources/mdof_python.txt``)."""

    version: str
    libpython: str
    executable: str
    packages: tuple[tuple[str, str], ...]

    def text(self, extra: tuple[str, ...] = ()) -> str:
        """The file's contents (key = value lines, read by the shim); ``extra``: further
        distributions the FMU's core needs (a core's ``REQUIRES``), with their versions here."""
        pkgs = ", ".join(f"{n} {v}" for n, v in self.packages + tuple(
            (n, installed_version(n)) for n in extra))
        return ("# The Python this FMU needs (written by mdof build; docs/hosts.md).\n"
                "# In a Python process (fmpy, libcosimpy, ...) the FMU uses that process's Python,\n"
                "# which must be the same major.minor version and have the packages below.\n"
                "# In a host without Python the FMU's binary loads `libpython` and starts it as\n"
                "# `executable` (the build environment), so that environment must stay in place;\n"
                "# edit these paths if it moves.\n"
                f"python = {self.version}\nlibpython = {self.libpython}\n"
                f"executable = {self.executable}\npackages = {pkgs}\n")


@functools.lru_cache(maxsize=1)
def python_needs() -> PythonNeeds | None:
    """The running Python as an FMU requirement, or None if it has no shared libpython."""
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    multiarch = sysconfig.get_config_var("MULTIARCH") or ""
    for name in (sysconfig.get_config_var("INSTSONAME"), sysconfig.get_config_var("LDLIBRARY")):
        for folder in (Path(libdir), Path(libdir) / multiarch):
            if name and ".so" in name and (folder / name).is_file():
                pkgs = tuple((p, importlib.metadata.version(p)) for p in PACKAGES)
                return PythonNeeds(platform.python_version(), str(folder / name), executable(), pkgs)
    return None


def installed_version(name: str) -> str:
    """The installed version of distribution ``name``, or "not installed"."""
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def executable() -> str:
    """The environment's ``bin/pythonX.Y`` (the same however the build was started: ``mdof``,
    ``python``, ``python3``), else ``sys.executable``."""
    v = sys.version_info
    canonical = Path(sys.prefix) / "bin" / f"python{v.major}.{v.minor}"
    return str(canonical if canonical.is_file() else Path(sys.executable).absolute())


def _includes() -> tuple[str, str]:
    return sysconfig.get_paths()["include"], str(Path(fmpy.__file__).parent / "c-code")


@functools.lru_cache(maxsize=2)
def shim_library(fmi: int = 2) -> tuple[Path | None, str]:
    """(compiled shim, "") or (None, why not) for FMI ``fmi`` (2 or 3); compiled once per hash
    of its sources, then cached."""
    if sys.platform != "linux" or platform.machine() != "x86_64":
        return None, f"no shim for {sys.platform}/{platform.machine()} (linux64 only)"
    if python_needs() is None:
        return None, "this Python has no shared libpython"
    cc = ccompile.c_compiler()
    py_inc, fmi_inc = _includes()
    if cc is None:
        return None, "no C compiler (cc/gcc) found"
    if not (Path(py_inc) / "Python.h").is_file():
        return None, f"no Python.h in {py_inc}"
    extra = [f.read_bytes() for f in (Path(py_inc) / "patchlevel.h",
                                      Path(py_inc) / "cpython" / "initconfig.h",
                                      *sorted(Path(fmi_inc).glob(f"fmi{fmi}*.h")))]
    source = SOURCES[fmi]
    sources = {source.name: source.read_bytes(), COMMON.name: COMMON.read_bytes()}
    # compiled from fixed relative names in a temporary folder: no paths in the binary
    try:
        out = ccompile.shared_library(sources, source.name, cc, FLAGS, "",
                                      includes=[py_inc, fmi_inc], libs=LIBS, key_extra=extra)
    except MdofError as exc:
        return None, str(exc)[:500]
    return out, ""


def describe(fmi: int = 2) -> str:
    """One line for ``mdof build`` (``mdof build3``: ``fmi=3``): which hosts the FMUs run in,
    and on which Python."""
    needs = python_needs()
    py = f"Python {sys.version_info.major}.{sys.version_info.minor} hosts with numpy and scipy"
    lib, why = shim_library(fmi)
    if lib is None or needs is None:
        return f"they run in {py} only ({why})"
    return (f"they run in {py}, and in hosts without Python on {needs.libpython} started as "
            f"{needs.executable} (see {CONFIG} in each FMU)")
