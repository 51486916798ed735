"""Exit codes of every ``mdof`` command and the exceptions the command line maps to them.

| code | meaning |
|---|---|
| 0 | success, including a run an FMU asked to stop (fmi2Terminated) |
| 1 | the divergence guard stopped a run (or a sweep point diverged/failed) |
| 2 | bad input (scenario, sweep, option, file, FMU archive) or an FMU call failed |
| 3 | unexpected internal error: one line naming the file that holds the traceback |
| 130 | interrupted by SIGINT (Ctrl-C): what was computed is written |
| 143 | interrupted by SIGTERM: the same |
"""

from __future__ import annotations

import signal

OK = 0
DIVERGED = 1
BAD_INPUT = 2
INTERNAL = 3
SIGINT = 128 + signal.SIGINT  # 130
SIGTERM = 128 + signal.SIGTERM  # 143


class MdofError(Exception):
    """Bad input or a failed run: the message names the file, key, variable or FMU."""

    exit_code = BAD_INPUT


class Interrupted(Exception):
    """A SIGINT or SIGTERM stopped the command after it wrote what it had computed."""

    def __init__(self, signum: int, message: str = "") -> None:
        self.signum = signum
        self.exit_code = 128 + signum
        super().__init__(message or f"interrupted by {signal.Signals(signum).name}")
