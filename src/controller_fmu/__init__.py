"""Control algorithms of NCEER-88-0025, one module per algorithm (pure numpy/scipy cores).

``lqr`` (classical Riccati feedback), ``ioc`` (Yang's instantaneous optimal control),
``velocity_feedback``, and the shared ``modal`` and ``phase_shift`` design steps. The package
imports nothing, so an FMU carries only the modules its core imports.
"""
