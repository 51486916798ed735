"""The ``mdof`` command line: build, info, run (and the study commands of later issues)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable

from .errors import MdofError

COMMANDS: dict[str, tuple[Callable[[argparse.ArgumentParser], None], Callable]] = {}


def command(name: str, help_: str):
    """Register ``mdof NAME``: the decorated function adds arguments, returns the runner."""

    def deco(fn):
        COMMANDS[name] = (help_, fn)
        return fn

    return deco


@command("build", "build every FMU into fmus/")
def _build(p: argparse.ArgumentParser):
    p.add_argument("models", nargs="*", help="only these models (default: all)")
    p.add_argument("--dest", help="output folder (default: fmus/)")

    def run(a):
        import time

        from .build import build_all

        t0 = time.perf_counter()
        out = build_all(a.dest, a.models or None)
        for f in out:
            print(f"built {f}")
        from .cshim import describe

        print(f"{len(out)} FMUs in {time.perf_counter() - t0:.1f} s; {describe()}")
        return 0

    return run


@command("info", "list an FMU's variables (like fmpy info)")
def _info(p: argparse.ArgumentParser):
    p.add_argument("fmu", help="built FMU name (e.g. Frame) or path")

    def run(a):
        from .fmu_files import model_description, resolve_fmu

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


def _load_commands() -> None:
    """Import the modules that register further commands: commands.py and cmd_*.py."""
    import importlib
    import pkgutil
    from pathlib import Path

    importlib.import_module(f"{__package__}.commands")
    for m in sorted(pkgutil.iter_modules([str(Path(__file__).parent)]), key=lambda m: m.name):
        if m.name.startswith("cmd_"):
            importlib.import_module(f"{__package__}.{m.name}")


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``mdof``; returns the exit code (2 for bad input)."""
    _load_commands()
    parser = argparse.ArgumentParser(prog="mdof", description=__doc__)
    sub = parser.add_subparsers(dest="cmd", metavar="COMMAND")
    runners = {}
    for name, (help_, fn) in COMMANDS.items():
        runners[name] = fn(sub.add_parser(name, help=help_, description=help_))
    a = parser.parse_args(argv)
    if a.cmd is None:
        a = parser.parse_args(["run", *(argv or [])])
    try:
        return int(runners[a.cmd](a) or 0)
    except MdofError as exc:
        print(f"mdof: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("mdof: interrupted", file=sys.stderr)
        return 130
