"""A scenario run for two output steps: what the models refuse (an unknown parameter, a value
out of range), found before a long batch of runs (``mdof study``, ``mdof sweep --set``)."""

from __future__ import annotations

from collections.abc import Sequence

from orchestrator.cosim import scenario as sc
from orchestrator.errors import MdofError


def probe(scenario: str, sets: Sequence[str], what: str = "--set",
          fmus: str = "pythonfmu") -> None:
    """Run ``scenario`` with ``sets`` for two output steps on the ``fmus`` build the batch
    will run; MdofError naming ``sets`` and the models' refusal if it does not run."""
    from orchestrator.cosim.master import run
    from orchestrator.cosim.resolve import as_native, check_parameter_names

    s = sc.load(scenario, list(sets))
    h = s.output_interval or s.step
    shown = " ".join(f"{what} {x}" for x in sets)
    try:
        check_parameter_names(s)  # the same words on either build
    except MdofError as exc:
        raise MdofError(f"{shown}: {exc}") from None
    short = sc.load(scenario, [*sets, f"experiment.stop={s.start + 2 * h!r}"])
    try:
        res = run(as_native(short) if fmus == "native" else short)
    except MdofError as exc:  # the native build's design step refused it
        raise MdofError(f"{shown}: {s.name} does not run: {exc}") from None
    if not res.ok:
        raise MdofError(f"{shown}: {s.name} does not run: {res.message}")
