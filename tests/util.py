"""Test helpers."""

from __future__ import annotations

import numpy as np


def steady_state_fit(t: np.ndarray, y: np.ndarray, f: float) -> complex:
    """Least-squares complex amplitude A of y ~ Re(A exp(i 2 pi f t)) + c."""
    w = 2 * np.pi * f
    basis = np.column_stack([np.cos(w * t), -np.sin(w * t), np.ones_like(t)])
    (a, b, _), *_ = np.linalg.lstsq(basis, y, rcond=None)
    return complex(a, b)


def missing_requirement(core) -> str:
    """Why ``core`` cannot run here (a distribution of its ``REQUIRES`` is not installed), or ""."""
    import importlib.util

    for name in core.REQUIRES:
        try:
            found = importlib.util.find_spec(name) is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            return (f"{core.MODEL} needs {name}, which is not installed "
                    "(pip install 'mdof-active-control[opensees]')")
    return ""


#: why a core without FMU state (canGetAndSetFMUstate false) is left out of a state test
NO_STATE = "{} has no FMU state: its OpenSees model lives in a child process (canGetAndSetFMUstate false)"


def model_params(cores, *, state: bool = False, native: bool = False) -> list:
    """``pytest.param`` per core's MODEL, skipped with the reason where it cannot take part:
    its required distribution is missing; ``state``: it has no FMU state; ``native``: it has
    no native export."""
    import pytest

    out = []
    for c in cores:
        why = missing_requirement(c) or (state and not c.FMU_STATE and NO_STATE.format(c.MODEL)) \
            or (native and c.NOT_NATIVE and f"{c.MODEL} has no native FMU: {c.NOT_NATIVE}")
        out.append(pytest.param(c.MODEL, marks=pytest.mark.skip(reason=why)) if why
                   else c.MODEL)
    return out


def runnable_models(cores, *, state: bool = False) -> list[str]:
    """The MODELs of ``cores`` that can run here (``state``: and have FMU state), for tests
    that loop over every FMU in one host run."""
    return [c.MODEL for c in cores if not missing_requirement(c) and (c.FMU_STATE or not state)]
