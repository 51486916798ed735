"""Building files (``docs/buildings.md``): a shipped name (``orchestrator/buildings/``) or a
``.toml`` path, read through :func:`orchestrator.files.read_toml` and checked by the model's
:func:`structure_fmu.building.building_from_dict`; a refusal is one MdofError line naming the
file."""

from __future__ import annotations

from pathlib import Path

from orchestrator import paths
from orchestrator.errors import MdofError
from orchestrator.files import read_toml
from structure_fmu.building import Building, building_from_dict

#: the shipped building files
BUILDINGS = paths.PACKAGE / "buildings"


def list_buildings() -> list[str]:
    """Names of the shipped building files."""
    return sorted(p.stem for p in BUILDINGS.glob("*.toml"))


def building_path(ref: str | Path) -> Path:
    """The file ``ref`` names: a shipped building, or a ``.toml`` path."""
    if str(ref).endswith(".toml"):
        return Path(ref)
    p = BUILDINGS / f"{ref}.toml"
    if not p.is_file():
        raise MdofError(f"unknown building {str(ref)!r}; shipped: {', '.join(list_buildings())} "
                        "(or a .toml path)")
    return p


def load_building(ref: str | Path) -> Building:
    """The :class:`~structure_fmu.building.Building` of a shipped name or a ``.toml`` path."""
    p = building_path(ref)
    data = read_toml(p)
    try:
        return building_from_dict(data)
    except ValueError as exc:
        raise MdofError(f"{p}: {exc}") from None
