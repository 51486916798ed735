"""Shared fixtures: FMUs built once per session from this source tree."""

from __future__ import annotations

from pathlib import Path

import pytest

from orchestrator import paths
from orchestrator.export.fmi2 import build_all
from orchestrator.host.archive import scrub_sys_path


@pytest.fixture(scope="session")
def fmu_dir() -> Path:
    """The fmus/ folder with every FMU freshly built."""
    build_all()
    return paths.fmu_dir()



@pytest.fixture(scope="module")
def private_fmu_dir(tmp_path_factory) -> Path:
    """This tree's FMUs (FMI 2, and FMI 3 in ``fmi3/``) built into a folder of this module only.

    ``MDOF_FMU_DIR`` points there for the module, so scenario names resolve to it. Other
    processes that share fmus/ (concurrent test runs of other source states) cannot rebuild
    an FMU under the module's feet.
    """
    from orchestrator.export.fmi3 import build_all3

    d = tmp_path_factory.mktemp("fmus")
    mp = pytest.MonkeyPatch()
    mp.setenv("MDOF_FMU_DIR", str(d))
    build_all(d)
    build_all3(d / "fmi3")
    yield d
    mp.undo()


@pytest.fixture(autouse=True)
def _no_fmu_resources_on_sys_path():
    """Tests that drive FMUs through fmpy directly leave pythonfmu's resources folders on
    sys.path; processes spawned later would import the FMU's copies of our packages."""
    yield
    scrub_sys_path()


@pytest.fixture(scope="session")
def cfmu(tmp_path_factory):
    """``cfmu(name)``: path of a C test FMU of tests/cfmus (built once per session)."""
    from .cfmus import build_test_fmu

    d = tmp_path_factory.mktemp("cfmus")
    return lambda name: build_test_fmu(name, d)
