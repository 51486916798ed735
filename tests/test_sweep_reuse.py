"""FMU instance reuse across runs (master.reset_plan), the basis of the sweep workers."""

from __future__ import annotations

import numpy as np
import pytest

from orchestrator.cosim import master
from orchestrator.cosim import scenario as sc
from orchestrator.errors import MdofError

A = ["experiment.stop=1.0", "frame.x0[1]=0.01", "ground.scale=0.5"]
B = ["experiment.stop=1.5", "ground.scale=0.3", "delay.frame.ag=0.005"]


def test_reset_plan_equals_fresh_instances(fmu_dir):
    sa, sb = sc.load("uncontrolled", A), sc.load("uncontrolled", B)
    plan = master.build_plan(sa)
    comps = {n: i.c for n, i in plan.instances.items()}
    try:
        ra = master.execute(sa, plan)
        plan_b = master.reset_plan(sb, plan)
        assert {n: i.c for n, i in plan_b.instances.items()} == comps  # the same instances
        rb = master.execute(sb, plan_b)
        # and once more back to A: state, parameters and delay buffers do not leak
        ra2 = master.execute(sa, master.reset_plan(sa, plan_b))
    finally:
        for i in plan.instances.values():
            i.free()
    fresh_b = master.run(sb)
    assert rb.names == fresh_b.names
    assert np.array_equal(rb.time, fresh_b.time)
    assert np.array_equal(rb.data, fresh_b.data)  # bit for bit
    assert np.array_equal(ra2.data, ra.data)
    # A's initial displacement (a parameter B does not set) was reset to its start value 0
    assert ra["frame.x[1]"][0] == 0.01 and rb["frame.x[1]"][0] == 0.0
    assert not np.array_equal(ra.data[: len(rb.time)], rb.data[: len(ra.time)])


def test_reset_plan_refuses_another_fmu_set(fmu_dir):
    s = sc.load("uncontrolled", ["experiment.stop=0.1"])
    other = sc.load("uncontrolled", ["experiment.stop=0.1", f"frame.fmu={fmu_dir / 'Sensors.fmu'}"])
    assert master.fmu_set(s) != master.fmu_set(other)
    plan = master.build_plan(s)
    with pytest.raises(MdofError, match="another FMU set"):
        master.reset_plan(other, plan)
