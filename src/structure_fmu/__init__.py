"""Plant-side components of the NCEER-88-0025 laboratory: pure numpy/scipy cores.

``structure`` holds the frame's data (Table 5-I) shared with the controllers; ``frame``,
``ground``, ``tendon``, ``sensors``, ``butterworth`` and ``delay`` one core each;
``report_numbers`` the report's published values. The package imports nothing, so an FMU
carries only the modules its core imports.
"""
