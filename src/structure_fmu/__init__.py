"""Plant-side components of the NCEER-88-0025 laboratory: pure numpy/scipy cores.

Each core declares its ports once (:mod:`structure_fmu.ports`); the FMU adapter
(:mod:`structure_fmu.fmi_slave`) and the builder (:mod:`orchestrator.build`) read them.
"""

from .butterworth import Butterworth6Core, ButterworthCore
from .delay import DelayCore
from .frame import FrameCore, Structure
from .ground import GroundMotionCore
from .sensors import SensorsCore
from .tendon import ActiveTendonCore

PLANT_CORES = [GroundMotionCore, FrameCore, ActiveTendonCore, SensorsCore, ButterworthCore,
               Butterworth6Core, DelayCore]

__all__ = ["PLANT_CORES", "ActiveTendonCore", "Butterworth6Core", "ButterworthCore", "DelayCore",
           "FrameCore", "GroundMotionCore", "SensorsCore", "Structure"]
