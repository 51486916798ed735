"""``mdof export-ssp SCENARIO -o X.ssp``: a scenario as an SSP 1.0 archive."""

from __future__ import annotations

import argparse
import sys

from orchestrator.cli.arguments import Assignment, OutputFile, Scenario
from orchestrator.cli.registry import command


@command("export-ssp", "write a scenario as an SSP 1.0 archive (SystemStructure.ssd, FMUs, .ssv)")
def _export_ssp(p: argparse.ArgumentParser):
    p.add_argument("scenario", type=Scenario(), help="shipped scenario name or TOML path")
    p.add_argument("-o", "--out", required=True, type=OutputFile(), help="the .ssp file to write")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   type=Assignment(), help="override, as for mdof run (see docs/scenarios.md)")
    p.add_argument("--native", action="store_true",
                   help="native FMUs specialized to the scenario (docs/native.md)")
    p.add_argument("--libcosim", action="store_true",
                   help="for libcosim, which ignores FMI 2 Enumeration variables: no "
                        "Enumeration connectors; Enumeration parameters and connections "
                        "refused")

    def run(a):
        from orchestrator.interop.ssp import PARAMETER_SET, export_ssp

        ex = export_ssp(a.scenario, a.out, a.sets, a.native, libcosim=a.libcosim)
        print(f"wrote {ex.path}: {len(ex.components)} components "
              f"({', '.join(c.name for c in ex.components)}), {len(ex.connections)} connections")
        bound = [c.name for c in ex.components if c.parameters]
        if bound:  # ecos applies a set only by its name
            print(f"  parameters of {', '.join(bound)} bound as the parameter set "
                  f"{PARAMETER_SET!r} (ecos: --parameterSet {PARAMETER_SET})")
        for d in ex.delays:
            print(f"  delayed connection realised by the Delay component {d}")
        for w in ex.warnings:
            print(f"mdof: warning: {w}", file=sys.stderr)
        return 0

    return run
