"""``mdof study ioc`` (the Fig. 5-11 parameter study and the Table 5-III comparison) and
``mdof study beyond-yield``; each study takes its own options (:data:`OPTIONS`)."""

from __future__ import annotations

import argparse
import os
import shutil
import sys
from collections.abc import Callable
from pathlib import Path

from orchestrator.cli.arguments import (
    MAX_WORKERS,
    Address,
    Assignment,
    Folder,
    Items,
    Number,
    Numbers,
)
from orchestrator.cli.fmus import add_fmus, chosen
from orchestrator.cli.registry import command
from orchestrator.cosim.results import default_out
from orchestrator.errors import MdofError
from orchestrator.study.ioc_study import (
    ALGORITHMS,
    FIG_BETA,
    FIG_QR,
    plot_study,
    run_study,
    study_points,
    table_5_iii,
    table_markdown,
)


def _ioc(a: argparse.Namespace) -> int:
    if a.table:
        given = [o for o, v in (("--qr", a.qr), ("--beta", a.beta), ("--jobs", a.jobs is not None),
                                ("--scheduler", a.scheduler),
                                ("--algorithms", a.algorithms is not None)) if v]
        if given:
            raise MdofError(f"{given[0]} is for the Fig. 5-11 study, not --table (the Table "
                            "5-III comparison runs the three ioc-*-35ms scenarios as they are)")
    from orchestrator.cosim.output import make_folder
    from orchestrator.cosim.probe import probe

    sets = list(a.sets)
    if a.dt is not None:
        sets.append(f"controller.dt={a.dt!r}")
    if a.stop is not None:
        sets.append(f"experiment.stop={a.stop!r}")
    fmus = chosen(a)
    for scn in dict.fromkeys(ALGORITHMS.values()):  # a bad --set: refused before the study
        probe(scn, sets, fmus=fmus)

    out = Path(a.out) if a.out else default_out("study-ioc")
    make_folder(out)
    if a.table:
        tab = table_5_iii(sets, fmus)
        text = table_markdown(tab)
        (out / "table_5_iii.md").write_text(f"On the {fmus} FMUs.\n\n{text}\n")
        print(text)
        print(f"\nTable 5-III comparison on the {fmus} FMUs in {out / 'table_5_iii.md'}")
        return 0
    pts = study_points(a.qr or FIG_QR, a.beta or FIG_BETA, a.algorithms or list(ALGORITHMS),
                       sets)
    jobs = a.jobs or min(2, os.cpu_count() or 1)
    shutil.rmtree(out / "sweep", ignore_errors=True)  # the sweep's files of an earlier study
    df = run_study(pts, jobs, sets, scheduler=a.scheduler, out=out / "sweep", fmus=fmus)
    df.to_csv(out / "fig5_11.csv", index=False)
    plot_study(df, out / "fig5_11.png")
    print(f"{len(df)} points on the {fmus} FMUs")
    cols = ["panel", "algorithm", "Q_over_R_report", "beta", "status", "efficiency_pct",
            "force_pct"]
    print(df[cols].to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    print(f"\nFig. 5-11 in {out / 'fig5_11.png'} and {out / 'fig5_11.csv'}")
    failed = int((df["status"] != "ok").sum())
    if failed:
        print(f"mdof: {failed} of {len(df)} points did not finish (status in fig5_11.csv)",
              file=sys.stderr)
    return 1 if failed else 0


def _beyond_yield(a: argparse.Namespace) -> int:
    from orchestrator.cosim.output import make_folder
    from orchestrator.cosim.probe import probe
    from orchestrator.study.beyond_yield import CASES, SCALES, YIELD_SWEEP, markdown, study

    for scn in CASES.values():  # a bad --set: refused before the study
        probe(scn, list(a.sets))
    out = Path(a.out) if a.out else default_out("study-beyond-yield")
    make_folder(out)
    scales = tuple(a.scales) if a.scales else SCALES
    drifts = tuple(a.yield_drifts) if a.yield_drifts else YIELD_SWEEP
    result = study(out, scales, a.stop, drifts, list(a.sets))
    print(markdown(result))
    print(f"\nbeyond yield in {out / 'beyond_yield.md'}, {out / 'beyond_yield.json'} and "
          f"{out / 'loops.png'}")
    return 0


STUDIES: dict[str, Callable[[argparse.Namespace], int]] = {"ioc": _ioc,
                                                           "beyond-yield": _beyond_yield}
#: the options each study reads (the others are refused for it, not ignored)
COMMON = ("out", "stop", "sets")
OPTIONS = {"ioc": (*COMMON, "qr", "beta", "algorithms", "dt", "jobs", "scheduler", "table",
                   "fmus", "native"),
           "beyond-yield": (*COMMON, "scales", "yield_drifts")}


def _refuse_others(p: argparse.ArgumentParser, a: argparse.Namespace) -> None:
    """MdofError, one line, for the first option given that study ``a.study`` does not read."""
    for act in p._actions:
        if act.option_strings and act.dest not in OPTIONS[a.study] and act.dest != "help" \
                and getattr(a, act.dest) != act.default:  # None / False: not given
            owner = [n for n, opts in OPTIONS.items() if act.dest in opts]
            raise MdofError(f"{act.option_strings[0]} is an option of mdof study "
                            f"{' / '.join(owner)}, not of {a.study}")


@command("study", "parameter studies: 'ioc' = Fig. 5-11 (and --table: Table 5-III); "
                  "'beyond-yield' = the controllers on the yielding frame (NonlinearFrame)")
def _study(p: argparse.ArgumentParser):
    p.add_argument("study", choices=sorted(STUDIES), help="which study")
    p.add_argument("--out", type=Folder(), help="output folder (default: results/study-ioc-<time>)")
    p.add_argument("--qr", type=Numbers(0.0, 1e12, above=True),
                   help="Q/R values of panel (a), lb^2 s^2/in^2, comma-separated "
                        "(default: 7 from 5e3 to 5e6, log)")
    p.add_argument("--beta", type=Numbers(0.0, 1.0),
                   help="beta values of panel (b), comma-separated (default: 0,0.25,0.5,0.75,1)")
    p.add_argument("--algorithms", type=Items(list(ALGORITHMS)),
                   help="comma-separated subset of open, open-closed, closed (default: all)")
    p.add_argument("--dt", type=Number(1e-4, 10.0, unit="s"),
                   help="the Δt in the gain (s; default: the scenarios' 0.02)")
    p.add_argument("--stop", type=Number(0.0, 1e5, above=True, unit="s"),
                   help="stop time (s; default: the whole record)")
    p.add_argument("--jobs", type=Number(0, MAX_WORKERS, integer=True),
                   help="local worker processes (default: 2)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", type=Address(),
                   help="run the points on an existing Dask cluster (see mdof sweep)")
    p.add_argument("--scales", type=Numbers(0.0, 100.0, above=True),
                   help="beyond-yield: El Centro scales, comma-separated (default: 0.25,0.5,1)")
    p.add_argument("--yield-drifts", type=Numbers(0.0, 10.0, above=True),
                   help="beyond-yield: yield drifts of the sweep (m), comma-separated "
                        "(default: 0.006,0.008,0.01,0.012)")
    p.add_argument("--table", action="store_true",
                   help="instead: the Table 5-III comparison of the three ioc-*-35ms scenarios")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   type=Assignment(), help="override applied to every run (docs/scenarios.md)")
    add_fmus(p)

    def run(a):
        _refuse_others(p, a)
        return STUDIES[a.study](a)

    return run
