"""The hydraulic actuator's coupling to the frame against the communication step (docs/models.md).

For ``uncontrolled-as-run`` (frame plus hydraulic actuator holding a zero command) and a few
actuators (the placeholder defaults, stiff x 1e3, softer oil), the damping ratios of modes 1-3
that ``mdof analyze``'s engine predicts at h = 1, 2, 5, 10 ms, with the outputs as means over
the step (the default) and as instantaneous values (``output_step = 0``), beside the monolithic
continuous model (frame plus actuator in one state space, numpy only). No run: the composed
loops only, a few seconds.

    python benchmarks/bench_hydraulic_step.py
"""

from __future__ import annotations

import numpy as np

from orchestrator.analysis.closed_loop import compose, make_parts
from orchestrator.analysis.stability import loop_modes
from orchestrator.cosim import scenario as sc
from structure_fmu.hydraulic import BULK_MODULUS, SERVO_GAIN, Hydraulic
from structure_fmu.structure import ALPHA_SI, C_SI, K_SI, KC_SI, M_SI

CASES = {
    "default": {},
    "stiff x1e3": {"servo_gain": SERVO_GAIN * 1e3, "bulk_modulus": BULK_MODULUS * 1e3,
                   "leakage": 0.0},
    "oil beta/10": {"bulk_modulus": BULK_MODULUS / 10},
}


def continuous_damping(kw: dict[str, float]) -> list[float]:
    """Damping (%) of modes 1-3 of the continuous frame plus actuator, state [x, v, z]."""
    a, b, c, d = Hydraulic(KC_SI, ALPHA_SI, **kw).continuous
    g = 4 * KC_SI * np.cos(ALPHA_SI)
    mi = np.linalg.inv(M_SI)
    e1 = np.eye(3)[:, 0]
    big = np.zeros((7, 7))
    big[:3, 3:6] = np.eye(3)
    big[3:6, :3] = -mi @ K_SI + np.outer(mi @ e1, e1) * g * d[0, 1]
    big[3:6, 3:6] = -mi @ C_SI
    big[3:6, 6] = mi @ e1 * g * c[0, 0]
    big[6, 0], big[6, 6] = b[0, 1], a[0, 0]
    ev = np.linalg.eigvals(big)
    ev = ev[ev.imag > 1]
    ev = ev[np.argsort(np.abs(ev))][:3]
    return list(-100 * ev.real / np.abs(ev))


def main() -> None:
    for name, kw in CASES.items():
        cont = continuous_damping(kw)
        print(f"{name}: continuous " + " / ".join(f"{z:.3f}" for z in cont) + " %")
        for h in (1e-3, 2e-3, 5e-3, 1e-2):
            for out in ("mean", "instantaneous"):
                sets = [f"tendon.{k}={v!r}" for k, v in kw.items()] + [
                    f"experiment.step={h!r}", f"experiment.stop={100 * h!r}",
                    f"tendon.output_step={h if out == 'mean' else 0.0!r}"]
                s = sc.load("uncontrolled-as-run", sets)
                parts = make_parts(s)
                cl = compose(s, parts)
                z = [-100 * v.real / abs(v) for v in loop_modes(cl, parts).mode_s]
                print(f"  h = {1e3 * h:4.1f} ms {out:13s} spectral radius "
                      f"{cl.spectral_radius():.6f}  damping " + " / ".join(f"{v:.3f}" for v in z)
                      + " %")


if __name__ == "__main__":
    main()
