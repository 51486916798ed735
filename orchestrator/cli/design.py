"""``mdof design lqr``: the LqrController's design for Table 5-I, beside Table 5-II.

Prints the gains G (u = -G [x, v], u the stroke), the equivalent active stiffness and damping
on floor 1 (b G, eq. 2-8), and the closed-loop frequencies and damping, in SI and in the
report's units. With ``--delay`` it also compensates that delay (eq. 4-2) and evaluates the
exact discrete loop (step ``--step``) with the delay as a pure transport delay, designed and
achieved side by side, and uncompensated.
"""

from __future__ import annotations

import argparse

from fmu_kit.units import INCH, LBF
from orchestrator.cli.arguments import Items, Number
from orchestrator.cli.registry import command
from orchestrator.errors import MdofError


def _parse_floors(stories: list[str] | None) -> list[bool]:
    """``--measured`` (a subset of the stories 1, 2, 3) as a mask; None: all three."""
    if stories is None:
        return [True, True, True]
    return [str(i) in stories for i in (1, 2, 3)]


def _print(modes: int, r: dict, filter_: bool) -> None:
    from structure_fmu.report_numbers import TABLE_5_II
    from structure_fmu.structure import Structure

    ref = TABLE_5_II[modes]
    b = Structure().tendon_gain
    names = ["x1", "x2", "x3", "v1", "v2", "v3"]
    print(f"LQR design, {'mode 1' if modes == 1 else 'three modes'}: Q = [[K,0],[0,0]], "
          f"R = 20 kc, u = actuator stroke, u = -G [x; v] (x, v relative to the ground)")
    print(f"\n{'':4} {'G (SI)':>12} {'G (in, s)':>12} {'Table 5-II':>11} {'diff':>7}   "
          f"{'b G (SI)':>14}  {'b G (lb, in, s)':>16}")
    for i, g in enumerate(r["gain"]):
        si_u, rep_u = ("m/m", "in/in") if i < 3 else ("m.s/m", "in.s/in")
        f_si, f_u = ("N/m", "lb/in") if i < 3 else ("N.s/m", "lb.s/in")
        diff = 100 * (g - ref["gain"][i]) / ref["gain"][i]
        print(f"{names[i]:<4} {g:8.4f} {si_u:<5} {g:7.4f} {rep_u:<7} {ref['gain'][i]:7.4f} "
              f"{diff:+6.1f} %  {b * g:10.4g} {f_si:<5} {b * g * INCH / LBF:10.4g} {f_u}")
    print("\n(G is the same number in SI and in the report's units: u and x are both lengths;"
          " b G = 4 kc cos(alpha) G is the active stiffness/damping on floor 1, eq. 2-8)")
    print(f"\n{'mode':<5} {'f (Hz)':>8} {'Table 5-II':>11} {'zeta (%)':>9} {'Table 5-II':>11}")
    for i in range(3):
        print(f"{i + 1:<5} {r['frequency_hz'][i]:8.3f} {ref['frequency_hz'][i]:11.2f} "
              f"{r['damping_pct'][i]:9.2f} {ref['damping_pct'][i]:11.2f}")
    if "delay_s" not in r:
        return
    taus = ", ".join(f"{1e3 * t:.1f}" for t in r["compensated_delay_s"])
    loop = f"{1e3 * r['delay_s']:.0f} ms pure delay" + (" + 5 Hz 3rd-order Butterworth"
                                                         if filter_ else "")
    print(f"\nLoop: {loop}; compensated by phase shift (eq. 4-2) for {taus} ms; exact discrete "
          "loop")
    print(f"{'':4} {'Gc':>9}")
    for i, g in enumerate(r["compensated_gain"]):
        print(f"{names[i]:<4} {g:9.4f}")
    print(f"\n{'mode':<5} {'f designed':>10} {'achieved':>9} {'uncomp.':>8}   "
          f"{'zeta designed':>13} {'achieved':>9} {'uncomp.':>8}")
    for i in range(3):
        print(f"{i + 1:<5} {r['frequency_hz'][i]:10.3f} {r['achieved_frequency_hz'][i]:9.3f} "
              f"{r['uncompensated_frequency_hz'][i]:8.3f}   {r['damping_pct'][i]:11.2f} % "
              f"{r['achieved_damping_pct'][i]:7.2f} % {r['uncompensated_damping_pct'][i]:6.2f} %")
    print(f"compensated loop {'stable' if r['stable'] else 'UNSTABLE'}; uncompensated "
          f"{'stable' if r['uncompensated_stable'] else 'UNSTABLE'}")


@command("design", "design a controller for Table 5-I and compare with the report (lqr)")
def _design(p: argparse.ArgumentParser):
    p.add_argument("algorithm", choices=["lqr"], help="the control algorithm")
    p.add_argument("--modes", type=int, choices=[1, 3], default=3, help="controlled modes")
    p.add_argument("--delay", type=Number(0.0, 1.0, unit="s"), help="loop delay (s): compensate "
                   "it and evaluate the delayed loop")
    p.add_argument("--filter", action="store_true", help="with --delay: the 5 Hz 3rd-order "
                   "Butterworth is in the loop too, compensated per mode (delay + its phase delay)")
    p.add_argument("--measured", type=Items(["1", "2", "3"]),
                   help="stories used to reconstruct the modes, e.g. 1 "
                   "(default: 1,2,3)")
    p.add_argument("--step", type=Number(1e-5, 0.1, above=True, unit="s"), default=0.001,
                   help="sample step of the evaluation (s)")
    p.add_argument("--json", action="store_true", help="one JSON object")

    def run(a):
        if a.filter and a.delay is None:
            raise MdofError("--filter needs --delay (the transport delay before the filter)")
        from orchestrator.analysis.design import design_report  # scipy.signal: 1 s to import

        r = design_report(a.modes, a.delay, _parse_floors(a.measured), a.step, a.filter)
        if a.json:
            from orchestrator.files import json_text

            print(json_text(r))
        else:
            _print(a.modes, r, a.filter)
        return 0

    return run

