"""An FMU runs the code it carries: the check at instantiation.

An FMU built by ``mdof build`` carries its Python packages under names of its own,
``mdof_<8 hex>_fmu_kit`` and so on, the hex derived from the carried content (docs/hosts.md).
Two FMUs with the same prefix carry the same code, unless an archive was edited after the
build: then the second one loaded in a process would run the first one's modules, which
``sys.modules`` holds under those names. :func:`check_own_code` refuses that instance with a
message naming both versions. Imports nothing of ours (a leaf module).
"""

from __future__ import annotations

import hashlib
import os
import re

_MATCH = re.match(r"mdof_[0-9a-f]{8}_", __name__)
#: the prefix of the modules this copy runs under; "" for the installed package (no check)
PREFIX = _MATCH.group(0) if _MATCH else ""

#: (resources folder, GUID, code digest) of the first FMU whose instance ran these modules
_FIRST: tuple[str, str, str] | None = None
_DIGESTS: dict[str, str] = {}  # resources folder -> code digest


class OtherCodeLoaded(RuntimeError):
    """The modules of this FMU's names are loaded in the process from different content."""


def code_digest(resources: str) -> str:
    """sha256 of every file under ``resources/<PREFIX>*`` (the carried code and data)."""
    digest = hashlib.sha256()
    for name in sorted(os.listdir(resources)):
        if not name.startswith(PREFIX):
            continue
        top = os.path.join(resources, name)
        paths = [top] if os.path.isfile(top) else sorted(
            os.path.join(d, f) for d, dirs, files in os.walk(top)
            if "__pycache__" not in d.split(os.sep) for f in files)
        for p in paths:
            with open(p, "rb") as fh:
                blob = fh.read()
            digest.update(os.path.relpath(p, resources).replace(os.sep, "/").encode() + b"\0"
                          + hashlib.sha256(blob).digest())
    return digest.hexdigest()


def _guid(resources: str) -> str:
    try:
        with open(os.path.join(os.path.dirname(resources), "modelDescription.xml"),
                  encoding="utf-8") as fh:
            m = re.search(r'\b(?:guid|instantiationToken)="([^"]+)"', fh.read())
    except OSError:
        return "?"
    return m.group(1) if m else "?"


def check_own_code(resources: str | None, model: str) -> None:
    """Refuse (:class:`OtherCodeLoaded`) an instance of an FMU whose carried code differs from
    the code already loaded in this process under the same module names."""
    global _FIRST
    if not PREFIX or not resources or not os.path.isdir(resources):
        return
    digest = _DIGESTS.get(resources)
    if digest is None:
        digest = _DIGESTS[resources] = code_digest(resources)
    if _FIRST is None:
        _FIRST = (resources, _guid(resources), digest)
        return
    if digest != _FIRST[2]:
        first, guid, other = _FIRST
        raise OtherCodeLoaded(
            f"{model}: this FMU cannot run its own code: its modules {PREFIX}* are already "
            f"loaded in this process from another version of them (GUID {guid}, code sha256 "
            f"{other[:16]}, from {first}); this FMU (GUID {_guid(resources)}, code sha256 "
            f"{digest[:16]}, in {resources}) carries different code under the same names: "
            "one of the two archives was changed after its build. Rebuild it (the names "
            "follow the content) or run it in a process of its own")
