"""A core's request to end the simulation cleanly (a leaf module: it imports nothing)."""


class Terminate(Exception):  # noqa: N818  (a request, not an error)
    """Raised by a core's :meth:`Core.advance` to end the simulation cleanly.

    The step is not taken (the state stays at ``t``); the FMU reports it to the importer as a
    request to terminate (FMI 2: ``fmi2Discard`` with ``fmi2Terminated`` true and
    ``fmi2LastSuccessfulTime`` = t; FMI 3: ``terminateSimulation``), with the message logged.
    Any other exception from ``advance`` is a refused step: ``fmi2Error`` / ``fmi3Error``.
    """
