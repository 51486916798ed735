"""An FMU archive: checked, read, hashed and extracted once per process.

No FMU is instantiated here (:mod:`orchestrator.host.fmi2`, :mod:`orchestrator.host.fmi3`).
"""

from __future__ import annotations

import atexit
import hashlib
import os
import re
import shutil
import sys
import tempfile
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

from fmpy import extract, read_model_description

from orchestrator.errors import MdofError
from orchestrator.files import read_bytes, replacing, why


def scrub_sys_path() -> None:
    """Drop FMU ``resources/`` folders from ``sys.path``.

    pythonfmu (and pythonfmu3) prepend an FMU's resources folder to ``sys.path`` at every
    instantiation. Left there, the copies of pythonfmu and of our packages inside an FMU shadow
    the installed ones for later imports, here and in every process spawned from here (which
    inherits ``sys.path``): a build would then package the shadow copy.
    """
    sys.path[:] = [p for p in sys.path
                   if not (p and os.path.isfile(os.path.join(p, "slavemodule.txt")))]


def md_attribute(path: Path, name: str) -> str | None:
    """An attribute of a built FMU's modelDescription root (``guid``, ``instantiationToken``);
    None when the archive is damaged (a member fails its CRC), so that a builder that asks
    whether its FMU is current builds a damaged one again."""
    try:
        with zipfile.ZipFile(path) as z:
            if z.testzip() is not None:
                return None
            text = z.read("modelDescription.xml").decode()
    except (OSError, KeyError, EOFError, zipfile.BadZipFile, zlib.error, UnicodeDecodeError):
        return None
    m = re.search(rf'\b{name}="([^"]+)"', text)
    return m.group(1) if m else None


def check_archive(path: Path) -> None:
    """Refuse a corrupt or non-FMU zip, or one holding a path that escapes its folder."""
    try:
        with zipfile.ZipFile(path) as z:
            names = z.namelist()
            bad = z.testzip()
    except (zipfile.BadZipFile, OSError) as exc:
        raise MdofError(f"{path}: not a valid FMU (zip) archive: {exc}") from None
    if bad is not None:
        raise MdofError(f"{path}: corrupt archive member {bad!r}")
    for n in names:
        pp = PurePosixPath(n.replace("\\", "/"))
        if pp.is_absolute() or ".." in pp.parts or (len(n) > 1 and n[1] == ":"):
            raise MdofError(f"{path}: refused: archive member {n!r} escapes the FMU folder")
    if "modelDescription.xml" not in names:
        raise MdofError(f"{path}: not an FMU: no modelDescription.xml")


def model_description(path: Path):
    """fmpy's model description of a checked FMU archive."""
    check_archive(path)
    try:
        return read_model_description(str(path), validate=False)
    except Exception as exc:  # fmpy raises various types for bad XML
        raise MdofError(f"{path}: invalid modelDescription.xml: {exc}") from None


_DIGESTS: dict[tuple, str] = {}  # file key -> sha256
_BLOBS: dict[tuple, bytes] = {}  # file key -> bytes (only for files read with read_file)


def _key(path: Path) -> tuple:
    st = path.stat()
    return (str(path.resolve()), st.st_ino, st.st_mtime_ns, st.st_size)


def file_sha256(path: Path) -> str:
    """sha256 of a file, read again only when the file changed (inode, mtime, size)."""
    key = _key(path)
    if key not in _DIGESTS:
        _DIGESTS[key] = hashlib.sha256(path.read_bytes()).hexdigest()
    return _DIGESTS[key]


def read_file(path: Path, bounded: bool = False) -> tuple[str, bytes]:
    """(sha256, bytes) of a file, read once per version of it: a snapshot that stays
    consistent if the file is rebuilt meanwhile. ``bounded``: a file the user names, read by
    :func:`orchestrator.files.read_bytes` (a regular file within its size limit)."""
    key = _key(path)
    if key not in _BLOBS:
        blob = read_bytes(path) if bounded else path.read_bytes()
        _BLOBS[key] = blob
        _DIGESTS[key] = hashlib.sha256(blob).hexdigest()
    return _DIGESTS[key], _BLOBS[key]


@dataclass(frozen=True)
class Archive:
    """An extracted FMU: its file, unzip folder, model description and content hash."""

    path: Path
    dir: str
    md: Any
    sha256: str


_EXTRACTED: dict[str, tuple[str, Any]] = {}  # sha256 -> (unzip dir, model description)
_TMP = tempfile.mkdtemp(prefix="mdof_fmus_")
atexit.register(shutil.rmtree, _TMP, True)


def load(path: Path) -> Archive:
    """Extract a co-simulation or model exchange FMU (FMI 2.0 or 3.0) once per process, keyed
    by content hash."""
    digest = file_sha256(path)
    if digest not in _EXTRACTED:
        data = path.read_bytes()
        digest = hashlib.sha256(data).hexdigest()  # of the bytes extracted, should the file
        # have been replaced meanwhile; they are extracted from a private copy for the same reason
        snap = Path(tempfile.mkdtemp(dir=_TMP)) / path.name
        snap.write_bytes(data)
        try:
            md = model_description(snap)
        except MdofError as exc:
            raise MdofError(str(exc).replace(str(snap), str(path))) from None
        if md.coSimulation is None and md.modelExchange is None:
            raise MdofError(f"{path}: neither a co-simulation nor a model exchange FMU")
        if md.fmiVersion not in ("2.0", "3.0"):
            raise MdofError(f"{path}: FMI {md.fmiVersion} is not supported by this master "
                            "(FMI 2.0 and 3.0 only)")
        d = extract(str(snap), unzipdir=tempfile.mkdtemp(dir=_TMP))
        _check_binary(path, d, md)
        _EXTRACTED[digest] = (d, md)
    d, md = _EXTRACTED[digest]
    return Archive(path, d, md, digest)


def _check_binary(path: Path, d: str, md: Any) -> None:
    """Refuse an FMU without a binary for this platform, naming the platforms it has."""
    import fmpy

    plat = fmpy.platform_tuple if md.fmiVersion == "3.0" else fmpy.platform
    for iface in (md.coSimulation, md.modelExchange):
        if iface is None:
            continue
        lib = Path(d) / "binaries" / plat / (iface.modelIdentifier + fmpy.sharedLibraryExtension)
        if lib.is_file():
            continue
        has = sorted(p.name for p in (Path(d) / "binaries").glob("*") if p.is_dir())
        raise MdofError(f"{path}: no binary for this platform ({plat}: "
                        f"{lib.relative_to(d)} is missing); it has "
                        f"{', '.join(has) if has else 'no binaries'}")


ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def write_archive(files: dict[str, bytes], out: Path, stored: tuple[str, ...] = ()) -> Path:
    """Write a deterministic zip (sorted members, fixed dates and modes), atomically.

    Members whose names end with one of ``stored`` are stored uncompressed (FMUs in an SSP).
    """
    if out.is_dir():
        raise MdofError(f"{out}: is a folder; give the file to write (e.g. {out / 'x.ssp'})")
    existing = next((p for p in out.parents if p.exists()), None)
    if existing is not None and not existing.is_dir():
        raise MdofError(f"cannot write {out}: {existing} is a file, not a folder")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        with replacing(out) as tmp, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            for arc in sorted(files):
                info = zipfile.ZipInfo(arc, ZIP_DATE)
                info.compress_type = (zipfile.ZIP_STORED if stored and arc.endswith(stored)
                                      else zipfile.ZIP_DEFLATED)
                info.external_attr = 0o644 << 16
                z.writestr(info, files[arc])
    except OSError as exc:
        raise MdofError(f"cannot write {out}: {why(exc)}") from None
    return out




def release_snapshots() -> None:
    """Forget the bytes kept by :func:`read_file` (the hashes stay)."""
    _BLOBS.clear()
