"""Test helpers."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

#: what a child process must share with this one for OpenBLAS to pick the same kernel: the
#: variables OpenBLAS reads at load (OPENBLAS_CORETYPE, OPENBLAS_L2_SIZE, thread counts)
BLAS_PREFIXES = ("OPENBLAS_", "OMP_NUM_THREADS", "GOTO_")


def blas_env() -> dict[str, str]:
    """This process's BLAS variables (:data:`BLAS_PREFIXES`), to pass on to a child."""
    return {k: v for k, v in os.environ.items() if k.startswith(BLAS_PREFIXES)}


def clean_env() -> dict[str, str]:
    """A host without Python: ``PATH=/usr/bin:/bin`` and nothing else but :func:`blas_env`.

    A pythonfmu FMU in a C host starts its own interpreter, whose numpy loads OpenBLAS
    afresh: without this process's ``OPENBLAS_*`` it may pick another kernel than the master
    here and compute other last bits (docs/hosts.md, "Bit identity")."""
    return {"PATH": "/usr/bin:/bin", **blas_env()}


def clean_env_argv() -> list[str]:
    """:func:`clean_env` as an ``env -i`` prefix of a command line."""
    return ["env", "-i", *(f"{k}={v}" for k, v in clean_env().items())]


def blas_kernel() -> str:
    """The kernel OpenBLAS chose in this process (numpy's bundled scipy-openblas), or ""."""
    import ctypes

    libs = Path(np.__file__).parent.parent / "numpy.libs"
    for lib in sorted(libs.glob("libscipy_openblas*.so")):
        dll = ctypes.CDLL(str(lib))
        for name in ("scipy_openblas_get_corename64_", "scipy_openblas_get_corename"):
            fn = getattr(dll, name, None)
            if fn is not None:
                fn.restype = ctypes.c_char_p
                return fn().decode()
    return ""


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
