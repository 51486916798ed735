"""The registry the command modules add themselves to (``@command``)."""

from __future__ import annotations

import argparse
from collections.abc import Callable

#: name -> (help, function that adds the arguments and returns the runner)
COMMANDS: dict[str, tuple[str, Callable[[argparse.ArgumentParser], Callable]]] = {}


def command(name: str, help_: str):
    """Register ``mdof NAME``: the decorated function adds arguments, returns the runner."""

    def deco(fn):
        COMMANDS[name] = (help_, fn)
        return fn

    return deco
