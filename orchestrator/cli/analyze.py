"""``mdof analyze``: stability, closed-loop modes and margins of a scenario, before it runs.

Exit codes: 0 stable, 1 unstable, 2 bad input (a foreign FMU, an element no description
expresses, a scenario error). Semantics: ``docs/analysis.md``.
"""

from __future__ import annotations

import argparse
from contextlib import nullcontext
from pathlib import Path

from orchestrator.cli.arguments import Assignment, Folder, Scenario
from orchestrator.cli.registry import command


def _fmt(v, spec: str, none: str = "-") -> str:
    return none if v is None else format(v, spec)


def _print(r: dict) -> None:
    nonlinear = r.get("nonlinear", {})
    limits = [n for n in r["small_signal"] if n not in nonlinear]
    kind = "small-signal (" + "; ".join(
        [f"{n}: {m}" for n, m in nonlinear.items()]
        + (["limits taken as inactive: " + ", ".join(limits)] if limits else [])) + ")" \
        if r["small_signal"] else "exact (linear loop)"
    print(f"{r['scenario']}: {'STABLE' if r['stable'] else 'UNSTABLE'}, spectral radius "
          f"{r['spectral_radius']:.9f} over {r['period_steps']} step(s) of {r['step_s']:g} s; "
          f"{r['states']} states; {kind}")
    print(f"\n{'mode':<5} {'f (Hz)':>8} {'zeta (%)':>9} {'rate (1/s)':>11}")
    for m in r["modes"]:
        print(f"{m['mode']:<5} {_fmt(m['frequency_hz'], '8.3f'):>8} "
              f"{_fmt(m['damping_pct'], '9.3f'):>9} {_fmt(m['rate_per_s'], '11.4f'):>11}"
              + (f"  ({m['note']})" if m.get("note") else ""))
    osc = [p for p in r["other_poles"] if p["rate_per_s"] is not None][:8]
    if osc:
        print("\nother poles (slowest first):")
        for p in osc:
            print(f"  {p['origin']:<44} f {_fmt(p['frequency_hz'], '8.3f')} Hz  zeta "
                  f"{_fmt(p['damping_pct'], '7.2f')} %  rate {p['rate_per_s']:9.3f} 1/s")
    zeros = sum(1 for p in r["other_poles"] if p["rate_per_s"] is None)
    if zeros:
        print(f"  ({zeros} poles at z = 0: delay cells and holds)")
    origin, rate = r["least_decaying"]["origin"], r["least_decaying"]["rate_per_s"]
    print(f"\nleast decaying: {origin}, rate {rate:+.4f} 1/s")
    for label, m in r.get("delay_margins", {}).items():
        iv = ", ".join(f"[{1e3 * a:.0f}, {1e3 * b:.0f}]" for a, b in m["stable_intervals_s"]) \
            or "none"
        here = (f"[{1e3 * m['stable_from_s']:.0f}, {1e3 * m['stable_to_s']:.0f}] ms"
                if m["stable_from_s"] is not None else "none (unstable at the nominal delay)")
        print(f"delay margin of {label} (nominal {1e3 * m['delay_s']:.0f} ms): stable in {here};"
              f" every stable interval in {1e3 * m['search_range_s'][0]:.0f}-"
              f"{1e3 * m['search_range_s'][1]:.0f} ms: {iv} ms")
    for label, m in r.get("classical_margins", {}).items():
        up = (f"+{m['upper_db']:.2f} dB at {m['upper_frequency_hz']:.3f} Hz"
              if m["upper_db"] is not None else "none in range")
        lo = (f"{m['lower_db']:.2f} dB at {m['lower_frequency_hz']:.3f} Hz"
              if m["lower_db"] is not None else "none (stable down to the range's end)")
        pm = (f"{m['phase_margin_deg']:.1f} deg at {m['phase_margin_frequency_hz']:.3f} Hz"
              if m.get("phase_margin_deg") is not None else m.get("note", "-"))
        if m.get("note") == "unstable at the nominal gain":
            pm = (f"; phase margin {m['phase_margin_deg']:.1f} deg at "
                  f"{m['phase_margin_frequency_hz']:.3f} Hz"
                  if m.get("phase_margin_deg") is not None else "")
            print(f"loop broken at {label}: unstable at the nominal gain (no gain margin){pm}")
            continue
        print(f"loop broken at {label}: gain margin {up}, {lo}; phase margin {pm}")
    if r.get("rms"):
        rm = r["rms"]["rms"]
        print("\npredicted rms under the white-noise input (Lyapunov"
              + (", out-of-band part removed)" if r["rms"]["out_of_band_removed"] else ")"))
        for i in (1, 2, 3):
            d, a = rm.get(f"frame.drift[{i}]"), rm.get(f"frame.a[{i}]")
            if d is not None:
                print(f"  story {i}: drift {1e3 * d:.4f} mm, absolute acceleration {a:.4f} m/s2")


@command("analyze", "stability, closed-loop modes, delay margins and rms of a scenario, "
                    "before it runs")
def _analyze(p: argparse.ArgumentParser):
    p.add_argument("scenario", type=Scenario(), help="shipped scenario name or TOML path")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   type=Assignment(), help="override, as for mdof run")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument("--out", type=Folder(), help="folder for analysis.json, "
                   "closed_loop.npz/.json, stability_map.png")
    p.add_argument("--no-margins", action="store_true", help="skip the delay and classical "
                   "margins (faster)")

    def run(a):
        from orchestrator.analysis import stability as st
        from orchestrator.analysis.closed_loop import make_parts
        from orchestrator.cosim.output import claim
        from orchestrator.cosim.scenario import load
        from orchestrator.files import json_text, write_json

        s = load(a.scenario, a.sets)
        with claim(a.out) if a.out else nullcontext():
            parts = make_parts(s)
            r = st.analyze(s, parts, margins=not a.no_margins, classical=not a.no_margins)
            if a.out:
                out = Path(a.out)
                write_json(out / "analysis.json", r)
                st.write_state_space(st.state_space(s, parts), out)
                label = st.controlled_connection(s, parts)
                if label is not None:
                    st.plot_stability_map({s.name: st.delay_scan(s, parts, label)},
                                          out / "stability_map.png")
        if a.json:
            print(json_text(r))
        else:
            _print(r)
            if a.out:
                print(f"\nfiles in {a.out}")
        return 0 if r["stable"] else 1

    return run
