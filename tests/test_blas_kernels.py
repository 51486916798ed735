"""Bit-identity claims that hold under every BLAS kernel this machine can run (docs/hosts.md,
"Bit identity and the BLAS kernel").

OpenBLAS picks its kernel when it loads: from ``OPENBLAS_CORETYPE`` if set, else from the CPU.
Each case runs its check in a child process under one kernel: ``OPENBLAS_*`` unset (the CPU's
own choice), ``OPENBLAS_CORETYPE=Haswell``, and ``=SkylakeX`` where the CPU has AVX-512. Only
the cross-host tests are rerun there, not the suite.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
#: the tests whose claim is bit identity between two processes (a C host and this master)
CROSS_HOST = [
    "tests/test_c_host.py::test_every_fmu_runs_in_a_c_host_without_python",
    "tests/test_fmi3.py::test_c_fmi3_host_without_python_runs_two_instances_and_restores_state",
]


def _avx512() -> bool:
    try:
        return " avx512f" in Path("/proc/cpuinfo").read_text()
    except OSError:
        return False


KERNELS = [None, "Haswell", *(["SkylakeX"] if _avx512() else [])]
IDS = ["unset" if k is None else k for k in KERNELS]


def kernel_env(kernel: str | None) -> dict[str, str]:
    """This process's environment with OpenBLAS's kernel choice replaced: every ``OPENBLAS_*``
    removed for None, else ``OPENBLAS_CORETYPE=kernel`` (the other ``OPENBLAS_*`` kept)."""
    env = {k: v for k, v in os.environ.items()
           if not k.startswith("OPENBLAS_") or (kernel is not None and k != "OPENBLAS_CORETYPE")}
    if kernel is not None:
        env["OPENBLAS_CORETYPE"] = kernel
    return env


def _child(code: str, kernel: str | None) -> dict:
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=kernel_env(kernel),
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


DESIGN = """
import json
from tests.util import blas_kernel
from structure_fmu.structure import Structure
ad, bd = Structure().discrete(0.001)
print(json.dumps({"kernel": blas_kernel(), "ad": [x.hex() for x in ad.ravel()],
                  "bd": [x.hex() for x in bd.ravel()]}))
"""


@pytest.mark.parametrize("kernel", KERNELS, ids=IDS)
def test_cross_host_bit_identity_holds_under_the_kernel(kernel, fmu_dir):
    """The C-host tests (a gcc-built FMI 2 / FMI 3 host under ``env -i``, against this
    master, ``array_equal``) pass in a child whose OpenBLAS runs ``kernel``: both processes
    get the same ``OPENBLAS_*``, so they compute the same bits whatever the kernel."""
    want = _child(DESIGN, kernel)["kernel"]
    if kernel is not None:
        assert want.lower() == kernel.lower(), (kernel, want)  # the child really runs it
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           *CROSS_HOST], cwd=ROOT, env=kernel_env(kernel), capture_output=True,
                          text=True, timeout=900)
    tail = proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else proc.stderr[-500:]
    assert proc.returncode == 0, f"under {want}: {proc.stdout[-3000:]}"
    assert " passed" in tail and "failed" not in tail, tail


def test_a_design_step_depends_on_the_kernel_at_about_1e14():
    """``Structure().discrete(0.001)`` (the ZOH of the frame, expm through BLAS) under each
    kernel: equal to 1e-13 relative of each matrix's largest entry, not always bit for bit.
    That is why a pythonfmu FMU and a design step are claimed equal across hosts only at
    about 1e-14, while a native FMU archive carries its numbers and computes the same bits
    on every host."""
    runs = {k or "unset": _child(DESIGN, k) for k in KERNELS}
    mats = {k: {m: np.array([float.fromhex(x) for x in r[m]]) for m in ("ad", "bd")}
            for k, r in runs.items()}
    first = next(iter(mats.values()))
    worst = 0.0
    for m in mats.values():
        for name in ("ad", "bd"):
            scale = np.abs(first[name]).max()
            assert scale > 0
            worst = max(worst, float(np.abs(m[name] - first[name]).max() / scale))
    assert worst < 1e-13, (worst, {k: r["kernel"] for k, r in runs.items()})
