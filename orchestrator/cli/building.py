"""``mdof building check FILE``: a building file's n, modes and layout, or its refusal."""

from __future__ import annotations

import argparse

from orchestrator.cli.arguments import BuildingFile
from orchestrator.cli.registry import command


@command("building", "check a building file (docs/buildings.md): n, each mode's frequency "
                     "and damping ratio, sensors and actuators")
def _building(p: argparse.ArgumentParser):
    p.add_argument("action", choices=("check",), metavar="action",
                   help="check (the one action): read, validate and summarize the file")
    p.add_argument("file", type=BuildingFile(), help="shipped building name or TOML path")

    def run(a):
        from orchestrator.cosim.buildings import building_path, load_building
        from structure_fmu.building import modal_table

        b = load_building(a.file)
        print(f"{building_path(a.file)}: n = {b.n} floors, damping: {b.damping}"
              + (f" ({b.description})" if b.description else ""))
        print(f"{'mode':>4}  {'f (Hz)':>12}  {'zeta (%)':>10}")
        for i, f, z in modal_table(b):
            print(f"{i:>4}  {f:>12.6g}  {100 * z:>10.4g}")
        for key, floors in b.sensors.items():
            print(f"sensors.{key}: {', '.join(map(str, floors)) or 'none'}")
        for j, act in enumerate(b.actuators, start=1):
            where = f"story {act.story}" if act.story else f"floor {act.floor}"
            print(f"actuator {j}: {act.kind} on {where} (not yet used by the FMUs)")
        return 0

    return run
