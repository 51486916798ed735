"""``mdof build``, ``mdof build3`` and ``mdof info``."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

from orchestrator.cli.arguments import Assignment, Fmu, Folder, Model, Scenario
from orchestrator.cli.registry import command
from orchestrator.errors import MdofError


def _check_dest(dest: str | None) -> None:
    """``--dest`` checked (and made) before anything is built: not a file, not under one,
    writable (:func:`orchestrator.cosim.output.make_folder`)."""
    if dest:
        from orchestrator.cosim.output import make_folder

        make_folder(dest, "--dest")


def _builder(p: argparse.ArgumentParser, dest: str, build: Callable, what: str,
             where: Callable[[], str]) -> Callable:
    p.add_argument("models", nargs="*", type=Model(), help="only these models (default: all)")
    p.add_argument("--dest", type=Folder(), help=f"output folder (default: {dest})")

    def run(a):
        t0 = time.perf_counter()
        _check_dest(a.dest)
        try:
            out: list[Path] = build(a.dest, a.models or None)
        except KeyError as exc:
            raise MdofError(str(exc.args[0])) from None
        for f in out:
            print(f"built {f}")
        print(f"{len(out)} {what} in {time.perf_counter() - t0:.1f} s; {where()}")
        _requires_note(out)
        return 0

    return run


def _requires_note(out: list[Path]) -> None:
    """One line per built model that needs a distribution besides numpy and scipy: found in
    this Python (its version), or missing here (how to install it)."""
    from orchestrator.export.models import all_cores
    from orchestrator.export.shim import installed_version

    built = {f.stem for f in out}
    for core in all_cores():
        if core.MODEL in built and core.REQUIRES:
            have = {n: installed_version(n) for n in core.REQUIRES}
            missing = core.missing_requirements()
            if missing:
                print(f"{core.MODEL} needs {', '.join(missing)} in the host's Python, not "
                      "installed here: pip install 'mdof-active-control[opensees]'")
            else:
                print(f"{core.MODEL} runs with "
                      f"{', '.join(f'{n} {v}' for n, v in have.items())} of this Python; "
                      "a host's Python without it cannot run it")


def _build_fmi2(dest, models):
    from orchestrator.export.fmi2 import build_all

    return build_all(dest, models)


def _build_fmi3(dest, models):
    from orchestrator.export.fmi3 import build_all3

    return build_all3(dest, models)


def _shim_describe(fmi: int) -> str:
    from orchestrator.export.shim import describe

    return describe(fmi)


def _shim() -> str:
    return _shim_describe(2)


@command("build", "build every FMU into fmus/ (--native: C FMUs into fmus/native/)")
def _build(p: argparse.ArgumentParser):
    p.add_argument("--native", action="store_true",
                   help="native FMI 2.0 and 3.0 FMUs (libc and libm only, docs/native.md) into "
                        "fmus/native/ and fmus/native/fmi3/")
    p.add_argument("--scenario", type=Scenario(), help="with --native: every component of this "
                   "scenario at its resolved parameters and step, into fmus/native/<name>/")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   type=Assignment(), help="with --scenario: overrides, as for mdof run (the "
                   "models' own FMUs are built at their defaults: --set needs --scenario)")
    p.add_argument("--me", action="store_true",
                   help="with --native: the continuous plant (Frame, ActiveTendon, Sensors, "
                        "Butterworth, Butterworth6) as Model Exchange FMUs into "
                        "fmus/native/me/ and fmus/native/me/fmi3/")
    plain = _builder(p, "fmus/", _build_fmi2, "FMUs", _shim)

    def run(a):
        if not a.native:
            if a.scenario or a.sets or a.me:
                raise MdofError("--scenario, --set and --me need --native")
            return plain(a)
        if a.sets and not a.scenario:
            raise MdofError(f"--set {a.sets[0]}: needs --scenario: mdof build --native builds "
                            "each model at its default parameters; --scenario SCENARIO --set "
                            "KEY=VALUE builds a scenario's components at its values")
        if a.scenario and a.models:
            raise MdofError(f"--scenario {a.scenario} builds every component of the scenario: "
                            f"give it or models ({' '.join(a.models)}), not both")
        _check_dest(a.dest)
        t0 = time.perf_counter()
        if a.me:
            if a.scenario:
                raise MdofError("--me builds the models at their defaults: no --scenario")
            from orchestrator.export.native_me import build_all_me

            try:
                out = build_all_me(a.dest, a.models or None)
            except KeyError as exc:
                raise MdofError(str(exc.args[0])) from None
            for f in out:
                print(f"built {f}")
            print(f"{len(out)} native Model Exchange FMUs in {time.perf_counter() - t0:.1f} s"
                  f"{_left_out()} (docs/native.md, Model Exchange)")
            return 0
        if a.scenario:
            out = _build_native_scenario(a.scenario, a.sets, a.dest)
        else:
            from orchestrator.export.native import build_all_native

            try:
                out = build_all_native(a.dest, a.models or None)
            except KeyError as exc:
                raise MdofError(str(exc.args[0])) from None
        for f in out:
            print(f"built {f}")
        print(f"{len(out)} native FMUs in {time.perf_counter() - t0:.1f} s{_left_out()}; they "
              "need only libc and libm (docs/native.md); in a scenario name them native:MODEL")
        return 0

    return run


def _left_out() -> str:
    """The cross platforms whose compile failed (warned above), for the closing line."""
    from orchestrator.export.native import cross_failures, host_target

    failed = cross_failures()
    return (f" ({host_target().fmi2} binaries only: the {', '.join(failed)} compile failed, "
            "warning above)") if failed else ""


def _build_native_scenario(scenario: str, sets: list[str], dest: str | None) -> list[Path]:
    from orchestrator.cosim.resolve import check_parameter_names, model_of, native_fmu
    from orchestrator.cosim.scenario import load
    from orchestrator.export.native import native_dir

    s = load(scenario, sets)
    check_parameter_names(s)
    folder = Path(dest) if dest else native_dir() / s.name
    out = []
    for name, comp in s.components.items():
        model = model_of(comp.fmu)
        if model is None:
            print(f"mdof: {name}: {comp.fmu} is not a model of this source tree: skipped",
                  file=sys.stderr)
            continue
        out.append(native_fmu(s, name, model, comp.parameters, comp.step_multiple, False, folder))
        out.append(folder / "fmi3" / f"{name}.fmu")
    return out


@command("build3", "build every FMU as FMI 3.0 into fmus/fmi3/")
def _build3(p: argparse.ArgumentParser):
    return _builder(p, "fmus/fmi3/", _build_fmi3, "FMI 3.0 FMUs",
                    lambda: f"{_shim_describe(3)}; in a scenario name them fmi3:MODEL")


@command("info", "list an FMU's variables (like fmpy info)")
def _info(p: argparse.ArgumentParser):
    p.add_argument("fmu", type=Fmu(), help="built FMU name (e.g. Frame) or path")

    def run(a):
        from orchestrator.cosim.resolve import resolve_fmu
        from orchestrator.host.archive import model_description

        path = resolve_fmu(a.fmu)
        md = model_description(path)
        iface = md.coSimulation or md.modelExchange
        kinds = " and ".join(k for k, i in (("co-simulation", md.coSimulation),
                                            ("model exchange", md.modelExchange)) if i)
        print(f"Model      {md.modelName} ({path})\nFMI        {md.fmiVersion} {kinds}, "
              f"identifier {iface.modelIdentifier if iface else '-'}\nGUID       {md.guid}\n"
              f"Description {md.description or ''}")
        de = md.defaultExperiment
        if de:
            print(f"Experiment start {de.startTime}, stop {de.stopTime}, step {de.stepSize}")
        print(f"\n{'name':<22} {'causality':<20} {'type':<8} {'unit':<7} {'start':>14}  "
              f"{'range':<22} description")
        for v in md.modelVariables:
            start = "" if v.start is None else str(v.start)
            lo, hi = ("-inf" if v.min is None else f"{float(v.min):g}",
                      "inf" if v.max is None else f"{float(v.max):g}")
            shown = "" if v.min is None and v.max is None else f"[{lo}, {hi}]"  # FMI min / max
            print(f"{v.name:<22} {v.causality:<20} {v.type:<8} {v.unit or '':<7} "
                  f"{start:>14}  {shown:<22} {v.description or ''}")
        return 0

    return run
