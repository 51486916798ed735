"""``mdof sweep``: run a parameter sweep on Dask distributed (docs/sweeps.md)."""

from __future__ import annotations

import argparse

from orchestrator.cli.arguments import MAX_WORKERS, Address, Assignment, Folder, Number, SweepFile
from orchestrator.cli.fmus import add_fmus, chosen
from orchestrator.cli.registry import command


@command("sweep", "run a parameter sweep (grid or zip of --set axes) on Dask distributed")
def _sweep(p: argparse.ArgumentParser):
    p.add_argument("sweep", nargs="?", type=SweepFile(),
                   help="shipped sweep name or TOML path (none: list them)")
    p.add_argument("--out", type=Folder(), help="results folder (default: results/<sweep>-<time>)")
    p.add_argument("--workers", type=Number(0, MAX_WORKERS, integer=True), default=None, metavar="N",
                   help="worker processes of the embedded LocalCluster (default: one per core; "
                        "0: run in this process)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", type=Address(),
                   help="run on an existing Dask cluster instead")
    p.add_argument("--resume", action="store_true",
                   help="skip the points already done in --out (default: the latest run)")
    p.add_argument("--outputs", action="store_true",
                   help="also write each point's time series (points/<id>.parquet)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   type=Assignment(), help="override applied to every point (before the axes)")
    p.add_argument("--max-points", type=Number(1, 10_000_000, integer=True), default=None, metavar="N",
                   help="refuse sweeps of more points than this (default 100000)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_fmus(p)

    def run(a):
        from orchestrator.sweep import engine as sw

        if a.sweep is None:
            given = [o for o, v in (("--out", a.out), ("--workers", a.workers is not None),
                                    ("--scheduler", a.scheduler), ("--resume", a.resume),
                                    ("--outputs", a.outputs), ("--set", a.sets),
                                    ("--max-points", a.max_points)) if v]
            if given:
                from orchestrator.errors import MdofError

                raise MdofError(f"{given[0]} needs a sweep: mdof sweep SWEEP {given[0]} ... "
                                "(mdof sweep alone lists the shipped sweeps)")
            for name in sw.list_sweeps():
                s = sw.load(name)
                print(f"{name:<24} {len(s.points):>4} points  {s.description}")
            return 0
        s = sw.load(a.sweep, a.sets, **({"max_points": a.max_points} if a.max_points else {}))
        if a.sets:  # a --set every point takes: refused before the sweep if the models do
            from orchestrator.cosim.probe import probe

            for scn in dict.fromkeys(p.scenario for p in s.points if p.scenario):
                probe(scn, a.sets)
        fmus = chosen(a)
        res = sw.run(s, out=a.out, workers=a.workers, scheduler=a.scheduler, resume=a.resume,
                     outputs=a.outputs, progress=False if a.no_progress else None, fmus=fmus)
        counts = ", ".join(f"{n} {k}" for k, n in sorted(res.counts.items()))
        print(f"{s.name}: {len(s.points)} points ({counts}); {res.ran} runs in "
              f"{res.wall_time_s:.1f} s on the {fmus} FMUs; table in "
              f"{res.out / 'results.csv'} and .parquet")
        failed = res.table[res.table["status"] != "ok"]
        for _, row in failed.head(10).iterrows():
            print(f"  point {row['point']} {row['status']}: {row['error']}")
        if len(failed) > 10:
            print(f"  ... {len(failed) - 10} more in results.csv")
        bad_ref = res.table[res.table["reference_status"].notna()
                            & (res.table["reference_status"] != "ok")]
        for rid, grp in bad_ref.groupby("reference"):
            print(f"  reference run {rid} {grp['reference_status'].iloc[0]}: points "
                  f"{', '.join(str(p) for p in grp['point'][:10])}"
                  f"{' ...' if len(grp) > 10 else ''} have no reductions (references.csv)")
        return 1 if (res.table["status"].isin(["failed", "missing"]).any()
                     or len(bad_ref)) else 0

    return run
