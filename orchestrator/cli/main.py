"""The ``mdof`` command line. Each command module registers its commands
(:mod:`orchestrator.cli.registry`); this module imports every one of them explicitly.

Exit codes (one table for every command): :mod:`orchestrator.errors`.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import traceback
from collections.abc import Callable
from pathlib import Path

from orchestrator import environment, errors
from orchestrator.cli import (
    analyze,
    build,
    building,
    calibrate,
    design,
    robust,
    run,
    ssp,
    study,
    sweep,
)
from orchestrator.cli.registry import COMMANDS
from orchestrator.cosim import interrupt
from orchestrator.errors import Interrupted, MdofError

_MODULES = (analyze, build, building, calibrate, design, robust, run, ssp, study,  # for their
            sweep)  # registrations
DESCRIPTION = ("FMI co-simulation of the NCEER-88-0025 active tendon laboratory: build the FMUs, "
               "run scenarios and the report's experiment set, sweeps and studies.")


def _traceback_file(out: str | None) -> Path:
    """Write the current exception's traceback into ``out`` (if it is a folder we can write)
    or a temporary folder; returns the file."""
    text = traceback.format_exc()
    if out:
        try:
            p = Path(out) / "mdof_traceback.txt"
            if p.parent.is_dir():
                p.write_text(text)
                return p
        except OSError:
            pass
    fd, name = tempfile.mkstemp(prefix="mdof_traceback_", suffix=".txt")
    with open(fd, "w") as f:
        f.write(text)
    return Path(name)


class UsageError(Exception):
    """A command line argparse refuses: the one line to print."""


class Parser(argparse.ArgumentParser):
    """argparse, its refusals one line (``mdof run: error: ...``) and exit code 2 from
    :func:`main`, not a usage block and SystemExit."""

    def error(self, message: str):  # type: ignore[override]
        raise UsageError(f"{self.prog}: error: {message} (see {self.prog} --help)")


def parser() -> tuple[argparse.ArgumentParser, dict[str, Callable]]:
    """The ``mdof`` parser, from the registry, and each command's runner by name."""
    p = Parser(prog="mdof", description=DESCRIPTION)
    sub = p.add_subparsers(dest="cmd", metavar="COMMAND")
    runners = {}
    for name, (help_, fn) in COMMANDS.items():
        runners[name] = fn(sub.add_parser(name, help=help_, description=help_))
    return p, runners


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``mdof``; returns the exit code (:mod:`orchestrator.errors`)."""
    p, runners = parser()
    try:
        a = p.parse_args(argv)
        if a.cmd is None:
            a = p.parse_args(["run", *(argv or [])])
    except UsageError as exc:
        print(exc, file=sys.stderr)
        return errors.BAD_INPUT
    try:
        environment.check()  # once, before any output exists
    except MdofError as exc:
        print(f"mdof: error: {exc}", file=sys.stderr)
        return exc.exit_code
    try:
        with interrupt.handled():
            code = int(runners[a.cmd](a) or 0)
            interrupt.check()
            return code
    except MdofError as exc:
        print(f"mdof: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except Interrupted as exc:
        print(f"mdof: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("mdof: interrupted by SIGINT", file=sys.stderr)
        return errors.SIGINT
    except Exception as exc:
        where = _traceback_file(getattr(a, "out", None))
        print(f"mdof: internal error: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
              f" (full traceback in {where})", file=sys.stderr)
        return errors.INTERNAL
