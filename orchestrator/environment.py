"""Every environment variable the project reads, registered once with its kind and check.

No other module reads ``os.environ`` for its own variables (``tests/test_environment.py``
greps the tree): they call :func:`get`. ``mdof`` checks every registered variable that is set
once, at start (:func:`check`), before any output exists: a bad value is one line and exit 2,
not a failure of every point of a sweep or a message blaming a parameter. The README's table
of variables is :func:`table` (a test keeps them equal).
"""

from __future__ import annotations

import os
import re
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from orchestrator.errors import MdofError


def _folder(value: str) -> str | None:
    """A folder the tool may create: not a file, nor under one."""
    p = Path(value)
    for q in (p, *p.parents):
        if q.exists():
            return None if q.is_dir() else f"{q} is a file, not a folder"
    return None


def _log_file(value: str) -> str | None:
    """A file to append to: not a folder, in a folder that exists."""
    p = Path(value)
    if p.is_dir():
        return "is a folder, not a file"
    if not p.parent.is_dir():
        return f"its folder {p.parent} does not exist"
    return None


def _program(value: str) -> str | None:
    """A program on PATH or an executable file."""
    if shutil.which(value) or (Path(value).is_file() and os.access(value, os.X_OK)):
        return None
    return "no such program on PATH, nor an executable file"


def _choice(*allowed: str) -> Callable[[str], str | None]:
    def check(value: str) -> str | None:
        return None if value in allowed else f"must be {' or '.join(map(repr, allowed))}"
    return check


def _word(value: str) -> str | None:
    return None if re.fullmatch(r"[a-z][a-z0-9_-]*", value) else "must be a hook point's name"


@dataclass(frozen=True)
class Variable:
    """One environment variable: its ``kind`` (as the README's table shows it), what it
    does, its check (the reason a value is bad, or None) and bad values for the hostile
    suite (``{files}``: a folder of test files, as in ``tests/test_hostile.py``)."""

    name: str
    kind: str
    meaning: str
    check: Callable[[str], str | None]
    bad: tuple[str, ...]


REGISTRY: dict[str, Variable] = {v.name: v for v in (
    Variable("MDOF_FMU_DIR", "folder", "where the built FMUs are (default: the checkout's "
             "`fmus/`, else `./fmus`)", _folder, ("{files}/file.txt", "{files}/file.txt/sub")),
    Variable("MDOF_CACHE_DIR", "folder", "the root of the caches (compiled libraries, "
             "reference runs, design points): `$MDOF_CACHE_DIR/mdof`", _folder,
             ("{files}/file.txt", "{files}/file.txt/sub")),
    Variable("XDG_CACHE_HOME", "folder", "the same when `MDOF_CACHE_DIR` is not set (else "
             "`~/.cache`)", _folder, ("{files}/file.txt",)),
    Variable("CC", "program", "the C compiler (else `gcc` or `cc` on PATH)", _program,
             ("no-such-compiler-mdof", "{files}/file.txt")),
    Variable("MDOF_ENGINE", "`c` or `python`", "the stepping engine when `--engine` is not "
             "given (default `c`)", _choice("c", "python"), ("bogus", "C")),
    Variable("MDOF_ENGINE_CC", "`none`", "`none`: never compile the stepping engine (the "
             "Python loop runs)", _choice("none"), ("bogus",)),
    Variable("MDOF_COMPILE_LOG", "file", "append one line per compiler call made (tests "
             "count compiles)", _log_file, ("{files}", "{files}/missing/log.txt")),
    Variable("MDOF_TEST_HOOK", "hook point", "tests only: pause at this point "
             "(`orchestrator/cosim/interrupt.py`)", _word, ("Not A Point",)),
)}


def get(name: str) -> str | None:
    """The value of the registered variable ``name`` (None when unset or empty); a bad
    value is a one-line MdofError naming the variable."""
    var = REGISTRY[name]
    value = os.environ.get(name)
    if not value:
        return None
    why = var.check(value)
    if why is not None:
        raise MdofError(f"environment variable {name}={value!r}: {why}")
    return value


def check() -> None:
    """Every registered variable that is set, checked (:func:`get`): the first bad one is a
    one-line MdofError."""
    for name in REGISTRY:
        get(name)


def table() -> str:
    """The README's table of environment variables (markdown)."""
    rows = ["| variable | kind | what it does |", "|---|---|---|"]
    rows += [f"| `{v.name}` | {v.kind} | {v.meaning} |" for v in REGISTRY.values()]
    return "\n".join(rows) + "\n"
