"""The one place that runs the system C compiler: shared libraries cached by content hash.

Used by the FMU builders (``export/native``, ``export/shim``) and by the master's compiled
engine, so it sits at the base of the layout beside ``errors`` and ``paths``.

* :func:`cache_dir`: ``$MDOF_CACHE_DIR/mdof`` (or ``$XDG_CACHE_HOME/mdof``, else
  ``~/.cache/mdof``);
* :func:`c_compiler`: ``$CC``, else ``gcc`` or ``cc`` on PATH, else None;
* :func:`shared_library`: compiles sources into a shared library once per hash of the sources,
  compiler, flags and extra key material, then returns the cached file. The library is written
  under a temporary name and renamed, so concurrent builds each see a complete file.

``MDOF_COMPILE_LOG=FILE`` appends one line per compiler call actually made (not per cache
hit) to FILE: tests count compiles with it.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Iterable
from pathlib import Path

from orchestrator.errors import MdofError
from orchestrator.files import replacing


def cache_dir() -> Path:
    """The root of every cache the project writes (compiled libraries, reference runs)."""
    base = os.environ.get("MDOF_CACHE_DIR") or os.environ.get("XDG_CACHE_HOME")
    return Path(base) / "mdof" if base else Path.home() / ".cache" / "mdof"


def c_compiler() -> str | None:
    """``$CC`` if set, else ``gcc`` or ``cc`` found on PATH; None when there is none."""
    cc = os.environ.get("CC")
    if cc:
        return shutil.which(cc) or (cc if Path(cc).is_file() else None)
    return shutil.which("gcc") or shutil.which("cc")


class CompileError(MdofError):
    """A compiler call that failed; ``first`` is the compiler's first error line."""

    def __init__(self, message: str, first: str) -> None:
        super().__init__(message)
        self.first = first


def first_error(stderr: str) -> str:
    """The first line of a compiler's output that says ``error`` (else its first line)."""
    lines = [ln.strip() for ln in stderr.splitlines() if ln.strip()]
    return next((ln for ln in lines if "error" in ln.lower()), lines[0] if lines else "no output")


def _log_call(cmd: list[str]) -> None:
    log = os.environ.get("MDOF_COMPILE_LOG")
    if log:
        with open(log, "a") as f:
            f.write(" ".join(cmd) + "\n")


def shared_library(sources: dict[str, bytes], main: str, cc: str, flags: Iterable[str],
                   sub: str, stem: str | None = None, ext: str = ".so",
                   includes: Iterable[str | Path] = (), libs: Iterable[str] = (),
                   key_extra: Iterable[bytes] = ()) -> Path:
    """Compile ``main`` (the other ``sources`` beside it, by file name) into a shared library.

    Parameters
    ----------
    sources : dict
        File name -> content, written into a temporary folder and compiled there (so that no
        absolute path of this machine ends up in the binary).
    main : str
        The translation unit to compile (one of ``sources``).
    cc, flags : str, iterable of str
        The compiler and its flags (``-o`` and the libraries are added here).
    sub : str
        The cache's sub-folder.
    stem, ext : str
        The cached file's name stem (default: ``main``'s) and extension.
    includes, libs :
        ``-I`` folders and trailing libraries (``-lm``).
    key_extra :
        More bytes the result depends on (headers outside ``sources``).

    Returns
    -------
    Path
        The cached library; CompileError (an MdofError) with the compiler's message if compiling
        fails.
    """
    flags, includes, libs = list(flags), [str(i) for i in includes], list(libs)
    key = hashlib.sha256("\0".join([cc, *flags, main, *libs]).encode())
    for name in sorted(sources):
        key.update(name.encode() + b"\0" + hashlib.sha256(sources[name]).digest())
    for extra in key_extra:
        key.update(hashlib.sha256(extra).digest())
    out = cache_dir() / sub / f"{stem or Path(main).stem}-{key.hexdigest()[:24]}{ext}"
    if out.is_file():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="mdof_cc_") as tmp:
        for name, data in sources.items():
            (Path(tmp) / name).write_bytes(data)
        cmd = [cc, *flags, *[a for i in includes for a in ("-I", i)], "-o", f"lib{ext}", main,
               *libs]
        _log_call(cmd)
        try:
            proc = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True)
        except OSError as exc:
            why = f"cannot run {cc}: {exc.strerror or exc}"
            raise CompileError(f"compiling {main}: {why}", why) from None
        if proc.returncode != 0:
            raise CompileError(f"compiling {main} failed: {proc.stderr.strip()[-2000:]}",
                               first_error(proc.stderr))
        with replacing(out) as tmp_out:
            shutil.copyfile(Path(tmp) / f"lib{ext}", tmp_out)
    return out
