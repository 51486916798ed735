"""The kinds of the command line's values: each option and positional names one as its
``type``, which converts (and for numbers checks) the text when the command line is parsed.

A refused value is one line, ``mdof COMMAND: error: argument --OPTION: ...``, exit code 2.
The kind also tells ``tests/test_hostile.py`` what a bad value of the option is: every option
of every registered command has one (a number's range, an output folder, a scenario, ...).
Files and folders are checked where they are used (``cosim.output.claim``,
``files.read_text``), before any work.
"""

from __future__ import annotations

import argparse
import math

#: worker processes of one local Dask cluster at most (each loads its own FMUs and Python)
MAX_WORKERS = 256


class Kind:
    """A value's kind; the base converts nothing."""

    #: what the value is, in the help's terms
    label = "value"
    #: a valid value (``tests/test_hostile.py`` builds each command's valid line from them)
    example = "x"

    def __call__(self, text: str) -> object:
        return text

    def __repr__(self) -> str:  # argparse names the type by it
        return self.label


class Number(Kind):
    """A finite number in [lo, hi] (``above``: lo itself excluded); ``integer``: whole.

    Every number has both bounds: a value no command can use (0 workers of a cluster, a
    step of 1e-300 s, 1e300 evaluations) is refused before any work.
    """

    def __init__(self, lo: float, hi: float, integer: bool = False, above: bool = False,
                 unit: str = "") -> None:
        self.lo, self.hi, self.integer, self.above, self.unit = lo, hi, integer, above, unit
        self.label = "integer" if integer else "number"
        ex = min(max(lo, 1), hi) if integer or lo <= 0 else lo
        self.example = f"{ex:g}" if not (above and ex == lo) else f"{(lo + hi) / 2:g}"

    def range_text(self) -> str:
        u = f" {self.unit}" if self.unit else ""
        lo = f"> {self.lo:g}" if self.above else f">= {self.lo:g}"
        return f"{'an integer' if self.integer else 'a number'} {lo} and <= {self.hi:g}{u}"

    def __call__(self, text: str) -> float | int:
        try:
            v: float | int = int(text, 10) if self.integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r}: expected {self.range_text()}") from None
        if not math.isfinite(v) or v < self.lo or (self.above and v == self.lo) or v > self.hi:
            raise argparse.ArgumentTypeError(f"{text}: expected {self.range_text()}")
        return v


class Numbers(Number):
    """Comma-separated numbers, each a :class:`Number` of the given range."""

    def __call__(self, text: str) -> list[float | int]:  # type: ignore[override]
        items = [t for t in text.split(",") if t.strip()]
        if not items:
            raise argparse.ArgumentTypeError(f"{text!r}: expected comma-separated numbers")
        return [super(Numbers, self).__call__(t.strip()) for t in items]


class Items(Kind):
    """A comma-separated subset of ``choices`` (at least one)."""

    def __init__(self, choices: list[str]) -> None:
        self.choices = list(choices)
        self.label = "list"
        self.example = self.choices[0]

    def __call__(self, text: str) -> list[str]:
        items = [t.strip() for t in text.split(",") if t.strip()]
        bad = [t for t in items if t not in self.choices]
        if bad or not items:
            raise argparse.ArgumentTypeError(
                f"{text!r}: expected a comma-separated subset of {', '.join(self.choices)}")
        return items


class Folder(Kind):
    """An output folder (``--out``, ``--dest``): checked by ``cosim.output.make_folder`` /
    ``claim`` before the command works."""

    label = "folder"
    example = "{tmp}/out"


class OutputFile(Kind):
    """A file to write (``export-ssp -o``): its folder is checked before it is written."""

    label = "file"
    example = "{tmp}/out.ssp"


class Scenario(Kind):
    """A shipped scenario name or a ``.toml`` path."""

    label = "scenario"
    example = "uncontrolled"


class SweepFile(Kind):
    """A shipped sweep name or a ``.toml`` path."""

    label = "sweep"
    example = "smoke"


class BuildingFile(Kind):
    """A shipped building name or a ``.toml`` path (``docs/buildings.md``)."""

    label = "building"
    example = "table-5-i"


class Targets(Kind):
    """A targets CSV or the name of a shipped one."""

    label = "targets"
    example = "table-5-iii-uncontrolled"


class Fmu(Kind):
    """A built FMU's name or an ``.fmu`` path."""

    label = "fmu"
    example = "Frame"


class Model(Kind):
    """A model name of this source tree (``mdof build Frame``)."""

    label = "model"
    example = "Frame"


class Assignment(Kind):
    """``KEY=VALUE`` (``--set``), checked by ``cosim.scenario.apply_override``."""

    label = "assignment"
    example = "experiment.stop=0.01"


class Variation(Kind):
    """``TARGET=DIST`` (``mdof robust --vary``), checked by ``analysis.uncertainty``."""

    label = "variation"
    example = "frame.K=scale:uniform:0.9:1.1"


class Fit(Kind):
    """``PARAM=LO:HI[:START]`` (``--fit``), checked by ``study.calibration.parse_fit``."""

    label = "fit"
    example = "frame.modal_damping[1]=0.002:0.2"


class Address(Kind):
    """A Dask scheduler's ``tcp://HOST:PORT``."""

    label = "address"
    example = "tcp://127.0.0.1:8786"

    def __call__(self, text: str) -> str:
        from orchestrator.errors import MdofError
        from orchestrator.sweep.engine import check_scheduler

        try:
            check_scheduler(text)
        except MdofError as exc:
            raise argparse.ArgumentTypeError(str(exc).removeprefix("--scheduler ")) from None
        return text
