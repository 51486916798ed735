"""``mdof calibrate``: fit scenario parameters to measured peaks and rms values."""

from __future__ import annotations

import argparse
from pathlib import Path

from orchestrator.cli.arguments import (
    MAX_WORKERS,
    Address,
    Assignment,
    Fit,
    Folder,
    Number,
    Scenario,
    Targets,
)
from orchestrator.cli.fmus import add_fmus, chosen
from orchestrator.cli.registry import command


@command("calibrate", "model updating: fit parameters to measured peaks/rms (docs/calibration.md)")
def _calibrate(p: argparse.ArgumentParser):
    p.add_argument("scenario", type=Scenario(), help="shipped scenario name or TOML path")
    p.add_argument("--targets", required=True, metavar="FILE", type=Targets(),
                   help="CSV variable,metric,value,weight (metric peak or rms, SI); a shipped "
                        "name such as table-5-iii-uncontrolled also works")
    p.add_argument("--fit", dest="fits", action="append", default=[], metavar="PARAM=LO:HI",
                   type=Fit(), help="a fitted parameter by its --set name and bounds "
                   "(optionally :START), e.g. frame.K[1,1]=1e6:1e7; keys joined by commas share "
                   "one value; repeat for several (docs/calibration.md)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   type=Assignment(), help="override applied to every run (docs/scenarios.md)")
    p.add_argument("--workers", type=Number(1, MAX_WORKERS, integer=True), default=1,
                   help="Dask worker processes for the runs (default 1: in this process)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", type=Address(),
                   help="an existing Dask cluster")
    p.add_argument("--max-evaluations", type=Number(1, 100_000, integer=True), default=40,
                   help="the optimizer's limit of residual evaluations (default 40)")
    p.add_argument("--out", type=Folder(), help="output folder (default: "
                   "results/calibrate-<scenario>-<time>)")
    p.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")
    add_fmus(p)

    def run(a):
        from orchestrator.cosim.results import default_out
        from orchestrator.study.calibration import TARGETS, calibrate

        targets = Path(a.targets)
        if not targets.is_file() and (TARGETS / f"{a.targets}.csv").is_file():
            targets = TARGETS / f"{a.targets}.csv"
        out = Path(a.out) if a.out else default_out(f"calibrate-{Path(a.scenario).stem}")
        cal = calibrate(a.scenario, targets, a.fits, a.sets, workers=a.workers, out=out,
                        progress=not a.no_progress, max_evaluations=a.max_evaluations,
                        scheduler=a.scheduler, fmus=chosen(a))
        print(cal.summary())
        print(f"\ncalibration.json, convergence.png and parameter-set-*.toml in {out}")
        return 0

    return run
