"""The ``mdof`` command line. Each command module registers its commands
(:mod:`orchestrator.cli.registry`); this module imports every one of them explicitly."""

from __future__ import annotations

import argparse
import sys

from orchestrator.cli import analyze, build, calibrate, design, run, ssp, study, sweep
from orchestrator.cli.registry import COMMANDS
from orchestrator.errors import MdofError

_MODULES = (analyze, build, calibrate, design, run, ssp, study, sweep)  # for their registrations
DESCRIPTION = ("FMI co-simulation of the NCEER-88-0025 active tendon laboratory: build the FMUs, "
               "run scenarios and the report's experiment set, sweeps and studies.")


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``mdof``; returns the exit code (2 for bad input)."""
    parser = argparse.ArgumentParser(prog="mdof", description=DESCRIPTION)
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
