"""``mdof build`` and ``mdof info``."""

from __future__ import annotations

import argparse

from orchestrator.cli.registry import command


@command("build", "build every FMU into fmus/")
def _build(p: argparse.ArgumentParser):
    p.add_argument("models", nargs="*", help="only these models (default: all)")
    p.add_argument("--dest", help="output folder (default: fmus/)")

    def run(a):
        import time

        from orchestrator.build.fmi2 import build_all

        t0 = time.perf_counter()
        out = build_all(a.dest, a.models or None)
        for f in out:
            print(f"built {f}")
        from orchestrator.build.shim import describe

        print(f"{len(out)} FMUs in {time.perf_counter() - t0:.1f} s; {describe()}")
        return 0

    return run


@command("info", "list an FMU's variables (like fmpy info)")
def _info(p: argparse.ArgumentParser):
    p.add_argument("fmu", help="built FMU name (e.g. Frame) or path")

    def run(a):
        from orchestrator.cosim.resolve import resolve_fmu
        from orchestrator.host.archive import model_description

        path = resolve_fmu(a.fmu)
        md = model_description(path)
        cs = md.coSimulation
        print(f"Model      {md.modelName} ({path})\nFMI        {md.fmiVersion} co-simulation, "
              f"identifier {cs.modelIdentifier if cs else '-'}\nGUID       {md.guid}\n"
              f"Description {md.description or ''}")
        de = md.defaultExperiment
        if de:
            print(f"Experiment start {de.startTime}, stop {de.stopTime}, step {de.stepSize}")
        print(f"\n{'name':<22} {'causality':<20} {'type':<8} {'unit':<7} {'start':>14}  "
              "description")
        for v in md.modelVariables:
            start = "" if v.start is None else str(v.start)
            print(f"{v.name:<22} {v.causality:<20} {v.type:<8} {v.unit or '':<7} "
                  f"{start:>14}  {v.description or ''}")
        return 0

    return run
