"""A scenario run for two output steps: what the models refuse (an unknown parameter, a value
out of range), found before a long batch of runs (``mdof study``, ``mdof sweep --set``)."""

from __future__ import annotations

from collections.abc import Sequence

from orchestrator.cosim import scenario as sc
from orchestrator.errors import MdofError


def probe(scenario: str, sets: Sequence[str], what: str = "--set") -> None:
    """Run ``scenario`` with ``sets`` for two output steps; MdofError naming ``sets`` and the
    models' refusal if it does not run."""
    from orchestrator.cosim.master import run

    s = sc.load(scenario, list(sets))
    h = s.output_interval or s.step
    res = run(scenario, [*sets, f"experiment.stop={s.start + 2 * h!r}"])
    if not res.ok:
        shown = " ".join(f"{what} {x}" for x in sets)
        raise MdofError(f"{shown}: {s.name} does not run: {res.message}")
