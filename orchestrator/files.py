"""Files the tool reads and writes, each rule written once.

* :func:`read_bytes`: a file the user gives, read with a bound (:data:`MAX_BYTES`, a regular
  file only, its header checked first): a huge file, /dev/zero or a FIFO is refused in one
  line before it is read whole.
* :func:`content_digest`: the sha256 of a file, streamed: what a cache key holds for a file.
* :func:`read_text`: a file the user gives (scenario, sweep, parameter set, targets) as UTF-8
  text, a byte-order mark skipped (spreadsheets and editors write one); a file that is missing,
  a folder, unreadable or not UTF-8 is a one-line :class:`~orchestrator.errors.MdofError`.
* :func:`read_toml`: the same, parsed as TOML.
* :func:`replacing`: the one way a file is written atomically (a fresh temporary name beside
  it, renamed onto it), with the mode any new file gets (0o666 less the umask);
  :func:`write_text` and every archive, compiled library and cached result go through it.
* :func:`json_text` / :func:`write_json`: strict JSON, what every JSON file and ``--json``
  output of the tool goes through. JSON has no NaN and no Infinity: a non-finite number is
  written as null and listed, by its JSON Pointer, under the top-level key :data:`NON_FINITE`
  with a note saying why (``docs/master.md``, "Files").
"""

from __future__ import annotations

import errno
import hashlib
import json
import math
import os
import secrets
import stat
import tomllib
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from orchestrator.errors import MdofError

BOM = "\ufeff"
#: the largest file the user names that the tool reads (scenario, sweep, record, targets,
#: description file): 64 MiB, 30x El Centro's record as a description file
MAX_BYTES = 64 * 2**20
#: the key that lists the values written as null because they were not finite numbers
NON_FINITE = "non_finite"
NON_FINITE_NOTE = ("JSON has no NaN or Infinity: these values are not finite numbers and are "
                   "written as null")


def why(exc: OSError) -> str:
    """An OSError in a few words (the file system's reason)."""
    if exc.errno == errno.ENAMETOOLONG:
        return "a name is too long for the file system"
    return exc.strerror or str(exc)


def read_bytes(path: str | Path, what: str = "", limit: int = MAX_BYTES,
               head: bytes = b"") -> bytes:
    """The bytes of the user's file ``path``, read with a bound: a file that is not a regular
    file (a FIFO, a device such as /dev/zero), is larger than ``limit`` bytes or does not
    start with ``head`` is refused before it is read whole (one-line MdofError; ``what``
    prefixes it)."""
    p = Path(path)
    where = f"{what} {p}" if what else str(p)
    try:
        st = p.stat()
        if stat.S_ISDIR(st.st_mode):
            raise MdofError(f"{where}: is a folder, not a file")
        if not stat.S_ISREG(st.st_mode):
            raise MdofError(f"{where}: not a regular file (a pipe or a device is not read)")
        if st.st_size > limit:
            raise MdofError(f"{where}: {st.st_size} bytes, more than the {limit} bytes "
                            "a file may have here")
        with open(p, "rb") as f:
            first = f.read(len(head))
            if first != head:
                raise MdofError(f"{where}: not a file of this kind (it does not start with "
                                f"{head.decode(errors='replace')!r})")
            data = first + f.read(limit + 1 - len(head))  # a file that grew meanwhile: bounded
    except FileNotFoundError:
        raise MdofError(f"{where}: file not found") from None
    except OSError as exc:
        raise MdofError(f"{where}: cannot read: {why(exc)}") from None
    if len(data) > limit:
        raise MdofError(f"{where}: more than the {limit} bytes a file may have here")
    return data


def content_digest(path: str | Path) -> bytes:
    """The sha256 of the regular file ``path`` (streamed, never held whole), or b"" when
    ``path`` names no regular file: what a cache key adds for a value that may be a file."""
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            return b""
        with open(path, "rb") as f:
            return hashlib.file_digest(f, "sha256").digest()
    except (OSError, ValueError):
        return b""


def read_text(path: str | Path, what: str = "", limit: int = MAX_BYTES) -> str:
    """The UTF-8 text of ``path`` (a leading byte-order mark dropped), read with the bound
    ``limit`` (:func:`read_bytes`); ``what`` prefixes the message (``--targets``) of the
    MdofError for a file that cannot be read."""
    p = Path(path)
    where = f"{what} {p}" if what else str(p)
    data = read_bytes(p, what, limit)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MdofError(f"{where}: not UTF-8 text (byte {exc.start}); save the file as "
                        "UTF-8") from None
    return text[1:] if text.startswith(BOM) else text


def read_toml(path: str | Path) -> dict[str, Any]:
    """A TOML file's data; MdofError for a file that cannot be read, is not UTF-8 or not TOML."""
    text = read_text(path)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise MdofError(f"{path}: TOML syntax error: {exc}") from None


@contextmanager
def replacing(path: Path) -> Iterator[Path]:
    """A new empty file beside ``path`` under a name no other writer has, renamed onto
    ``path`` when the block ends without an exception, removed when it raises.

    Processes and threads writing the same file each rename a whole one. The file is created
    with mode 0o666 less the umask, as ``open`` creates one (0o644 under umask 022), not 0o600
    as ``tempfile.mkstemp`` does: the mode is what ``path`` keeps. OSError propagates.
    """
    while True:
        tmp = path.with_name(f".{path.name[:40]}.{secrets.token_hex(6)}.part")
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            break
        except FileExistsError:
            continue
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (:func:`replacing`)."""
    try:
        with replacing(path) as tmp:
            tmp.write_text(text)
    except OSError as exc:
        raise MdofError(f"cannot write {path}: {why(exc)}") from None


def _pointer(parts: tuple[str, ...]) -> str:
    """A JSON Pointer (RFC 6901): ``/variables/frame.x[1]/peak``."""
    return "".join("/" + p.replace("~", "~0").replace("/", "~1") for p in parts)


def _finite(v: Any, at: tuple[str, ...], bad: dict[str, str]) -> Any:
    """``v`` as plain JSON data: numpy values as Python ones, a non-finite float as None
    (recorded in ``bad`` by its pointer)."""
    if hasattr(v, "tolist") and not isinstance(v, str | bytes):  # numpy scalars and arrays
        v = v.tolist()
    if isinstance(v, float):
        if math.isfinite(v):
            return v
        bad[_pointer(at)] = "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
        return None
    if isinstance(v, dict):
        return {str(k): _finite(x, (*at, str(k)), bad) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_finite(x, (*at, str(i)), bad) for i, x in enumerate(v)]
    if v is None or isinstance(v, str | int | bool):
        return v
    return str(v)  # paths, dates, anything else: its text


def json_text(data: Any, indent: int | None = None, **kw: Any) -> str:
    """``data`` as strict JSON (see the module docstring); ``kw`` goes to :func:`json.dumps`."""
    bad: dict[str, str] = {}
    clean = _finite(data, (), bad)
    if bad and isinstance(clean, dict):
        earlier = clean.get(NON_FINITE)  # data read back from a file this wrote
        known = earlier.get("values", {}) if isinstance(earlier, dict) else {}
        clean[NON_FINITE] = {"note": NON_FINITE_NOTE, "values": {**known, **bad}}
    return json.dumps(clean, indent=indent, allow_nan=False, **kw)


def write_json(path: Path, data: Any, indent: int | None = 2) -> None:
    """``data`` as strict JSON into ``path``, atomically."""
    write_text(path, json_text(data, indent) + "\n")
