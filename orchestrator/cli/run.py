"""``mdof run`` (a scenario, or the report's experiment set) and ``mdof scenarios``."""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path

from orchestrator.cli.arguments import Assignment, Folder, Number, Scenario
from orchestrator.cli.fmus import add_fmus, chosen
from orchestrator.cli.registry import command
from orchestrator.cosim.realtime import FACTOR_MAX, FACTOR_MIN
from orchestrator.errors import MdofError


@command("run", "run a scenario (no scenario: the report's experiment set)")
def _run(p: argparse.ArgumentParser):
    p.add_argument("scenario", nargs="?", type=Scenario(),
                   help="shipped scenario name or TOML path")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   type=Assignment(), help="override: comp.param=V, experiment.stop=V, delay.comp.input=V, "
                        "comp.step_multiple=N, SET.param=V (see docs/scenarios.md)")
    p.add_argument("--out", type=Folder(), help="output folder (default: "
                   "results/<scenario>-<time>)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_fmus(p, batch=False)
    p.add_argument("--engine", choices=("c", "python"), default=None,
                   help="stepping engine: c (compiled, the default) or python (the reference "
                        "loop); docs/master.md")
    p.add_argument("--realtime", nargs="?", type=Number(FACTOR_MIN, FACTOR_MAX), const=1.0,
                   default=None, metavar="FACTOR", help="pace the run: FACTOR simulated s per "
                   f"wall s, {FACTOR_MIN:g} to {FACTOR_MAX:g} (default 1.0); lateness statistics "
                   "in summary.json (docs/master.md)")
    p.add_argument("--realtime-priority", action="store_true",
                   help="with --realtime: ask for SCHED_FIFO and mlockall (one line if refused)")

    def run(a):
        if a.scenario is None:
            return _report(a)
        from orchestrator.analysis.stability import preflight
        from orchestrator.cosim import interrupt
        from orchestrator.cosim.master import run as run_scenario
        from orchestrator.cosim.output import CsvSink, claim
        from orchestrator.cosim.resolve import check_parameter_names
        from orchestrator.cosim.results import default_out
        from orchestrator.cosim.scenario import load
        from orchestrator.errors import DIVERGED, Interrupted

        s = load(a.scenario, a.sets)
        if a.realtime_priority and a.realtime is None:
            raise MdofError("--realtime-priority needs --realtime")
        check_parameter_names(s)  # names and ranges, before any output exists
        with claim(Path(a.out) if a.out else default_out(s.name)) as held:
            if chosen(a, batch=False) == "native":
                from orchestrator.cosim.resolve import as_native

                s = as_native(s)
            with warnings.catch_warnings():  # numpy's notices on values the run then refuses
                warnings.simplefilter("ignore", RuntimeWarning)  # (ground.scale=inf: exit 2)
                pre = preflight(s)
            if pre["warning"]:
                print(pre["warning"], file=sys.stderr, flush=True)
            res = run_scenario(s, progress=False if a.no_progress else None,
                               sink=CsvSink(held.out), realtime=a.realtime,
                               engine=a.engine, priority=a.realtime_priority)
            with interrupt.shielded():  # a second signal cannot cut summary.json short
                res.write_meta(held.out)
                _add_verdicts(held.out / "summary.json", pre, res)
        out = held.out
        summ = res.summary()
        print(f"{s.name}: {res.steps} steps in {res.wall_time_s:.2f} s "
              f"(realtime factor {summ['realtime_factor'] or 0:.1f}); results in {out}")
        peaks = {n: v["peak"] for n, v in summ["variables"].items()
                 if n.split(".", 1)[-1][:2] in ("x[", "a[") and "peak" in v}
        for n, v in peaks.items():
            print(f"  peak |{n}| = {v:.6g}")
        if res.realtime is not None:
            rt = res.realtime
            print(f"  paced at {rt['factor']:g}: lateness mean {rt['lateness_mean_ms']:.3f} ms, "
                  f"p99 {rt['lateness_p99_ms']:.3f} ms, max {rt['lateness_max_ms']:.3f} ms; "
                  f"{rt['missed_deadlines']} missed deadlines; achieved factor "
                  f"{rt['achieved_factor'] or 0:.4f}")
        if res.status == "interrupted":
            raise Interrupted(interrupt.requested() or 2,
                              f"{res.message}; {summ['rows']} rows written to {out}")
        if res.terminated:
            print(f"mdof: {res.terminated}", file=sys.stderr)
        elif res.message:
            print(f"mdof: {'diverged' if res.diverged else 'error'}: {res.message}",
                  file=sys.stderr)
            return DIVERGED if res.diverged else MdofError.exit_code
        return 0

    return run


def _add_verdicts(path: Path, pre: dict, res) -> None:
    """summary.json's ``stability``: the predicted verdict (mdof analyze) beside the run's."""
    from orchestrator.files import write_json

    summ = json.loads(path.read_text())
    summ["stability"] = {"predicted": None if pre["stable"] is None else
                         ("stable" if pre["stable"] else "unstable"),
                         "predicted_least_decaying": pre.get("least_decaying"),
                         "predicted_spectral_radius": pre.get("spectral_radius"),
                         "simulated": {"diverged": "diverged", "error": "failed",
                                       "interrupted": "interrupted"}.get(res.status, "finished"),
                         **({"reason": pre["reason"]} if pre.get("reason") else {})}
    write_json(path, summ)


def _report(a) -> int:
    """``mdof run`` without a scenario: the report's experiment set."""
    from orchestrator.study.report import build_report

    out = Path(a.out) if a.out else Path("results")
    if a.sets:
        raise MdofError("--set needs a scenario: mdof run SCENARIO --set KEY=VALUE")
    if a.realtime is not None:
        raise MdofError("--realtime needs a scenario: mdof run SCENARIO --realtime FACTOR (the "
                        "report's experiment set is not paced)")
    build_report(out, progress=not a.no_progress, fmus=chosen(a))
    print(f"report: {out / 'report.md'} (also report.html, report.json)")
    return 0


@command("scenarios", "list the shipped scenarios (--show NAME: one, connections expanded)")
def _scenarios(p: argparse.ArgumentParser):
    p.add_argument("--json", action="store_true")
    p.add_argument("--show", type=Scenario(), metavar="SCENARIO",
                   help="print one scenario's components and its connections as the master "
                        "makes them (vector connections expanded, docs/scenarios.md)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   type=Assignment(), help="with --show: override, as for mdof run")

    def run(a):
        from orchestrator.cosim.scenario import list_scenarios, load

        if a.sets and a.show is None:
            raise MdofError("--set needs --show SCENARIO")
        if a.show is not None:
            return _show(load(a.show, a.sets), a.json)
        rows = []
        for name in list_scenarios():
            try:
                rows.append((name, load(name).description))
            except MdofError as exc:
                rows.append((name, f"(invalid: {exc})"))
        if a.json:
            from orchestrator.files import json_text

            print(json_text(dict(rows), indent=2))
        else:
            for name, desc in rows:
                print(f"{name:<34} {desc}")
        return 0

    return run


def _show(s, as_json: bool) -> int:
    """``mdof scenarios --show``: the components and the scalar connections of ``s``."""
    if as_json:
        from orchestrator.files import json_text

        d = s.to_dict()
        print(json_text({k: d[k] for k in ("name", "description", "components", "connections")},
                        indent=2))
        return 0
    print(f"{s.name}: {s.description}")
    print("components:")
    for c in s.components.values():
        print(f"  {c.name:<14} {c.fmu}")
    print(f"connections ({len(s.connections)}):")
    for c in s.connections:
        print(f"  {c.label}" + (f"  (delay {c.delay:g} s)" if c.delay else ""))
    return 0
