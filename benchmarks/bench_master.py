"""Master speed and memory: `uncontrolled` plus a delayed feedback loop, 6 FMUs, 31.18 s at 1 ms.

Prints, in one run, the master's wall time and per-step cost with the native FMUs
(docs/native.md) and the pythonfmu FMUs, each with the compiled engine and the Python loop
(docs/master.md), a plain numpy loop of the same discrete system (same matrices, same order of
operations), libcosim on the same native FMUs and the C-host floor (each FMU's doStep in a C
host). Targets: native with the C engine <= 0.3x the numpy loop; with pythonfmu FMUs the
master's own share (wall time minus the time the engine spends inside FMU calls, timed by the
engine in a profiled run) <= 5 %. Also the master's peak memory (target <= 300 MB, measured in
a fresh subprocess).

    python benchmarks/bench_master.py
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import time

import numpy as np

SCENARIO = {
    "name": "bench-feedback", "extends": "uncontrolled",
    "components": {
        "sensors": {"fmu": "Sensors"},
        "controller": {"fmu": "VelocityFeedback", "parameters": {"g[1]": 0.004}},
        "filter": {"fmu": "Butterworth"},
        "tendon": {"fmu": "ActiveTendon"}},
    "connections": (
        [{"from": f"frame.{q}[{i}]", "to": f"sensors.{q}[{i}]"} for q in "xva" for i in (1, 2, 3)]
        + [{"from": f"sensors.drift_velocity[{i}]", "to": f"controller.drift_velocity[{i}]"}
           for i in (1, 2, 3)]
        + [{"from": "controller.u", "to": "filter.u[1]", "delay": 0.035},
           {"from": "filter.y[1]", "to": "tendon.stroke_cmd"},
           {"from": "tendon.F", "to": "frame.F[1]"}]),
}


def master_run(native: bool = False, engine: str = "c", profile: bool = False
               ) -> tuple[float, int, dict]:
    import orchestrator.cosim.master as m
    from orchestrator.cosim.resolve import as_native
    from orchestrator.cosim.scenario import load

    s = load(SCENARIO)
    if native:
        s = as_native(s)  # specialized native FMUs (exported once, cached)
    m.run(load(SCENARIO, ["experiment.stop=0.5"]) if not native else
          as_native(load(SCENARIO, ["experiment.stop=0.5"])), engine=engine)  # warm
    plan = m.build_plan(s)
    try:
        r = m.execute(s, plan, progress=False, engine=engine, profile=profile)
    finally:
        for inst in plan.instances.values():
            inst.free()
    assert r.ok, r.message
    assert r.engine == engine, f"asked for the {engine} engine, {r.engine} ran"
    return r.wall_time_s, r.steps, {"x3_peak": r.peak("frame.x[3]"), "n_fmus": len(r.fmus),
                                    "profile": r.profile}


def numpy_loop() -> tuple[float, int, float]:
    """The same discrete system as one plain loop: ZOH frame, sensors, gain, delay, filter."""
    from fmu_kit.lti import zoh
    from fmu_kit.units import G0
    from structure_fmu.butterworth import analog_ss
    from structure_fmu.ground import load_record
    from structure_fmu.structure import Structure, drift_matrix

    h, n = 0.001, 31180
    s = Structure()
    ad, bd = s.discrete(h)
    e = drift_matrix()
    fa, fb, fc, _ = analog_ss(3, 5.0)
    fad, fbd = zoh(fa, fb, h)
    rec = load_record("elcentro")
    t = h * np.arange(n + 1)
    ag = 0.25 * G0 * np.interp(t, rec.t, rec.ag)
    g = np.array([0.004, 0.0, 0.0])
    gain = s.tendon_gain
    delay = 35
    ring = np.zeros(delay + 1)
    z = np.zeros(6)
    xf = np.zeros((3, 1))
    u = np.zeros(4)
    x3 = np.empty(n + 1)
    t0 = time.perf_counter()
    for k in range(n + 1):
        dv = e @ z[3:]  # sensors
        cmd = -g @ dv  # controller
        ring[k % (delay + 1)] = cmd
        delayed = ring[(k - delay) % (delay + 1)] if k >= delay else 0.0
        stroke = (fc @ xf)[0, 0]  # filter output at t_k
        u[0] = ag[k]
        u[1] = gain * stroke  # tendon
        x3[k] = z[2]
        if k == n:
            break
        z = ad @ z + bd @ u
        xf = fad @ xf + fbd * delayed
    wall = time.perf_counter() - t0
    return wall, n, float(np.abs(x3).max())


def native_breakdown(steps: int) -> dict:
    """The native loop's costs: one fmi2GetReal through ctypes (no model work), a doStep of
    each FMU through ctypes, the same loop in libcosim, each FMU's doStep in a C host."""
    import shutil
    from pathlib import Path

    import orchestrator.cosim.master as m
    from orchestrator.cosim.resolve import as_native
    from orchestrator.cosim.scenario import load

    out: dict = {}
    s = as_native(load(SCENARIO))
    plan = m.build_plan(s)
    try:
        a = plan.actions[0]
        i = a.inst
        n = 50000
        t0 = time.perf_counter()
        for _ in range(n):
            i.get_real(i.c, a.vrs, a.n, a.buf)
        out["get_us"] = 1e6 * (time.perf_counter() - t0) / n
        out["calls_per_step"] = len(plan.actions) + len(plan.instances)
        steps_us = {}
        for name, inst in plan.instances.items():
            t0 = time.perf_counter()
            for k in range(n):
                inst.do_step(inst.c, k * 1e-3, 1e-3)
            steps_us[name] = 1e6 * (time.perf_counter() - t0) / n
        out["doStep_ctypes_us"] = steps_us
    finally:
        for inst in plan.instances.values():
            inst.free()
    try:  # libcosim: the same six FMUs and connections, no delay (libcosim has none), 1 ms
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimSlave import CosimLocalSlave

        log_output_level(CosimLogLevel.ERROR)
        ex = CosimExecution.from_step_size(step_size=int(1e6))
        idx, vrs = {}, {}
        for name, comp in s.components.items():
            idx[name] = ex.add_local_slave(CosimLocalSlave(fmu_path=comp.fmu, instance_name=name))
            vrs[name] = {v.name.decode(): v.reference for v in ex.slave_variables(idx[name])}
        for c in s.connections:
            ex.connect_real_variables(idx[c.src], vrs[c.src][c.src_var], idx[c.dst],
                                      vrs[c.dst][c.dst_var])
        t0 = time.perf_counter()
        assert ex.simulate_until(int(round(steps * 1e-3 * 1e9)))
        out["libcosim_s"] = time.perf_counter() - t0
    except ImportError:
        out["libcosim_s"] = None
    cc = shutil.which("gcc")
    if cc:  # each FMU's doStep in the C host of tests/c_host (two instances + half again)
        import subprocess
        import tempfile

        import fmpy
        from fmpy import read_model_description

        root = Path(__file__).resolve().parents[1]
        tmp = Path(tempfile.mkdtemp())
        exe = tmp / "host"
        subprocess.run([cc, "-O2", "-o", str(exe), str(root / "tests/c_host/native_host.c"),
                        "-I", str(Path(fmpy.__file__).parent / "c-code"), "-ldl", "-lm"],
                       check=True)
        c_us = {}
        for name, comp in s.components.items():
            md = read_model_description(comp.fmu)
            d = Path(fmpy.extract(comp.fmu, unzipdir=str(tmp / name)))
            so = d / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
            ins = ",".join(f"{v.valueReference}:1" for v in md.modelVariables
                           if v.causality == "input") or "-"
            t0 = time.perf_counter()
            subprocess.run([str(exe), str(steps), "0.001", "2", str(so), md.guid, ins, "-"],
                           check=True, capture_output=True)
            c_us[name] = 1e6 * (time.perf_counter() - t0) / (2.5 * steps)
        out["doStep_c_host_us"] = c_us
    return out


def fmi_call_floor() -> tuple[float, int]:
    """Cost of one fmi2GetReal through pythonfmu's binary (1 variable, no model work) and the
    number of FMI calls the master makes per step for SCENARIO."""
    import orchestrator.cosim.master as m
    import orchestrator.cosim.scenario as sc

    plan = m.build_plan(sc.load(SCENARIO))
    try:
        a = plan.actions[0]
        i = a.inst
        n = 20000
        t0 = time.perf_counter()
        for _ in range(n):
            i.get_real(i.c, a.vrs, a.n, a.buf)
        per_call = (time.perf_counter() - t0) / n
        return per_call, len(plan.actions) + len(plan.instances)
    finally:
        for inst in plan.instances.values():
            inst.free()


def peak_memory_mb() -> float:
    code = ("import resource, bench_master as b; b.master_run(); "
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=__file__.rsplit("/", 1)[0], check=True)
    return float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    import os

    load0 = os.getloadavg()
    runs = {}
    for native in (True, False):
        for engine in ("c", "python"):
            runs[native, engine] = master_run(native, engine)
    wall_n, _, x3 = numpy_loop()
    _, _, prof_py = master_run(False, "c", profile=True)  # where the time goes (pythonfmu)
    _, _, prof_nat = master_run(True, "c", profile=True)
    nb = native_breakdown(runs[True, "c"][1])
    mem = peak_memory_mb()
    per_call, calls = fmi_call_floor()
    load1 = os.getloadavg()
    steps = runs[True, "c"][1]

    def us(w: float) -> float:
        return 1e6 * w / steps

    print(f"{steps} steps of {runs[True, 'c'][2]['n_fmus']} FMUs, 1 ms; load average "
          f"{load0[0]:.2f} before, {load1[0]:.2f} after ({os.cpu_count()} CPUs)")
    print(f"numpy loop              : {wall_n:7.3f} s = {us(wall_n):6.2f} us/step "
          f"(peak |x3| {x3:.6g} m)")
    for (native, engine), (w, _, info) in runs.items():
        print(f"{'native' if native else 'pythonfmu':9s} FMUs, {engine:6s} : {w:7.3f} s = "
              f"{us(w):6.2f} us/step = {w / wall_n:5.2f}x the numpy loop "
              f"(peak |x3| {info['x3_peak']:.6g} m)")
    ratio_c = runs[True, "c"][0] / wall_n
    print(f"target: native with the C engine <= 0.3x the numpy loop: {ratio_c:.2f}x "
          f"({'met' if ratio_c <= 0.3 else 'MISSED'})")
    if nb.get("libcosim_s") is not None:
        print(f"libcosim, the same native FMUs (no loop delay): {nb['libcosim_s']:.3f} s = "
              f"{us(nb['libcosim_s']):.2f} us/step; the C engine is "
              f"{nb['libcosim_s'] / runs[True, 'c'][0]:.1f}x faster")
    if nb.get("doStep_c_host_us"):
        c_sum = sum(nb["doStep_c_host_us"].values())
        print("C-host floor (each FMU's doStep in a C host, us): "
              + ", ".join(f"{k} {v:.3f}" for k, v in nb["doStep_c_host_us"].items())
              + f"; sum {c_sum:.2f} us/step")
    for name, prof in (("native", prof_nat["profile"]), ("pythonfmu", prof_py["profile"])):
        share = prof["master_s"] / prof["wall_s"]
        print(f"breakdown, {name} with the C engine (profiled run): wall {prof['wall_s']:.3f} s"
              f" = inside FMU calls {prof['fmu_calls_s']:.3f} s + the master "
              f"{prof['master_s']:.3f} s ({100 * share:.1f} %; of which in C outside the calls "
              f"{prof['engine_s'] - prof['fmu_calls_s']:.3f} s, Python "
              f"{prof['wall_s'] - prof['engine_s']:.3f} s)"
              + (f"; target <= 5 %: {'met' if share <= 0.05 else 'MISSED'}"
                 if name == "pythonfmu" else ""))
    print(f"python loop, native: {nb['calls_per_step']} FMI calls/step x {nb['get_us']:.2f} us "
          f"through ctypes; pythonfmu: {calls} x {1e6 * per_call:.2f} us per empty call")
    print(f"peak memory: {mem:6.1f} MB (master process, target <= 300 MB)")
    print(json.dumps({"steps": steps, "numpy_s": wall_n,
                      **{f"{'native' if n else 'pythonfmu'}_{e}_s": w
                         for (n, e), (w, _, _) in runs.items()},
                      "native_c_ratio": ratio_c, "libcosim_s": nb.get("libcosim_s"),
                      "doStep_c_host_us": nb.get("doStep_c_host_us"),
                      "profile_native": prof_nat["profile"],
                      "profile_pythonfmu": prof_py["profile"], "peak_mb": mem,
                      "load": [load0, load1],
                      "self_maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))


if __name__ == "__main__":
    main()
