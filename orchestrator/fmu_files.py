"""Resolve FMU names to files and read them safely."""

from __future__ import annotations

import os
import re
import sys
import zipfile
from pathlib import Path, PurePosixPath

from fmpy import read_model_description

from . import paths
from .errors import MdofError


def resolve_fmu(ref: str, base: Path | None = None) -> Path:
    """A built FMU name (``Frame``) in the fmus folder, or a path (relative to ``base``).

    ``fmi3:Frame`` names the FMI 3.0 build (fmus/fmi3/Frame.fmu), rebuilt the same way.
    """
    if ref.startswith("fmi3:"):
        from .build3 import resolve_fmu3

        return resolve_fmu3(ref[5:])
    p = Path(ref)
    if p.suffix.lower() != ".fmu" and "/" not in ref:
        from .build import all_cores, build_fmu, fmu_contents

        built = paths.fmu_dir() / f"{ref}.fmu"
        core = {c.MODEL: c for c in all_cores()}.get(ref)
        if core is not None:  # a model of this source tree: (re)build when missing or stale
            if ref not in _FRESH:
                guid, _ = fmu_contents(core)
                if not built.is_file() or md_attribute(built, "guid") != guid:
                    build_fmu(core, built.parent)
                _FRESH.add(ref)
            return built
        if built.is_file():
            return built
        raise MdofError(f"unknown FMU {ref!r}: not built in {paths.fmu_dir()} and not a "
                        "known model (run 'mdof build' or give a path to a .fmu)")
    if not p.is_absolute() and base is not None and not p.is_file():
        p = base / p
    if not p.is_file():
        raise MdofError(f"FMU file not found: {ref}")
    return p


_FRESH: set[str] = set()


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
    """An attribute of a built FMU's modelDescription root (``guid``, ``instantiationToken``)."""
    try:
        with zipfile.ZipFile(path) as z:
            text = z.read("modelDescription.xml").decode()
    except (OSError, KeyError, zipfile.BadZipFile):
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
