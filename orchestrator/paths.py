"""Where built FMUs, shipped scenarios and results live."""

from __future__ import annotations

from pathlib import Path

from orchestrator import environment

PACKAGE = Path(__file__).resolve().parent
SCENARIOS = PACKAGE / "scenarios"


def fmu_dir() -> Path:
    """``$MDOF_FMU_DIR``, else the source checkout's ``fmus/``, else ``./fmus``."""
    env = environment.get("MDOF_FMU_DIR")
    if env:
        return Path(env)
    repo = PACKAGE.parent / "fmus"
    if (PACKAGE.parent / "pyproject.toml").is_file():
        return repo
    return Path.cwd() / "fmus"
