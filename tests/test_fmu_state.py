"""FMU state (canGetAndSetFMUstate, canSerializeFMUstate) of every built FMU, through fmpy.

Save the state mid-run, step on, restore, step again: the outputs must be identical bit for bit.
The serialized state, restored into a second instance that has other parameters and another
history, must reproduce the first instance bit for bit too; without the restore that second
instance gives different outputs (so the comparison can fail). The adapter deep-copies the whole
core (structure_fmu/fmi_slave.py), so hidden state counts: filter and servo states, the sensors'
noise generator, a controller's held sample and its phase.
"""

from __future__ import annotations

import numpy as np
import pytest

from orchestrator.export.models import all_cores

from .fmi2_drive import input_value, instantiate, spec
from .util import model_params

MODELS = model_params(all_cores(), state=True)
H = 1e-3
SAVE_AT, RUN = 200, 300  # steps before the save, steps compared after it

#: parameters of instance a (states that matter) and of instance b (a different model)
PARAMS_A = {
    "GroundMotion": {"record": "whitenoise", "wn_seed": 3},
    "Frame": {"x0[1]": 0.002},
    "ActiveTendon": {"servo_bandwidth": 15.0},
    "Sensors": {"noise_drift": 1e-5, "noise_velocity": 1e-4, "seed": 4,
                "differentiator_bandwidth": 40.0},
    "VelocityFeedback": {"g[1]": 0.02},
}
PARAMS_B = {
    "GroundMotion": {"record": "whitenoise", "wn_seed": 9},
    "Frame": {"K[1,1]": 3.0e6},
    "ActiveTendon": {"servo_bandwidth": 30.0},
    "Sensors": {"noise_drift": 1e-5, "noise_velocity": 1e-4, "seed": 8,
                "differentiator_bandwidth": 20.0},
    "Butterworth": {"cutoff": 2.0},
    "Butterworth6": {"order": 2},
    "VelocityFeedback": {"g[1]": -0.05},
}


def params(model: str, which: dict, sample_period: float) -> dict:
    """Per-model parameters; a controller with a sample period samples and holds."""
    p = dict(which.get(model, {}))
    s = next(c for c in all_cores() if c.MODEL == model)
    if any(port.name == "sample_period" for port in s.ports()):
        p["sample_period"] = sample_period
    return p


def drive(f, s, k0: int, k1: int, scale: float = 1.0) -> np.ndarray:
    """Steps k0..k1-1 (set inputs, step, get outputs); row per step."""
    rows = []
    for k in range(k0, k1):
        if s.inputs:
            f.setReal(s.inputs, [input_value(scale, a, k, i) for i, a in enumerate(s.amps)])
        f.doStep(k * H, H)
        rows.append(f.getReal(s.outputs))
    return np.array(rows)


@pytest.mark.parametrize("model", MODELS)
def test_save_step_restore_step_is_identical(fmu_dir, tmp_path, model):
    s = spec(fmu_dir / f"{model}.fmu", tmp_path / model)
    a = instantiate(s, "a", params(model, PARAMS_A, 0.005))
    drive(a, s, 0, SAVE_AT)
    state = a.getFMUstate()
    y1 = drive(a, s, SAVE_AT, SAVE_AT + RUN)
    a.setFMUstate(state)
    y2 = drive(a, s, SAVE_AT, SAVE_AT + RUN)
    assert np.array_equal(y1, y2), f"{model}: restored run differs"
    assert np.abs(y1).max() > 0, f"{model}: outputs all zero, the test would be vacuous"

    a.setFMUstate(state)  # a restored state can be restored again
    blob = a.serializeFMUstate(state)
    a.freeFMUstate(state)
    assert np.array_equal(drive(a, s, SAVE_AT, SAVE_AT + RUN), y1)

    # a second instance: other parameters, other history (inputs x -0.5)
    b = instantiate(s, "b", params(model, PARAMS_B, 0.003))
    drive(b, s, 0, SAVE_AT, scale=-0.5)
    own = b.getFMUstate()
    y_other = drive(b, s, SAVE_AT, SAVE_AT + RUN)
    assert not np.array_equal(y_other, y1), f"{model}: b matches a without the restore"
    restored = b.deSerializeFMUstate(blob)
    b.setFMUstate(restored)
    b.freeFMUstate(restored)
    assert np.array_equal(drive(b, s, SAVE_AT, SAVE_AT + RUN), y1), f"{model}: deserialized"
    b.setFMUstate(own)  # and back to b's own state
    b.freeFMUstate(own)
    assert np.array_equal(drive(b, s, SAVE_AT, SAVE_AT + RUN), y_other)
    for f in (a, b):
        f.terminate()
        f.freeInstance()
