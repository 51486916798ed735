"""The one place that runs the system C compiler: shared libraries cached by content hash.

Used by the FMU builders (``export/native``, ``export/shim``) and by the master's compiled
engine, so it sits at the base of the layout beside ``errors`` and ``paths``.

* :func:`cache_dir`: ``$MDOF_CACHE_DIR/mdof`` (or ``$XDG_CACHE_HOME/mdof``, else
  ``~/.cache/mdof``);
* :func:`c_compiler`: ``$CC``, else ``gcc`` or ``cc`` on PATH, else None;
* :func:`shared_library`: compiles sources into a shared library once per hash of the sources,
  compiler, flags and extra key material, then returns the cached file, verified
  (:func:`cached`): a library cut short is compiled again, never loaded.

``MDOF_COMPILE_LOG=FILE`` appends one line per compiler call actually made (not per cache
hit) to FILE: tests count compiles with it.

Every cache of the project goes through :func:`cache_folder`, :func:`store` and
:func:`cached`: a cached file is written under a temporary name and renamed, then its sidecar
``.<name>.sum`` (size and sha256) the same way; a file is used only when its size and sha256
equal its sidecar's. A file cut short or edited is made again (and said in one log line), a
cache folder that cannot be made is a one-line MdofError.
"""

from __future__ import annotations

import hashlib
import logging
import shutil
import subprocess
import tempfile
from collections.abc import Iterable
from pathlib import Path

from orchestrator import environment
from orchestrator.errors import MdofError
from orchestrator.files import replacing, why

log = logging.getLogger("mdof")


def cache_dir() -> Path:
    """The root of every cache the project writes (compiled libraries, reference runs)."""
    base = environment.get("MDOF_CACHE_DIR") or environment.get("XDG_CACHE_HOME")
    return Path(base) / "mdof" if base else Path.home() / ".cache" / "mdof"


def cache_folder(*parts: str) -> Path:
    """``cache_dir()/parts``, made if needed; a one-line MdofError when it cannot be (a file
    in its place, no permission)."""
    d = cache_dir().joinpath(*parts)
    try:
        d.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise MdofError(f"cache folder {d}: a file is in its place (remove it, or set "
                        "MDOF_CACHE_DIR to another folder)") from None
    except OSError as exc:
        raise MdofError(f"cache folder {d}: cannot be made: {why(exc)} (set MDOF_CACHE_DIR "
                        "to another folder)") from None
    return d


def _sum_path(path: Path) -> Path:
    return path.with_name(f".{path.name}.sum")


def _sum(data: bytes) -> str:
    return f"{len(data)} {hashlib.sha256(data).hexdigest()}\n"


def _replace(path: Path, data: bytes) -> None:
    try:
        with replacing(path) as tmp:  # the umask's mode, not mkstemp's 0600
            tmp.write_bytes(data)
    except OSError as exc:
        raise MdofError(f"cannot write the cache file {path}: {why(exc)}") from None


def store(path: Path, data: bytes) -> Path:
    """Write the cache file ``path`` and then its sidecar (size, sha256), each atomically:
    a reader sees a file only with the sidecar that vouches for it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    _replace(path, data)
    _replace(_sum_path(path), _sum(data).encode())
    return path


def cached(path: Path) -> bytes | None:
    """The bytes of the cache file ``path`` when its size and sha256 equal its sidecar's;
    None when it is missing, or damaged (cut short, edited, no sidecar: one log line, and the
    caller makes it again)."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise MdofError(f"cache file {path}: cannot read: {why(exc)}") from None
    try:
        ok = _sum_path(path).read_text() == _sum(data)
    except (OSError, UnicodeDecodeError):
        ok = False
    if not ok:
        log.warning("mdof: cache file %s is not as recorded (size and sha256 in %s: "
                    "cut short, edited, or written before records were kept): made again", path,
                    _sum_path(path).name)
    return data if ok else None


def c_compiler() -> str | None:
    """``$CC`` if set (checked: :mod:`orchestrator.environment`), else ``gcc`` or ``cc``
    found on PATH; None when there is none."""
    cc = environment.get("CC")
    if cc:
        return shutil.which(cc) or cc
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
    path = environment.get("MDOF_COMPILE_LOG")
    if path:
        with open(path, "a") as f:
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
    out = cache_folder(sub) / f"{stem or Path(main).stem}-{key.hexdigest()[:24]}{ext}"
    if cached(out) is not None:
        return out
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
        store(out, (Path(tmp) / f"lib{ext}").read_bytes())
    return out
