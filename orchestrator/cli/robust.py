"""``mdof robust``: the probability of instability under model errors, and the worst case.

Exit codes: 0 no sample unstable, 1 some unstable, 2 bad input. Semantics: ``docs/robust.md``.
"""

from __future__ import annotations

import argparse
import sys

from orchestrator.cli.arguments import (
    MAX_WORKERS,
    Assignment,
    Folder,
    Number,
    Numbers,
    Scenario,
    Variation,
)
from orchestrator.cli.registry import command


def _print(r: dict) -> None:
    nom = r["nominal"]
    print(f"{r['scenario']}: {'STABLE' if nom['stable'] else 'UNSTABLE'} at nominal, spectral "
          f"radius {nom['spectral_radius']:.9f}; {r['samples_per_level']} samples per level "
          f"({r['design']}, seed {r['seed']})")
    for sp in r["specs"]:
        flag = "  [controller variation: the controller's own parameter]" \
            if sp["controller_variation"] else ""
        print(f"  --vary {sp['spec']}: {len(sp['coordinates'])} coordinate(s){flag}")
    head = "P(unstable)" if nom["stable"] else "P(stable)"
    print(f"\n{'level':>6} {head:>12} {'95 % interval (exact)':>24} {'redrawn':>8} "
          f"{'rho p50':>10} {'rho max':>10}")
    for e in r["summary"]:
        if "p_unstable" not in e:
            print(f"{e['level']:>6g}  no sample evaluated")
            continue
        p = e["p_unstable"] if nom["stable"] else e["p_stable"]
        print(f"{e['level']:>6g} {p['p']:>12.4f}   [{p['ci95'][0]:.4f}, {p['ci95'][1]:.4f}]"
              f"{'':>4} {e['redrawn']:>8} {e['spectral_radius']['p50']:>10.6f} "
              f"{e['spectral_radius']['max']:>10.6f}")
    top = r["summary"][-1]
    if top.get("ranking"):
        print(f"\nranking at level {top['level']:g} (Spearman rank correlation with the spectral "
              "radius):")
        for e in top["ranking"][:8]:
            rho = "-" if e["spearman"] is None else f"{e['spearman']:+.3f}"
            print(f"  {e['parameter']:<36} {rho}")
    if r.get("per_spec"):
        print(f"\neach spec alone at level {r['per_spec'][0]['level']:g} (the others nominal):")
        for e in r["per_spec"]:
            if "p_unstable" in e:
                p = e["p_unstable"]
                print(f"  {e['spec']:<44} P(unstable) {p['p']:.4f} [{p['ci95'][0]:.4f}, "
                      f"{p['ci95'][1]:.4f}], rho max {e['spectral_radius']['max']:.6f}")
    if r.get("sobol", {}).get("indices"):
        print(f"\nSobol indices of the spectral radius ({r['sobol']['used']} rows):")
        for e in r["sobol"]["indices"][:8]:
            print(f"  {e['parameter']:<36} first {e['first_order']:+.3f}  total "
                  f"{e['total']:+.3f}")
    if top.get("modes"):
        print("\nmode damping (%) at the largest level: p1 / p50 / p99")
        for m in top["modes"]:
            z = m["damping_pct"]
            if z.get("n"):
                print(f"  mode {m['mode']}: {z['p1']:.3f} / {z['p50']:.3f} / {z['p99']:.3f}")
    wc = r.get("worst_case")
    if wc:
        pt = wc["point"]
        print(f"\n{'worst' if nom['stable'] else 'best'} case in the box ({wc['starts']} starts, "
              f"{wc['evaluations']} evaluations): spectral radius "
              f"{pt.get('spectral_radius', float('nan')):.6f}, "
              f"{'STABLE' if pt.get('stable') else 'UNSTABLE'}")
        for lab, v in pt["x"].items():
            rel = pt.get("relative", {}).get(lab)
            print(f"  {lab:<36} {v:.6g}" + ("" if rel is None else f"  ({100 * rel:+.2f} %)"))
        rad = wc.get("stability_radius") or wc.get("stabilizing_radius")
        what = "stability radius" if nom["stable"] else "stabilizing radius"
        if rad["relative"] is not None:
            print(f"{what}: {100 * rad['relative']:.3f} % (largest relative change of a "
                  f"coordinate), {rad['t']:.4f} x the {'worst' if nom['stable'] else 'best'} "
                  "perturbation")
        else:
            print(f"{what}: none ({rad.get('note', '')})")
    flip = r.get("smallest_flip_sample")
    if flip:
        print(f"smallest {'destabilizing' if nom['stable'] else 'stabilizing'} sample: largest "
              f"relative change {100 * flip['largest_relative_change']:.3f} % (level {flip['level']:g}, "
              f"sample {flip['sample']})")
    sim = r.get("simulate")
    if sim:
        div = sum(r["diverged"] for r in sim["samples"])
        print(f"\nsimulated: {sim['runs']} samples: {sim['ok'] - div} ran to the end, {div} "
              f"diverged, {sim['failed']} failed; " + (
                  f"{len(sim['disagreements'])} of {sim['ok']} disagree with the prediction"
                  if sim["ok"] else "none to compare with the prediction"))
        err = next((r["error"] for r in sim["samples"] if r["error"]), None)
        if err:
            print(f"  first failure: {err}")
        for var, e in sim.get("exceed", {}).items():
            print(f"  P({var} > {e['threshold']:g}) = {e['p']:.4f} "
                  f"[{e['ci95'][0]:.4f}, {e['ci95'][1]:.4f}] over the {sim['runs']} runs "
                  "(a diverged or failed run exceeds)")
    stop = r.get("interrupted")
    if stop:
        print(f"\ninterrupted by {stop['signal']} after {stop['after']} "
              f"({stop['not_evaluated']} samples not evaluated): the figures above are partial")
    print(f"\n{r['unstable_samples']} unstable sample(s); {r['wall_time_s']['total']:.1f} s")


@command("robust", "the probability of instability under model errors of the plant, the "
                   "worst case and the stability radius")
def _robust(p: argparse.ArgumentParser):
    p.add_argument("scenario", type=Scenario(), help="shipped scenario name or TOML path")
    p.add_argument("--vary", action="append", default=[], metavar="TARGET=DIST", type=Variation(),
                   help="a model error, e.g. frame.K=normal:0.05, frame.K=scale:uniform:0.9:1.1, "
                        "delay.tendon.stroke_cmd=grid:0.030:0.040 (docs/robust.md)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   type=Assignment(), help="override of the nominal scenario, as for mdof run")
    p.add_argument("--samples", type=Number(1, 10_000_000, integer=True), default=200,
                   help="samples per level (200; samples x levels <= 1e6; a power of 2 with "
                        "--design sobol)")
    p.add_argument("--seed", type=Number(0, 2**32 - 1, integer=True), default=0, help="random seed (0)")
    p.add_argument("--design", choices=("random", "sobol", "lhs"), default="random",
                   help="random, sobol or lhs (random)")
    p.add_argument("--levels", type=Numbers(0.0, 1e6, above=True), default=[1.0],
                   help="spread multipliers, e.g. "
                   "0.25,0.5,1 (1)")
    p.add_argument("--margins", type=Number(0, 100_000, integer=True), default=10,
                   help="delay margins of the K worst "
                   "samples (10; 0.5 s each)")
    p.add_argument("--starts", type=Number(0, 10_000, integer=True), default=4,
                   help="starts of the worst-case search "
                   "(4; 0 skips it)")
    p.add_argument("--maxiter", type=Number(1, 100_000, integer=True), default=20,
                   help="L-BFGS-B iterations per start (20)")
    p.add_argument("--simulate", type=Number(0, 10_000_000, integer=True), default=0, metavar="M",
                   help="run M samples of the largest level as co-simulations (sweep engine)")
    p.add_argument("--exceed", action="append", default=[], metavar="VAR=THRESHOLD", type=Assignment(),
                   help="with --simulate: P(peak |VAR| > THRESHOLD), e.g. frame.drift[1]=0.005")
    p.add_argument("--workers", type=Number(0, MAX_WORKERS, integer=True), default=None,
                   help="Dask worker processes (default: "
                   "this process below 2000 evaluations, else one per core; 0: this process)")
    p.add_argument("--out", type=Folder(), help="folder for robust.json, samples.parquet, p_unstable.png")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")

    def run(a):
        from orchestrator.analysis import robust_run, robust_sim
        from orchestrator.cosim.output import claim

        def note(msg: str) -> None:
            print(msg, file=sys.stderr, flush=True)

        cfg = robust_run.Config(a.scenario, a.vary, a.sets, a.samples, a.seed, a.design,
                                list(a.levels), a.margins, a.starts, a.maxiter, a.workers)
        exceed = robust_sim.parse_exceed(a.exceed)
        if a.exceed and not a.simulate:
            from orchestrator.errors import MdofError

            raise MdofError("--exceed needs --simulate M (peaks come from co-simulations)")
        if exceed:
            cfg.check()
            robust_sim.check_exceed(robust_run.evaluator(robust_run.scenario_ref(a.scenario),
                                                         tuple(a.sets), tuple(a.vary)), exceed)
        if a.out:
            with claim(a.out):  # checked and held before the first sample
                return _finish(a, cfg, exceed, note)
        return _finish(a, cfg, exceed, note)

    def _finish(a, cfg, exceed, note) -> int:
        from orchestrator.analysis import robust_run, robust_sim
        from orchestrator.analysis.robust_files import write_outputs
        from orchestrator.cosim import interrupt
        from orchestrator.files import json_text

        out = robust_run.run(cfg, note)
        stopped = out["result"].get("interrupted")
        if a.simulate and not stopped:
            out["result"]["simulate"] = robust_sim.simulate(out, a.simulate, exceed, a.workers,
                                                            a.out, note)
        with interrupt.shielded():  # what was computed is written in full
            if a.out:
                write_outputs(out, a.out)
                note(f"robust: files in {a.out}")
            if a.json:
                print(json_text(out["result"]))
            else:
                _print(out["result"])
        if stopped:
            from orchestrator.errors import Interrupted

            n = len(out["rows"])
            where = f", written to {a.out} (robust.json: interrupted)" if a.out else ""
            raise Interrupted(interrupt.requested() or 2,
                              f"interrupted by {stopped['signal']} after {stopped['after']}: "
                              f"{n - stopped['not_evaluated']} of {n} samples evaluated"
                              f"{where}; what came after it did not run")
        failed = out["result"].get("simulate", {}).get("failed", 0)
        return 1 if out["result"]["unstable_samples"] or failed else 0

    return run
