"""The model against measurement: nominal (Table 5-I), calibrated frame and calibrated
hydraulic actuator (control-structure interaction) beside Table 5-III.

The calibrated frame is a shipped parameter set (``orchestrator/parameter_sets/
calibrated-frame.toml``, fitted by ``mdof calibrate`` to Table 5-III's uncontrolled peaks). It
goes to the frame only: the controllers keep their design model (Table 5-I). The IOC runs
with it are the out-of-sample test of the calibration: their reductions were not fitted.
``docs/calibration.md`` discusses the result.

The calibrated actuator (``orchestrator/parameter_sets/calibrated-actuator.toml``, fitted with
``uncontrolled-as-run``, the frame at Table 5-I) is the hypothesis that control-structure
interaction explains the gap (``docs/models.md``); its rows use ``uncontrolled-as-run`` as the
uncontrolled run and the IOC scenarios with the set on the tendon.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol

import numpy as np

from orchestrator.cosim.parameter_sets import read_set

#: the shipped calibrated frame
CALIBRATED = "calibrated-frame"
#: the shipped calibrated actuator and the scenario it was fitted with
ACTUATOR = "calibrated-actuator"
AS_RUN = "uncontrolled-as-run"
#: Table 5-II's design damping of modes 1-3 (three controlled modes), %
TABLE_5_II_DAMPING = (12.77, 12.27, 5.45)
#: Table 5-III's algorithms: report key -> scenario
IOC = {"open": "ioc-open-35ms", "open-closed": "ioc-open-closed-35ms",
       "closed": "ioc-closed-35ms"}
RESPONSES = {"x": ("relative displacement", "in"), "drift": ("story drift", "in"),
             "a": ("absolute acceleration", "g")}
FLOORS = (1, 2, 3)


class Peaked(Protocol):
    """A run: anything with ``peak(variable)`` in SI (a Result, the report's Run)."""

    def peak(self, var: str) -> float: ...


def frame_overrides(name: str = CALIBRATED) -> list[str]:
    """The ``--set`` overrides that give the frame component a parameter set's values."""
    s = read_set(name)
    return [f"frame.{k}={v}" if isinstance(v, str) else f"frame.{k}={v!r}"
            for k, v in s["values"].items()]


def tendon_overrides(name: str = ACTUATOR) -> list[str]:
    """The ``--set`` overrides that give the tendon component a parameter set's values."""
    s = read_set(name)
    return [f"tendon.{k}={v}" if isinstance(v, str) else f"tendon.{k}={v!r}"
            for k, v in s["values"].items()]


def _unit(q: str) -> float:
    from fmu_kit.units import G0, INCH

    return G0 if q == "a" else INCH


def _reductions(r: Peaked, base: Peaked) -> dict[str, list[float]]:
    return {q: [100 * (1 - r.peak(f"frame.{q}[{i}]") / base.peak(f"frame.{q}[{i}]"))
                for i in FLOORS] for q in RESPONSES}


def compare(nominal: Mapping[str, Peaked], calibrated: Mapping[str, Peaked],
            csi: Mapping[str, Peaked] | None = None) -> dict[str, Any]:
    """Peaks and reductions of both models against Table 5-III.

    Parameters
    ----------
    nominal, calibrated : mapping
        ``"uncontrolled"`` and the :data:`IOC` scenario names -> runs.
    csi : mapping, optional
        The same for the calibrated actuator (``"uncontrolled"``: its ``uncontrolled-as-run``
        run); its rows are added as model ``"csi"``.

    Returns
    -------
    dict
        ``uncontrolled``: per ``q[i]`` the report's peak (report units) and each model's peak
        and difference (%); ``reductions``: per algorithm and ``q[i]`` the report's reduction
        and each model's, with the difference in points; ``summary``: per algorithm and model
        the mean absolute difference over the nine reductions and the floor-1 acceleration's.
    """
    from structure_fmu.report_numbers import TABLE_5_III

    models = {"nominal": nominal, "calibrated": calibrated, **({"csi": csi} if csi else {})}
    unc: dict[str, Any] = {}
    for q in RESPONSES:
        for i in FLOORS:
            rep = TABLE_5_III["uncontrolled"][q][i - 1]
            row: dict[str, float] = {"report": rep}
            for m, runs in models.items():
                v = runs["uncontrolled"].peak(f"frame.{q}[{i}]") / _unit(q)
                row[m] = v
                row[f"{m}_diff_pct"] = 100 * (v / rep - 1)
            unc[f"{q}[{i}]"] = row
    reds: dict[str, Any] = {}
    summary: dict[str, Any] = {}
    for alg, scn in IOC.items():
        rep = TABLE_5_III[alg]["red"]
        per: dict[str, Any] = {}
        ours = {m: _reductions(runs[scn], runs["uncontrolled"]) for m, runs in models.items()}
        for q in RESPONSES:
            for i in FLOORS:
                row = {"report": rep[q][i - 1]}
                for m in models:
                    row[m] = ours[m][q][i - 1]
                    row[f"{m}_diff"] = ours[m][q][i - 1] - rep[q][i - 1]
                per[f"{q}[{i}]"] = row
        reds[alg] = per
        summary[alg] = {m: {"mean_abs_diff": float(np.mean([abs(r[f"{m}_diff"])
                                                             for r in per.values()])),
                            "a1_diff": per["a[1]"][f"{m}_diff"],
                            "efficiency": float(np.mean([r[m] for r in per.values()]))}
                        for m in models}
        summary[alg]["report_efficiency"] = float(np.mean([r["report"] for r in per.values()]))
    return {"uncontrolled": unc, "reductions": reds, "summary": summary}


def fitted_parameters(name: str = CALIBRATED) -> dict[str, Any]:
    """A shipped set's fitted values with their intervals and verdicts (its ``[source]``)."""
    return dict(read_set(name)["source"].get("parameters", {}))


def markdown(cmp: Mapping[str, Any], name: str = CALIBRATED) -> str:
    """The report's "Model against measurement" section (without its heading)."""
    lines = [
        f"The nominal model (Table 5-I) and the calibrated frame (parameter set `{name}`, "
        "fitted by `mdof calibrate` to the uncontrolled peaks below; frame only, the "
        "controllers keep Table 5-I) beside Table 5-III. Fitted parameters (95 % intervals; "
        "a poorly identified value is a best fit, not a measurement; docs/calibration.md):", "",
        "| parameter | value | 95 % interval | verdict |", "|---|---|---|---|"]
    seen: set[str] = set()
    for p, info in fitted_parameters(name).items():
        group = info.get("fitted_as", p)
        if group in seen:
            continue
        seen.add(group)
        ci = info.get("ci95") or []
        ci_txt = f"{ci[0]:.4f} .. {ci[1]:.4f}" if len(ci) == 2 else "—"
        verdict = ("well identified" if info.get("identified")
                   else "poorly identified: " + "; ".join(info.get("reasons", [])))
        lines.append(f"| `{group}` | {info['value']:.4f} | {ci_txt} | {verdict} |")
    lines += ["", "Uncontrolled peaks (fitted): report | nominal (diff.) | calibrated (diff.)", "",
              "| response | floor | report | nominal | calibrated |", "|---|---|---|---|---|"]
    for q, (label, unit) in RESPONSES.items():
        for i in FLOORS:
            r = cmp["uncontrolled"][f"{q}[{i}]"]
            lines.append(f"| {label} ({unit}) | {i} | {r['report']:.4f} | {r['nominal']:.4f} "
                         f"({r['nominal_diff_pct']:+.1f} %) | {r['calibrated']:.4f} "
                         f"({r['calibrated_diff_pct']:+.1f} %) |")
    lines += ["", "IOC reductions (%, not fitted: the out-of-sample test): report | nominal "
              "(diff., points) | calibrated (diff., points)", "",
              "| algorithm | response | floor | report | nominal | calibrated |",
              "|---|---|---|---|---|---|"]
    for alg, per in cmp["reductions"].items():
        for q, (label, _) in RESPONSES.items():
            for i in FLOORS:
                r = per[f"{q}[{i}]"]
                lines.append(f"| {alg} | {label} | {i} | {r['report']:.1f} | {r['nominal']:.1f} "
                             f"({r['nominal_diff']:+.1f}) | {r['calibrated']:.1f} "
                             f"({r['calibrated_diff']:+.1f}) |")
    lines += ["", "| algorithm | mean abs. diff. nominal | calibrated | floor-1 acc. diff. "
              "nominal | calibrated | efficiency report | nominal | calibrated |",
              "|---|---|---|---|---|---|---|---|"]
    for alg, s in cmp["summary"].items():
        lines.append(f"| {alg} | {s['nominal']['mean_abs_diff']:.1f} | "
                     f"{s['calibrated']['mean_abs_diff']:.1f} | {s['nominal']['a1_diff']:+.1f} | "
                     f"{s['calibrated']['a1_diff']:+.1f} | {s['report_efficiency']:.1f} | "
                     f"{s['nominal']['efficiency']:.1f} | {s['calibrated']['efficiency']:.1f} |")
    return "\n".join(lines)


def lqr_damping(name: str = ACTUATOR) -> dict[str, list[float]]:
    """``mdof analyze``'s closed-loop damping (%) of modes 1-3 of ``lqr-3modes-35ms`` with the
    kinematic, the default hydraulic and the calibrated actuator."""
    from orchestrator.analysis.closed_loop import compose, make_parts
    from orchestrator.analysis.stability import loop_modes
    from orchestrator.cosim import scenario as sc

    out = {}
    for label, sets in {"kinematic": [], "hydraulic (defaults)": ["tendon.actuator=hydraulic"],
                        "hydraulic (calibrated)": tendon_overrides(name)}.items():
        s = sc.load("lqr-3modes-35ms", sets)
        parts = make_parts(s)
        lm = loop_modes(compose(s, parts), parts)
        out[label] = [float(-100 * v.real / abs(v)) for v in lm.mode_s]
    return out


def csi_markdown(cmp: Mapping[str, Any], lqr: Mapping[str, list[float]],
                 name: str = ACTUATOR) -> str:
    """The calibrated actuator's rows of "Model against measurement" (``cmp`` from
    :func:`compare` with ``csi``; ``lqr`` from :func:`lqr_damping`)."""
    lines = [
        f"**Control-structure interaction.** The frame at Table 5-I with no extra damping and the "
        f"hydraulic actuator (docs/models.md) holding a zero command, `{AS_RUN}`; its loop gain, "
        f"oil stiffness and leakage fitted to the same uncontrolled peaks (parameter set "
        f"`{name}`):", "",
        "| parameter | value | 95 % interval | verdict |", "|---|---|---|---|"]
    for p, info in fitted_parameters(name).items():
        ci = info.get("ci95") or []
        ci_txt = f"{ci[0]:.3g} .. {ci[1]:.3g}" if len(ci) == 2 else "—"
        verdict = ("well identified" if info.get("identified")
                   else "poorly identified: " + "; ".join(info.get("reasons", [])))
        lines.append(f"| `tendon.{p}` | {info['value']:.4g} | {ci_txt} | {verdict} |")
    lines += ["", "Uncontrolled peaks: report | nominal | calibrated frame | calibrated actuator "
              f"(`{AS_RUN}`), differences in %", "",
              "| response | floor | report | nominal | calibrated frame | calibrated actuator |",
              "|---|---|---|---|---|---|"]
    for q, (label, unit) in RESPONSES.items():
        for i in FLOORS:
            r = cmp["uncontrolled"][f"{q}[{i}]"]
            lines.append(f"| {label} ({unit}) | {i} | {r['report']:.4f} | "
                         + " | ".join(f"{r[m]:.4f} ({r[f'{m}_diff_pct']:+.1f} %)"
                                      for m in ("nominal", "calibrated", "csi")) + " |")
    lines += ["", "IOC reductions, out of sample (not fitted): mean absolute difference from "
              "Table 5-III over the nine reductions (points), floor-1 acceleration's difference, "
              "efficiency (%)", "",
              "| algorithm | nominal | calibrated frame | calibrated actuator | efficiency report "
              "| nominal | calibrated frame | calibrated actuator |",
              "|---|---|---|---|---|---|---|---|"]
    for alg, s in cmp["summary"].items():
        lines.append(f"| {alg} | " + " | ".join(
            f"{s[m]['mean_abs_diff']:.1f} ({s[m]['a1_diff']:+.1f})"
            for m in ("nominal", "calibrated", "csi"))
            + f" | {s['report_efficiency']:.1f} | "
            + " | ".join(f"{s[m]['efficiency']:.1f}" for m in ("nominal", "calibrated", "csi"))
            + " |")
    lines += ["", "LQR (`lqr-3modes-35ms`; Table 5-III has no LQR rows): `mdof analyze`'s "
              "closed-loop damping of modes 1-3 (%) against Table 5-II's design values "
              f"{' / '.join(f'{d:.2f}' for d in TABLE_5_II_DAMPING)} %. The design values are "
              "those of the continuous loop without delay or actuator; the analyzed loop has the "
              "35 ms delay with its phase-shift compensation and the actuator.", "",
              "| actuator | mode 1 | mode 2 | mode 3 |", "|---|---|---|---|"]
    for label, z in lqr.items():
        lines.append(f"| {label} | " + " | ".join(f"{v:.2f}" for v in z) + " |")
    return "\n".join(lines)


def csi_jobs(name: str = ACTUATOR, extra: Sequence[str] = ()
             ) -> list[tuple[str, tuple[str, ...], str]]:
    """(scenario, overrides, label) of the calibrated actuator's runs: ``uncontrolled-as-run``
    and the IOC scenarios with the set's values on the tendon."""
    ov = (*tendon_overrides(name), *extra)
    return [(AS_RUN, ov, "uncontrolled as run, calibrated actuator"),
            *[(scn, ov, f"IOC {alg}, calibrated actuator") for alg, scn in IOC.items()]]


def jobs(name: str = CALIBRATED, extra: Sequence[str] = ()) -> list[tuple[str, tuple[str, ...], str]]:
    """(scenario, overrides, label) of the calibrated runs: the uncontrolled and IOC scenarios
    with the set's values on the frame."""
    ov = (*frame_overrides(name), *extra)
    return [("uncontrolled", ov, "uncontrolled, calibrated frame"),
            *[(scn, ov, f"IOC {alg}, calibrated frame") for alg, scn in IOC.items()]]


def run_comparison(name: str = CALIBRATED, extra: Sequence[str] = ()) -> dict[str, Any]:
    """Run the uncontrolled and IOC scenarios with both models (8 runs, in this process)."""
    from orchestrator.cosim.master import run

    names = ["uncontrolled", *IOC.values()]
    nominal = {n: run(n, list(extra)) for n in names}
    calibrated = {scn: run(scn, list(ov)) for scn, ov, _ in jobs(name, extra)}
    return compare(nominal, calibrated)
