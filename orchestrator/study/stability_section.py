"""The report's closed-loop analysis section: the stability map (damping of modes 1-3 against
the delay on the controlled connection) and the delay margins of the shipped controlled
scenarios, computed by :mod:`orchestrator.analysis.stability` before any run."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from orchestrator.analysis import stability as st
from orchestrator.analysis.closed_loop import make_parts, missing_requirements
from orchestrator.cosim import scenario as sc

#: panels of the stability map: label -> (scenario, overrides)
MAP = {"LQR 3 modes, compensated 35 ms": ("lqr-3modes-35ms", ()),
       "LQR 3 modes, uncompensated": ("lqr-3modes-35ms-uncompensated", ()),
       "IOC closed loop, compensated 35 ms": ("ioc-closed-35ms", ()),
       "IOC closed loop, uncompensated": ("ioc-closed-35ms", ("controller.delay=0",))}


def _margin_names() -> list[str]:
    return [n for n in sc.list_scenarios()
            if not n.startswith("uncontrolled") and not n.endswith("whitenoise")]


def loops() -> list[tuple[str, tuple[str, ...]]]:
    """Every loop the section analyzes, once each (the map's panels, then every shipped
    controlled scenario): the arguments of :func:`analyze_loop`, one task each."""
    return list(dict.fromkeys([*MAP.values(), *((n, ()) for n in _margin_names())]))


def analyze_loop(name: str, sets: tuple[str, ...]) -> dict[str, Any]:
    """One loop's share of the section: ``map`` (the scan of its controlled connection, for a
    panel of the map), ``verdict`` and ``margins`` (for a shipped scenario as shipped). A
    panel that is also a shipped scenario reuses its margin's scan, the same computation."""
    s = sc.load(name, list(sets))
    missing = missing_requirements(s)
    if missing:  # e.g. a NonlinearFrame without openseespy: a row says so
        return {"missing": missing}
    parts = make_parts(s)
    out: dict[str, Any] = {}
    scans = {}
    if not sets and name in _margin_names():
        out["verdict"] = st.analyze(s, parts, margins=False, classical=False, rms=False)
        out["margins"] = scans = st.delay_margins(s, parts)
    if (name, sets) in MAP.values():
        label = st.controlled_connection(s, parts)
        out["map"] = scans[label] if label in scans else st.delay_scan(s, parts, label)
    return out


def stability_section(out: Path, done: dict[tuple[str, tuple[str, ...]], dict] | None = None
                      ) -> str:
    """Write ``stability_map.png`` into ``out``; the section's markdown. ``done``: the
    :func:`analyze_loop` result of each of :func:`loops`, when computed elsewhere (the
    report's worker pool); else computed here."""
    done = done if done is not None else {k: analyze_loop(*k) for k in loops()}
    scans = {label: done[k]["map"] for label, k in MAP.items()}
    st.plot_stability_map(scans, out / "stability_map.png",
                          "closed-loop damping against the loop delay (mdof analyze)")
    rows = ["| scenario | verdict | least-decaying pole (1/s) | delayed connection | nominal "
            "(ms) | stable interval around it (ms) | every stable interval in 0-150 ms |",
            "|---|---|---|---|---|---|---|"]
    for name in _margin_names():
        if "missing" in done[(name, ())]:
            need = done[(name, ())]["missing"]
            how = ("pip install 'mdof-active-control[opensees]'" if need == ["openseespy"]
                   else f"pip install {' '.join(need)}")
            rows.append(f"| `{name}` | not analyzed: its models need {', '.join(need)}, not "
                        f"installed in this Python ({how}) | - | - | - | - | - |")
            continue
        r = done[(name, ())]["verdict"]
        for label, scan in done[(name, ())]["margins"].items():
            m = scan.margin()
            here = (f"{1e3 * m['stable_from_s']:.0f} - {1e3 * m['stable_to_s']:.0f}"
                    if m["stable_from_s"] is not None else "unstable")
            every = ", ".join(f"{1e3 * a:.0f} - {1e3 * b:.0f}" for a, b in
                              m["stable_intervals_s"]) or "none"
            rows.append(f"| `{name}` | {'stable' if r['stable'] else 'UNSTABLE'} | "
                        f"{r['least_decaying']['origin']}: {r['least_decaying']['rate_per_s']:+.3f} | "
                        f"`{label}` | {1e3 * m['delay_s']:.0f} | {here} | {every} |")
    return "\n".join([
        "## Closed-loop analysis (`mdof analyze`, before the runs)",
        "Each scenario's components composed into one discrete loop (docs/analysis.md); one "
        "connection's delay varied over 0-150 ms in 1 ms steps, the compensation kept as "
        "designed. Section 4's argument in one picture: compensation moves the stable band "
        "of delays to contain the loop's 35 ms, and has a lower end too (over-compensation).",
        "", "![stability map](stability_map.png)", "", *rows, ""])
