"""Shared fixtures: FMUs built once per session from this source tree."""

from __future__ import annotations

from pathlib import Path

import pytest

from orchestrator import paths
from orchestrator.build import build_all


@pytest.fixture(scope="session")
def fmu_dir() -> Path:
    """The fmus/ folder with every FMU freshly built."""
    build_all()
    return paths.fmu_dir()

