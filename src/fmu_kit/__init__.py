"""The FMU framework every component is built on, with no model in it.

``ports`` (port declarations and the core protocol), ``binding`` (a core's values by port,
shared by both adapters), ``fmi2_slave`` and ``fmi3_slave`` (the pythonfmu / pythonfmu3
adapters), ``fmi3_vars`` (ports grouped into FMI 3 arrays), ``units`` (SI unit definitions and
the report's unit conversions) and ``lti`` (exact discretization helpers).
"""
