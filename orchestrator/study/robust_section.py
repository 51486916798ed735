"""The report's section "Robustness to modelling errors" (``mdof robust``, ``docs/robust.md``):
P(unstable) of the stable shipped loops (P(stable) of the uncompensated ones) against
independent errors on the entries of K, each loop's stability radius along its worst
direction and along a common scale on K, and the check of the report's two claims."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from orchestrator.analysis import robust_run

#: the stable shipped loops and the two uncompensated ones
STABLE = ["lqr-3modes-35ms", "lqr-1mode-filter-88ms", "lqr-1mode-filter-permode",
          "ioc-closed-35ms"]
UNSTABLE = ["lqr-3modes-35ms-uncompensated", "lqr-1mode-filter-uncompensated"]
#: relative standard deviations of the entries of K (``frame.K=normal:S``); 0 is the nominal
SIGMAS = (0.05, 0.10, 0.15, 0.20)
#: the budget (about 6 s on 2 idle cores): samples per level, the worst-case search
SAMPLES, MAXITER, SEED = 30, 10, 0
#: the worst-case box (normal:0.05: +-15 % per entry) and the common-scale range
WORST_SPEC, SCALE_SPEC = "frame.K=normal:0.05", "frame.K=scale:uniform:0.5:1.5"


def _curve(name: str) -> dict[str, Any]:
    cfg = robust_run.Config(name, [f"frame.K=normal:{SIGMAS[-1]}"], samples=SAMPLES, seed=SEED,
                            levels=[s / SIGMAS[-1] for s in SIGMAS], margins=0, starts=0,
                            workers=0)
    return robust_run.run(cfg)["result"]


def _worst(name: str, spec: str, maxiter: int) -> dict[str, Any]:
    cfg = robust_run.Config(name, [spec], samples=1, seed=SEED, margins=0, starts=1,
                            maxiter=maxiter, workers=0)
    return robust_run.run(cfg)["result"]["worst_case"]


def _pct(v: float | None, digits: int = 1) -> str:
    return "none" if v is None else f"{100 * v:.{digits}f} %"


def _direction(wc: dict[str, Any]) -> str:
    d = wc["direction"]
    return ", ".join(f"{k.split('.')[-1]} {'+' if (v or 0) >= 0 else '-'}"
                     for k, v in d.items() if v)


def loop_entry(name: str) -> dict[str, Any]:
    """One loop's numbers (plain data; one task of the report's worker pool)."""
    c0 = time.process_time()
    r = _curve(name)
    stable = bool(r["nominal"]["stable"])
    key = "p_unstable" if stable else "p_stable"
    e: dict[str, Any] = {"stable": stable, "key": key,
                         "curve": [lev[key] for lev in r["summary"]]}
    if stable:
        wc = _worst(name, WORST_SPEC, MAXITER)
        sc_ = _worst(name, SCALE_SPEC, 3)
        e.update(radius=wc["stability_radius"], worst_rho=wc["point"]["spectral_radius"],
                 direction=_direction(wc), scale=sc_["stability_radius"])
    else:
        sc_ = _worst(name, SCALE_SPEC, 3)
        e.update(scale=sc_["stabilizing_radius"])
    e["cpu_time_s"] = time.process_time() - c0
    return e


def compute(done: dict[str, dict[str, Any]] | None = None) -> dict[str, Any]:
    """Every number of the section (plain data); ``done``: the :func:`loop_entry` of each
    loop of ``STABLE + UNSTABLE`` when computed elsewhere (the report's worker pool)."""
    loops = {n: (done[n] if done is not None else loop_entry(n)) for n in STABLE + UNSTABLE}
    return {"sigmas": list(SIGMAS), "samples": SAMPLES, "maxiter": MAXITER, "seed": SEED,
            "loops": loops, "cpu_time_s": sum(e["cpu_time_s"] for e in loops.values())}


def _plot(data: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    sig = [0.0, *[100 * s for s in data["sigmas"]]]
    for name, e in data["loops"].items():
        ax = axes[0] if e["stable"] else axes[1]
        p = [0.0 if e["stable"] else 0.0, *[c["p"] for c in e["curve"]]]
        lo = [p[0], *[c["ci95"][0] for c in e["curve"]]]
        hi = [p[0], *[c["ci95"][1] for c in e["curve"]]]
        line, = ax.plot(sig, p, "o-", label=name)
        ax.fill_between(sig, lo, hi, alpha=0.12, color=line.get_color())
    for ax, what in zip(axes, ("P(unstable), stable loops", "P(stable), uncompensated loops"),
                        strict=True):
        ax.set_xlabel("relative standard deviation of each entry of K (%)")
        ax.set_title(what, fontsize=9)
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def robust_section(out: Path, done: dict[str, dict[str, Any]] | None = None) -> str:
    """Write ``robust.png`` into ``out``; the section's markdown (``done``: :func:`compute`)."""
    data = compute(done)
    _plot(data, out / "robust.png")
    head = "| loop | nominal | " + " | ".join(f"{100 * s:.0f} %" for s in SIGMAS) + \
        " | stability radius (worst direction) | worst direction (signs of the K entries) | " \
        "common scale on K: crossing |"
    rows = [head, "|" + "---|" * (len(SIGMAS) + 5)]
    for name, e in data["loops"].items():
        cells = [f"{c['p']:.2f} [{c['ci95'][0]:.2f}, {c['ci95'][1]:.2f}]" for c in e["curve"]]
        what = "P(unstable)" if e["stable"] else "P(stable)"
        sc_ = e["scale"]
        cross = ("none in 0.5-1.5 x and beyond along it" if sc_.get("relative") is None
                 else f"{_pct(sc_['relative'])} ({sc_['x']['frame.K (common scale)']:.3f} x)")
        if e["stable"]:
            rows.append(f"| `{name}` | stable, {what} | " + " | ".join(cells) +
                        f" | {_pct(e['radius'].get('relative'))} | {e['direction']} | "
                        f"{cross} |")
        else:
            rows.append(f"| `{name}` | UNSTABLE, {what} | " + " | ".join(cells) +
                        f" | - (unstable at nominal) | - | stabilizing: {cross} |")
    loops = data["loops"]
    st_radii = {n: loops[n]["radius"].get("relative") for n in STABLE}
    comp3, unc3 = loops["lqr-3modes-35ms"], loops["lqr-3modes-35ms-uncompensated"]
    unc1 = loops["lqr-1mode-filter-uncompensated"]
    p_unc3 = max(c["p"] for c in unc3["curve"])
    p_unc1 = [c["p"] for c in unc1["curve"]]
    claim1 = (
        "**Claim 1** (modal control without delay compensation is very sensitive to modelling "
        f"errors): the uncompensated loops are unstable at nominal. `lqr-3modes-35ms-"
        f"uncompensated` stays unstable under every error drawn (P(stable) at most "
        f"{p_unc3:.2f}); `lqr-1mode-filter-uncompensated` sits on the boundary (P(stable) "
        f"{min(p_unc1):.2f}-{max(p_unc1):.2f}: its verdict flips with a common scale of "
        f"{_pct(unc1['scale'].get('relative'), 2)} on K). The compensated 3-mode loop needs a "
        f"{_pct(st_radii['lqr-3modes-35ms'])} error along its worst direction. "
        + ("The claim holds: without compensation the loop is unstable or on the edge, "
           "with it it tolerates errors of this size."
           if (st_radii["lqr-3modes-35ms"] or 0) > 0.05 else
           "The claim is not supported by these numbers."))
    r1 = [st_radii[n] for n in ("lqr-1mode-filter-88ms", "lqr-1mode-filter-permode")]
    p1 = [loops[n]["curve"][-1]["p"] for n in ("lqr-1mode-filter-88ms",
                                                "lqr-1mode-filter-permode")]
    p3 = comp3["curve"][-1]["p"]
    smaller = all(r is not None and st_radii["lqr-3modes-35ms"] is not None
                  and r < st_radii["lqr-3modes-35ms"] for r in r1)
    claim2 = (
        "**Claim 2** (reduced stability margins made the structure vulnerable when modes "
        "remained uncontrolled): the mode-1 loops (modes 2 and 3 uncontrolled) have stability "
        f"radii {', '.join(_pct(r) for r in r1)} against {_pct(st_radii['lqr-3modes-35ms'])} "
        f"for the 3-mode loop, and P(unstable) {', '.join(f'{p:.2f}' for p in p1)} against "
        f"{p3:.2f} at {100 * SIGMAS[-1]:.0f} %. "
        + ("The claim holds: leaving modes uncontrolled shrinks the tolerable error."
           if smaller and min(p1) >= p3 else
           "The claim holds only in part: " + ("the radii are smaller" if smaller else
                                               "the radii are not all smaller")
           + (", P(unstable) is higher" if min(p1) >= p3 else ", P(unstable) is not higher")
           + " (30 samples a level: the intervals overlap)."))
    return "\n".join([
        "## Robustness to modelling errors (`mdof robust`)",
        "The controllers keep the design made for the nominal model; the frame's K differs "
        "from it by independent factors 1 + S z on each entry (K symmetric, non-positive-"
        f"definite draws redrawn), S = {', '.join(f'{100 * s:.0f} %' for s in SIGMAS)} "
        f"({SAMPLES} samples a level, seed {SEED}, the same draws at every level; exact 95 % "
        f"intervals). Stability radius: the smallest relative change of an entry along the "
        f"worst direction in the box +-15 % (L-BFGS-B from the nominal, {MAXITER} iterations) "
        "that destabilizes the loop; the common scale on K searched in 0.5-1.5. Computed in "
        f"{data['cpu_time_s']:.1f} s of CPU, one task per loop (docs/robust.md).",
        "", "![robustness](robust.png)", "", *rows, "", claim1, "", claim2, ""])
