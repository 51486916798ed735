"""Every one of our FMUs in fmpy's simulate_fmu with fmpy's default settings, against our
master's run of the same FMU at the same step.

With no output interval given, fmpy steps a co-simulation FMU at its DefaultExperiment
stepSize doubled until at most 1000 steps fit (``fixedInternalStepSize`` first, for FMI 3):
16 ms for the 10 s defaults, 1 ms for the Delay. The controllers then take steps longer than
their sample period (IOC: 1 ms), which the sample rule (fmu_kit.sampling) covers. fmpy uses
``canHandleVariableCommunicationStepSize`` only to shorten the last step to the stop time.
"""

from __future__ import annotations

import fmpy
import numpy as np
import pytest

import orchestrator
from orchestrator import paths
from orchestrator.export.models import select_cores

from .util import model_params

MODELS = model_params(select_cores(None))


def _fmpy_interval(md) -> tuple[float, float, float]:
    ex = md.defaultExperiment
    t0, t1, h = float(ex.startTime), float(ex.stopTime), float(ex.stepSize)
    while (t1 - t0) / h > 1000:
        h *= 2
    return t0, t1, h


def test_there_are_thirteen():
    assert len(MODELS) == 13


@pytest.mark.parametrize("model", MODELS)
def test_fmpy_default_settings_equal_our_master(model):
    path = paths.fmu_dir() / f"{model}.fmu"
    md = fmpy.read_model_description(str(path))
    assert md.coSimulation.canHandleVariableCommunicationStepSize
    res = fmpy.simulate_fmu(str(path))  # fmpy's defaults: no interval, stop or step given
    t0, t1, h = _fmpy_interval(md)
    n = int(np.floor((t1 - t0) / h + 1e-9))  # whole steps; fmpy shortens a last partial one
    assert np.allclose(np.diff(res["time"][:n + 1]), h) and res["time"][-1] == pytest.approx(t1)
    assert len(res) == n + 1 + (not np.isclose(n * h, t1 - t0))
    r = orchestrator.run({"name": model, "experiment": {"start": t0, "stop": t0 + n * h,
                                                        "step": h},
                          "components": {"m": {"fmu": model}}})
    assert r.ok and len(r.time) == n + 1
    outs = [v.name for v in md.modelVariables if v.causality == "output"]
    for name in outs:  # fmpy's step sizes are differences of its time points (an ulp off h)
        np.testing.assert_allclose(res[name][:n + 1], r[f"m.{name}"], rtol=1e-12, atol=1e-300,
                                   err_msg=name)
