"""``mdof build3``: every FMU as FMI 3.0 (pythonfmu3) into fmus/fmi3/."""

from __future__ import annotations

import argparse
import sys

from orchestrator.cli.registry import command


@command("build3", "build every FMU as FMI 3.0 into fmus/fmi3/")
def _build3(p: argparse.ArgumentParser):
    p.add_argument("models", nargs="*", help="only these models (default: all)")
    p.add_argument("--dest", help="output folder (default: fmus/fmi3/)")

    def run(a):
        import time

        from orchestrator.build.fmi3 import build_all3
        from orchestrator.errors import MdofError

        t0 = time.perf_counter()
        try:
            out = build_all3(a.dest, a.models or None)
        except KeyError as exc:
            raise MdofError(str(exc.args[0])) from None
        for f in out:
            print(f"built {f}")
        print(f"{len(out)} FMI 3.0 FMUs in {time.perf_counter() - t0:.1f} s; they run in a host "
              f"process that has loaded libpython {sys.version_info.major}."
              f"{sys.version_info.minor} (a Python host, or a C host with libpython preloaded) "
              "with numpy and scipy; in a scenario name them fmi3:MODEL")
        return 0

    return run
