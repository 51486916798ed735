"""``--fmus pythonfmu|native`` (and ``--native``, its shorthand) of the batch jobs."""

from __future__ import annotations

import argparse
import sys

from orchestrator.errors import MdofError


def add_fmus(p: argparse.ArgumentParser, batch: bool = True, native: bool = True) -> None:
    """The FMU build switch; ``batch``: the default is native when a C compiler is present."""
    default = ("default: native when a C compiler is present, else pythonfmu" if batch
               else "default: pythonfmu, the design card's build, for a scenario; native when "
                    "a C compiler is present for the report (no scenario)")
    p.add_argument("--fmus", choices=("pythonfmu", "native"), default=None,
                   help=f"the FMUs that run ({default}; native: docs/native.md)")
    if native:
        p.add_argument("--native", action="store_true", help="shorthand for --fmus native")


def chosen(a: argparse.Namespace, batch: bool = True) -> str:
    """The build of ``a`` (``--fmus``, ``--native``); a batch job's default, with one line
    on stderr when it falls back to the pythonfmu FMUs."""
    from orchestrator.cosim.resolve import choose_build

    want = a.fmus
    if getattr(a, "native", False):
        if want == "pythonfmu":
            raise MdofError("--native and --fmus pythonfmu contradict each other")
        want = "native"
    if want is None and not batch:
        return "pythonfmu"
    build, note = choose_build(want)
    if note:
        print(f"mdof: {note}", file=sys.stderr, flush=True)
    return build
