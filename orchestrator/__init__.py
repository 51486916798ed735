"""Co-simulation master, scenarios, results and the ``mdof`` command line."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("mdof-active-control")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+local"

__all__ = ["__version__", "run"]


def run(scenario, overrides=None, **kwargs):
    """Run a scenario (name, path or dict) with ``--set``-style overrides; returns a Result."""
    from .master import run as _run

    return _run(scenario, overrides, **kwargs)
