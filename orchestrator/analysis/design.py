"""The LqrController's design for Table 5-I as plain data: gains, closed-loop modes, and
with a delay the compensated law under the exact discrete loop (``mdof design lqr``), which is
the shipped LQR scenario composed by the engine of ``mdof analyze``."""

from __future__ import annotations

import numpy as np

from controller_fmu.lqr import design_lqr
from orchestrator.analysis.closed_loop import compose, make_parts
from orchestrator.analysis.stability import loop_modes
from orchestrator.cosim import scenario as sc
from orchestrator.errors import MdofError
from structure_fmu.structure import Structure


def design_report(modes: int, delay: float | None = None, measured: list[bool] | None = None,
                  step: float = 0.001, filter_: bool = False) -> dict:
    """The design (and, with ``delay``, the delayed-loop evaluation) as plain data.

    Keys: ``gain`` (6, report units = SI), ``frequency_hz`` (3), ``damping_pct`` (3) of the
    designed law without delay; with ``delay`` also ``delay_s``, ``compensated_gain``,
    ``achieved_frequency_hz``, ``achieved_damping_pct``, ``stable``,
    ``uncompensated_frequency_hz``, ``uncompensated_damping_pct``, ``uncompensated_stable``,
    ``achieved_poles`` (continuous equivalents [Re, Im] of modes 1-3) and ``scenario``.
    """
    s = Structure()
    mode_list = [0] if modes == 1 else [0, 1, 2]
    measured = measured or [True, True, True]
    tau = 0.0 if delay is None else delay
    try:
        d = design_lqr(s, mode_list, measured, tau=tau, filter_order=3 if filter_ else 0)
    except ValueError as exc:
        raise MdofError(f"mdof design lqr: {exc}") from None
    cl = d.closed_loop
    out = {"gain": [round(float(g), 6) for g in d.gain[0]],
           "frequency_hz": [round(float(f), 4) for f in cl.frequency_hz],
           "damping_pct": [round(100 * float(z), 3) for z in cl.damping]}
    if delay is None:
        return out
    n = round(delay / step)
    if n < 0 or abs(n * step - delay) > 1e-9:
        raise MdofError(f"--delay {delay}: not a non-negative multiple of --step {step}")
    got = delayed_loop(modes, delay, measured, step, filter_, compensated=True)
    unc = delayed_loop(modes, delay, measured, step, filter_, compensated=False)
    out.update({
        "delay_s": delay, "compensated_delay_s": [round(float(t), 5) for t in d.tau],
        "compensated_gain": [round(float(g), 6) for g in d.gain_comp[0]],
        "achieved_frequency_hz": [round(float(f), 4) for f in got["frequency_hz"]],
        "achieved_damping_pct": [round(float(z), 3) for z in got["damping_pct"]],
        "achieved_poles": got["poles"], "scenario": got["scenario"],
        "stable": got["stable"],
        "uncompensated_frequency_hz": [round(float(f), 4) for f in unc["frequency_hz"]],
        "uncompensated_damping_pct": [round(float(z), 3) for z in unc["damping_pct"]],
        "uncompensated_stable": unc["stable"]})
    return out


def design_scenario(modes: int, delay: float, measured: list[bool] | None = None,
                    step: float = 0.001, filter_: bool = False, compensated: bool = True):
    """The shipped LQR scenario the design's delayed loop is evaluated on: lqr-3modes-35ms
    (frame, sensors, controller, servo; with ``filter_`` lqr-1mode-filter-permode: the 5 Hz
    Butterworth after the delay, compensated per mode), set to ``modes``, ``measured``, the
    loop delay ``delay`` and the step ``step``; ``compensated`` False: the designed gains."""
    measured = measured or [True, True, True]
    base, conn = (("lqr-1mode-filter-permode", "filter.u[1]") if filter_ else
                  ("lqr-3modes-35ms", "tendon.stroke_cmd"))
    sets = [f"experiment.step={step}", f"delay.{conn}={delay}",
            f"controller.delay={delay if compensated else 0.0}"]
    sets += [f"controller.controlled[{i}]={'true' if modes == 3 or i == 1 else 'false'}"
             for i in (1, 2, 3)]
    sets += [f"controller.measured[{i}]={'true' if m else 'false'}"
             for i, m in enumerate(measured, 1)]
    if filter_:  # compensated per mode: the delay plus the filter's phase delay
        sets += [f"controller.filter_order={3 if compensated else 0}",
                 "controller.filter_cutoff=5.0"]
    return sc.load(base, sets)


def delayed_loop(modes: int, delay: float, measured: list[bool] | None = None,
                 step: float = 0.001, filter_: bool = False, compensated: bool = True) -> dict:
    """Modes of the delayed LQR loop by the closed-loop engine of ``mdof analyze``
    (:func:`design_scenario` composed by :mod:`orchestrator.analysis.closed_loop`), so the
    design and the analysis of the same scenario cannot disagree."""
    s = design_scenario(modes, delay, measured, step, filter_, compensated)
    parts = make_parts(s)
    lm = loop_modes(compose(s, parts), parts)
    poles = [complex(p) if p is not None else complex("nan") for p in lm.mode_s]
    return {"scenario": s.name, "stable": lm.stable, "spectral_radius": lm.spectral_radius,
            "frequency_hz": [abs(p) / (2 * np.pi) for p in poles],
            "damping_pct": [-100 * p.real / abs(p) for p in poles],
            "poles": [[p.real, p.imag] for p in poles]}
