"""Parameter-set files: named sets of parameter values that any scenario can apply.

A scenario applies one with ``[parameter_sets.NAME] file = "calibrated-frame"`` (a shipped
name from ``orchestrator/parameter_sets/``, or a ``.toml`` path relative to the scenario
file); the format is documented in ``docs/scenarios.md``. The file gives the set's ``values``
and its default ``apply_to``; the scenario's own ``apply_to`` replaces the default, and its
``values`` (and ``--set NAME.PARAM=V``) win over the file's, key by key.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from orchestrator import paths
from orchestrator.errors import MdofError
from orchestrator.files import read_toml

#: the shipped parameter sets
PARAMETER_SETS = paths.PACKAGE / "parameter_sets"


def list_parameter_sets() -> list[str]:
    """Names of the shipped parameter sets."""
    return sorted(p.stem for p in PARAMETER_SETS.glob("*.toml"))


def set_path(ref: str, base: Path | None = None) -> Path:
    """The file a ``file = ...`` names: a shipped set, or a ``.toml`` path relative to ``base``."""
    if not str(ref).endswith(".toml"):
        p = PARAMETER_SETS / f"{ref}.toml"
        if not p.is_file():
            raise MdofError(f"unknown parameter set {ref!r}; shipped: "
                            f"{', '.join(list_parameter_sets()) or 'none'}")
        return p
    p = Path(ref)
    if not p.is_absolute() and base is not None:
        p = base / p
    if not p.is_file():
        raise MdofError(f"parameter set file not found: {p}")
    return p


def read_set(ref: str, base: Path | None = None) -> dict[str, Any]:
    """A parameter-set file as data: ``description``, ``apply_to`` (list), ``values`` (dict)."""
    p = set_path(ref, base)
    data = read_toml(p)
    values = data.get("values", {})
    apply_to = data.get("apply_to", [])
    if not isinstance(values, dict) or not isinstance(apply_to, list):
        raise MdofError(f"{p}: expected a [values] table and an apply_to list")
    unknown = sorted(set(data) - {"description", "apply_to", "values", "source"})
    if unknown:
        raise MdofError(f"{p}: unknown key(s) {', '.join(unknown)}; expected description, "
                        "apply_to, values, source")
    return {"description": str(data.get("description", "")), "apply_to": list(apply_to),
            "values": dict(values), "source": data.get("source", {}), "path": str(p)}


def expand(data: dict[str, Any], base: Path | None, where: str) -> None:
    """Replace every ``file = ...`` of ``data["parameter_sets"]`` by the file's contents.

    In place: the set's ``apply_to`` defaults to the file's, its ``values`` are the file's
    updated with the scenario's own; the ``file`` key is removed, so that the resolved data
    (``Scenario.source``, what a sweep sends to its workers) loads without the file.
    """
    for name, s in data.get("parameter_sets", {}).items():
        if not isinstance(s, dict) or "file" not in s:
            continue
        ref = s.pop("file")
        if not isinstance(ref, str) or not ref:
            raise MdofError(f"{where}: parameter_sets.{name}.file: expected a set name or a "
                            f".toml path, got {ref!r}")
        got = read_set(ref, base)
        s.setdefault("apply_to", got["apply_to"])
        s["values"] = {**got["values"], **s.get("values", {})}
