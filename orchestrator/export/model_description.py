"""What the FMI 2.0 and FMI 3.0 builders share: variabilities, the common modelDescription
elements and the content-derived GUID (the archive writer is
:func:`orchestrator.host.archive.write_archive`)."""

from __future__ import annotations

import hashlib
import uuid
from xml.etree.ElementTree import Element, SubElement

from fmu_kit.ports import Port
from fmu_kit.units import UNITS
from orchestrator.host.base import fmt


def variability(p: Port) -> str:
    if p.causality in ("parameter", "calculatedParameter"):
        return "fixed"
    return "continuous" if p.type == "Real" else "discrete"


def range_attributes(ports: list[Port]) -> dict[str, str]:
    """FMI ``min`` / ``max`` of a variable made of ``ports`` (one scalar, or an FMI 3 array's
    elements): the loosest of their ranges, where every element has that end (the ports'
    own ranges are what the FMU enforces, element by element)."""
    out: dict[str, str] = {}
    for attr, pick in (("min", min), ("max", max)):
        ends = [getattr(p, attr) for p in ports]
        if ends and None not in ends:
            out[attr] = fmt(pick(ends), ports[0].type)
    return out


def common_elements(root: Element, units: set[str], experiment: tuple[float, float, float]) -> None:
    """UnitDefinitions, LogCategories and DefaultExperiment (the same in FMI 2.0 and 3.0)."""
    if units:
        defs = SubElement(root, "UnitDefinitions")
        for name in sorted(units):
            SubElement(SubElement(defs, "Unit", {"name": name}), "BaseUnit",
                       {k: str(v) for k, v in UNITS[name].items()})
    cats = SubElement(root, "LogCategories")
    for c in ("logStatusWarning", "logStatusError", "logStatusFatal", "logAll"):
        SubElement(cats, "Category", {"name": c})
    t0, t1, h = experiment
    SubElement(root, "DefaultExperiment",
               {"startTime": repr(t0), "stopTime": repr(t1), "stepSize": repr(h)})


def content_guid(description: bytes, files: dict[str, bytes]) -> str:
    """A GUID derived from the modelDescription (without its GUID) and every archive member."""
    digest = hashlib.sha256()
    digest.update(description)
    for arc in sorted(files):
        digest.update(arc.encode() + b"\0" + files[arc])
    return "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, digest.hexdigest())) + "}"
