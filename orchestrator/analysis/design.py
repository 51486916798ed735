"""The LqrController's design for Table 5-I as plain data: gains, closed-loop modes, and
with a delay the compensated law under the exact discrete loop (``mdof design lqr``)."""

from __future__ import annotations

from controller_fmu import modal
from controller_fmu.lqr import design_lqr
from orchestrator.errors import MdofError
from structure_fmu.butterworth import analog_ss
from structure_fmu.structure import Structure


def design_report(modes: int, delay: float | None = None, measured: list[bool] | None = None,
                  step: float = 0.001, filter_: bool = False) -> dict:
    """The design (and, with ``delay``, the delayed-loop evaluation) as plain data.

    Keys: ``gain`` (6, report units = SI), ``frequency_hz`` (3), ``damping_pct`` (3) of the
    designed law without delay; with ``delay`` also ``delay_s``, ``compensated_gain``,
    ``achieved_frequency_hz``, ``achieved_damping_pct``, ``stable``,
    ``uncompensated_frequency_hz``, ``uncompensated_damping_pct``, ``uncompensated_stable``.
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
    fss = analog_ss(3, 5.0) if filter_ else None
    got = modal.discrete_modes(s, d.gain_comp, step, n, filter_ss=fss)
    unc = modal.discrete_modes(s, d.gain, step, n, filter_ss=fss)
    out.update({
        "delay_s": delay, "compensated_delay_s": [round(float(t), 5) for t in d.tau],
        "compensated_gain": [round(float(g), 6) for g in d.gain_comp[0]],
        "achieved_frequency_hz": [round(float(f), 4) for f in got.frequency_hz],
        "achieved_damping_pct": [round(100 * float(z), 3) for z in got.damping],
        "stable": got.stable,
        "uncompensated_frequency_hz": [round(float(f), 4) for f in unc.frequency_hz],
        "uncompensated_damping_pct": [round(100 * float(z), 3) for z in unc.damping],
        "uncompensated_stable": unc.stable})
    return out
