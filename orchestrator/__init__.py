"""Co-simulation master, scenarios, results, studies and the ``mdof`` command line.

Subpackages, each depending only on those after it (README, "Layout"): ``cli`` → ``study`` →
``analysis`` / ``sweep`` / ``interop`` → ``cosim`` → ``host``; only ``cosim.resolve`` reaches
``build``. Nothing imports ``cli``.
"""

from orchestrator.version import __version__

__all__ = ["__version__", "run"]


def run(scenario, overrides=None, **kwargs):
    """Run a scenario (name, path or dict) with ``--set``-style overrides; returns a Result."""
    from orchestrator.cosim.master import run as _run

    return _run(scenario, overrides, **kwargs)
