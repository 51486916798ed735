"""Control algorithms of NCEER-88-0025, one module per algorithm (pure numpy/scipy cores).

Each algorithm module lists the cores it packages as FMUs in a module-level ``CORES`` list;
they are collected here, in module-name order, for ``mdof build``.
"""

import importlib
import pkgutil

CONTROLLER_CORES: list = []
for _m in sorted(m.name for m in pkgutil.iter_modules(__path__)):
    CONTROLLER_CORES.extend(getattr(importlib.import_module(f"{__name__}.{_m}"), "CORES", []))
