"""The models ``mdof build`` packages: every core of the source tree, in build order."""

from __future__ import annotations

from controller_fmu.ioc import IocClosedLoopCore, IocOpenClosedLoopCore, IocOpenLoopCore
from controller_fmu.lqr import LqrControllerCore
from controller_fmu.velocity_feedback import VelocityFeedbackCore
from fmu_kit.ports import Core
from structure_fmu.butterworth import Butterworth6Core, ButterworthCore
from structure_fmu.delay import DelayCore
from structure_fmu.frame import FrameCore
from structure_fmu.ground import GroundMotionCore
from structure_fmu.nonlinear_frame import NonlinearFrameCore
from structure_fmu.sensors import SensorsCore
from structure_fmu.tendon import ActiveTendonCore

#: plant side, then the controllers; NonlinearFrame last (it needs openseespy)
CORES: tuple[type[Core], ...] = (
    GroundMotionCore, FrameCore, ActiveTendonCore, SensorsCore, ButterworthCore, Butterworth6Core,
    DelayCore, IocOpenLoopCore, IocClosedLoopCore, IocOpenClosedLoopCore, LqrControllerCore,
    VelocityFeedbackCore, NonlinearFrameCore)


def all_cores() -> list[type[Core]]:
    """Every component that ``mdof build`` packages."""
    return list(CORES)


def select_cores(only=None) -> list[type[Core]]:
    """Every core, or those whose model identifier is in ``only`` (unknown names: KeyError)."""
    cores = all_cores()
    if only:
        wanted = set(only)
        unknown = wanted - {c.MODEL for c in cores}
        if unknown:
            raise KeyError(f"unknown FMU {sorted(unknown)[0]!r}; known: "
                           f"{', '.join(c.MODEL for c in cores)}")
        cores = [c for c in cores if c.MODEL in wanted]
    return cores


def core_by_model(model: str) -> type[Core]:
    """The core class of a model identifier."""
    for c in CORES:
        if c.MODEL == model:
            return c
    raise KeyError(model)
