"""Compile the C test FMUs of this folder and zip them into .fmu files.

``build_test_fmu(name, out_dir)`` returns ``out_dir/<name>.fmu``. The build is keyed by a
hash of everything it depends on (C sources, this builder, the modelDescription generator,
the FMI headers and the compiler): a second call with the same content is a file copy (or
nothing, if ``out_dir`` already holds that build). The hash is also the FMU's guid /
instantiationToken, so a stale binary cannot be paired with a new modelDescription.
"""

from __future__ import annotations

import hashlib
import shutil
import subprocess
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

import fmpy

from . import models

HERE = Path(__file__).resolve().parent
FMI_HEADERS = Path(fmpy.__file__).parent / "c-code"
CFLAGS = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O1", "-fPIC", "-shared"]


@dataclass(frozen=True)
class Spec:
    fmi: int
    source: str
    model_identifier: str
    defines: tuple[str, ...] = ()
    once: bool = False
    me: str | None = None  # a Model Exchange FMU: its model in models.ME_MODELS


MODELS: dict[str, Spec] = {
    "Types2": Spec(2, "types2.c", "Types2"),
    "Once2": Spec(2, "types2.c", "Once2", ("ONCE_ONLY",), once=True),
    "Types3": Spec(3, "types3.c", "Types3"),
    **{f"{m}{v}": Spec(v, f"me{v}.c", f"{m}{v}", (f"MODEL_{d}",), me=m)
       for m, d in (("LinearOde", "LINEAR_ODE"), ("Ball", "BALL"), ("Stair", "STAIR"),
                    ("Feedthrough", "FEEDTHROUGH")) for v in (2, 3)},
}

#: content hash -> a built .fmu (any folder); lives for the process (one test session)
_BUILT: dict[str, Path] = {}


def _compiler() -> str:
    cc = shutil.which("gcc") or shutil.which("cc")
    if not cc:
        raise RuntimeError("no C compiler (gcc or cc) on PATH")
    return cc


def _content_hash(name: str, spec: Spec, cc: str) -> str:
    h = hashlib.sha256()
    h.update(f"{name}|{spec}|{CFLAGS}|{cc}".encode())
    for f in sorted(HERE.glob("*.[ch]")) + [HERE / "build.py", HERE / "models.py"]:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    for f in sorted(FMI_HEADERS.glob(f"fmi{spec.fmi}*.h")):
        h.update(f.read_bytes())
    return h.hexdigest()


def _guid(digest: str) -> str:
    d = digest[:32]
    return "{" + f"{d[:8]}-{d[8:12]}-{d[12:16]}-{d[16:20]}-{d[20:32]}" + "}"


def platform_dir(spec: Spec) -> str:
    """binaries/ subfolder: FMI 2 platform name, FMI 3 platform tuple (FMI 3.0, 2.5.1.1)."""
    return "linux64" if spec.fmi == 2 else "x86_64-linux"


def model_description(name: str, guid: str) -> str:
    spec = MODELS[name]
    if spec.me:
        md = models.me2_md if spec.fmi == 2 else models.me3_md
        return md(spec.me, spec.model_identifier, guid)
    if spec.fmi == 2:
        return models.types2_md(name, spec.model_identifier, guid, spec.once)
    return models.types3_md(name, spec.model_identifier, guid)


def compile_library(spec: Spec, guid: str, out: Path, cc: str | None = None) -> None:
    """The shared library of one FMU, built warning-free as plain C99."""
    cc = cc or _compiler()
    out.parent.mkdir(parents=True, exist_ok=True)
    cmd = [cc, *CFLAGS, f"-I{FMI_HEADERS}", f"-I{HERE}", f'-DMODEL_GUID="{guid}"',
           *(f"-D{d}" for d in spec.defines), "-o", str(out), str(HERE / spec.source), "-lm"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"compiling {spec.source} failed:\n{' '.join(cmd)}\n{r.stderr}")


def build_test_fmu(name: str, out_dir: Path) -> Path:
    """Build the test FMU ``name`` (a key of MODELS) as ``out_dir/<name>.fmu``."""
    spec = MODELS[name]
    out_dir = Path(out_dir)
    target = out_dir / f"{name}.fmu"
    stamp = out_dir / f".{name}.fmu.sha256"
    cc = _compiler()
    digest = _content_hash(name, spec, cc)
    if target.is_file() and stamp.is_file() and stamp.read_text() == digest:
        return target
    out_dir.mkdir(parents=True, exist_ok=True)
    cached = _BUILT.get(digest)
    if cached is not None and cached.is_file():
        shutil.copyfile(cached, target)
        stamp.write_text(digest)
        return target
    guid = _guid(digest)
    with tempfile.TemporaryDirectory(prefix=f"cfmu-{name}-") as tmp:
        root = Path(tmp)
        lib = root / "binaries" / platform_dir(spec) / f"{spec.model_identifier}.so"
        compile_library(spec, guid, lib, cc)
        md = model_description(name, guid)
        part = target.with_suffix(".fmu.part")
        with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("modelDescription.xml", md)
            zf.write(lib, f"binaries/{platform_dir(spec)}/{lib.name}")
        part.replace(target)
    stamp.write_text(digest)
    _BUILT[digest] = target
    return target
