"""What an FMU carries: the transitive import closure of its core within our packages.

An FMU of ``FrameCore`` carries ``structure_fmu/frame.py``, what it imports (``structure``,
``fmu_kit.ports``, ...), the adapter and every package ``__init__`` on the way, and the data
files that a carried module declares in a module-level ``PACKAGE_DATA`` tuple, and nothing
else: its GUID changes when its own code changes, not when another model's does. Imports are
read from the source (``ast``), every import statement counted, so nothing is imported here.

:func:`carried_contents` gives what goes into the archive: the same files under names of their
own (``mdof_<8 hex>_structure_fmu``), so an FMU runs the code it carries in any Python host.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import importlib.util
import re
import threading
from collections.abc import Iterable
from pathlib import Path

#: the packages whose modules an FMU carries (third-party packages must be installed)
OWN = ("fmu_kit", "structure_fmu", "controller_fmu")


_AST = threading.Lock()


def _parse(text: str, where: str) -> ast.Module:
    """``ast.parse`` under one lock: CPython 3.11 fails with "SystemError: AST constructor
    recursion depth mismatch" when two threads convert ASTs at once (a report's stability
    section runs beside its runs, and both may describe FMUs)."""
    with _AST:
        return ast.parse(text, where)


def _source(module: str) -> tuple[Path, bool]:
    """(file, is_package) of one of our modules."""
    spec = importlib.util.find_spec(module)
    if spec is None or spec.origin is None:
        raise ModuleNotFoundError(module)
    return Path(spec.origin), spec.submodule_search_locations is not None


def _own(name: str) -> bool:
    return name.split(".")[0] in OWN


def _exists(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except (ModuleNotFoundError, ValueError):
        return False


def imports_of(module: str) -> set[str]:
    """The modules of our packages that ``module``'s import statements name (any scope)."""
    path, is_pkg = _source(module)
    package = module if is_pkg else module.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(_parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if _own(a.name))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if not _own(target):
                continue
            out.add(target)
            for a in node.names:  # ``from pkg import module``
                if _exists(f"{target}.{a.name}"):
                    out.add(f"{target}.{a.name}")
    return out


def closure(roots: Iterable[str]) -> list[str]:
    """``roots`` and every module of ours they import, directly or not, with their packages."""
    todo, seen = list(roots), set()
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        seen.add(m)
        parts = m.split(".")
        todo.extend(".".join(parts[:i]) for i in range(1, len(parts)))  # parent packages
        todo.extend(imports_of(m))
    return sorted(seen)


def _package_data(module: str) -> tuple[str, ...]:
    path, _ = _source(module)
    for node in _parse(path.read_text(), str(path)).body:
        if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == "PACKAGE_DATA" for t in node.targets):
            with _AST:
                return tuple(ast.literal_eval(node.value))
    return ()


def carried_files(roots: Iterable[str]) -> list[tuple[str, Path]]:
    """(path inside ``resources/``, file) of every module in the closure and its data files."""
    out: dict[str, Path] = {}
    for m in closure(roots):
        path, is_pkg = _source(m)
        rel = Path(*m.split(".")) / "__init__.py" if is_pkg else Path(*m.split(".")).with_suffix(".py")
        out[rel.as_posix()] = path
        pkg_dir = path.parent
        pkg_rel = rel.parent
        for pattern in _package_data(m):
            for f in sorted(pkg_dir.glob(pattern)):
                out[(pkg_rel / f.relative_to(pkg_dir)).as_posix()] = f
    return sorted(out.items())


# -- the carried copies under module names of their own ----------------------------------------
#
# A Python host that already imported ``structure_fmu`` (our master, any process that imported
# the installed package, an FMU of another version loaded earlier) would hand that module to an
# FMU's ``import structure_fmu`` from ``sys.modules``: the FMU would run code other than the code
# it carries. So every carried module is renamed: the top-level packages of the closure, and the
# FMU tool's own Python package, get a prefix derived from the carried content,
# ``mdof_<8 hex>_structure_fmu``, and their absolute imports of each other are rewritten to it.
# Relative imports stay as they are. Same content, same names: two FMUs with one prefix carry
# the same bytes (checked at instantiation by ``fmu_kit.own_code``).

PREFIX_FORMAT = "mdof_{}_"
_PREFIXED = re.compile(r"mdof_[0-9a-f]{8}_")


def content_prefix(files: Iterable[tuple[str, bytes]]) -> str:
    """``mdof_<8 hex>_``: the first 8 hex digits of the sha256 of (name, bytes) of every file."""
    digest = hashlib.sha256()
    for rel, blob in sorted(files):
        digest.update(rel.encode() + b"\0" + hashlib.sha256(blob).digest())
    return PREFIX_FORMAT.format(digest.hexdigest()[:8])


def is_prefixed(name: str) -> bool:
    return _PREFIXED.match(name) is not None


def rewrite_imports(source: str, packages: Iterable[str], prefix: str, where: str = "") -> str:
    """``source`` with its absolute imports of ``packages`` renamed to ``prefix + package``.

    Relative imports are left as they are. Each rewrite stays on its line (line numbers, and
    so tracebacks, are those of the original). A string constant that names one of our
    packages (``resources.files("structure_fmu")``) is refused: it would still reach the
    installed package; use ``__package__`` or ``__name__``.
    """
    lines = source.splitlines(keepends=True)
    for i, a, b, text in _edits(source, tuple(packages), where):
        lines[i] = lines[i][:a] + text.replace("\0", prefix) + lines[i][b:]
    return "".join(lines)


@functools.lru_cache(maxsize=512)
def _edits(source: str, packages: tuple[str, ...], where: str
           ) -> tuple[tuple[int, int, int, str], ...]:
    """(line index, start col, end col, text with NUL for the prefix), last first."""
    ours = [p for p in packages if p in OWN]
    named = re.compile(rf"^(?:{'|'.join(map(re.escape, ours))})(?:\.\w+)*$")
    lines = source.splitlines(keepends=True)
    edits: list[tuple[int, int, int, str]] = []

    def top(name: str) -> bool:
        return name.split(".")[0] in packages

    for node in ast.walk(_parse(source, where or "<carried module>")):
        if isinstance(node, ast.ImportFrom) and not node.level and top(node.module or ""):
            i = node.lineno - 1
            m = re.compile(r"from\s+").match(lines[i], node.col_offset)
            if m is None or not lines[i].startswith(node.module.split(".")[0], m.end()):
                raise ValueError(f"{where}:{node.lineno}: cannot rewrite this import")
            edits.append((i, m.end(), m.end(), "\0"))
        elif isinstance(node, ast.Import) and any(top(a.name) for a in node.names):
            if node.end_lineno != node.lineno:
                raise ValueError(f"{where}:{node.lineno}: write this import on one line")
            parts = []
            for a in node.names:
                if not top(a.name):
                    parts.append(a.name + (f" as {a.asname}" if a.asname else ""))
                elif a.asname or "." not in a.name:
                    parts.append(f"\0{a.name} as {a.asname or a.name}")
                else:
                    raise ValueError(f"{where}:{node.lineno}: 'import {a.name}' binds the "
                                     f"package name; write 'from {a.name.rpartition('.')[0]} "
                                     f"import {a.name.rpartition('.')[2]}'")
            edits.append((node.lineno - 1, node.col_offset, node.end_col_offset,
                          "import " + ", ".join(parts)))
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and ours \
                and named.match(node.value):
            raise ValueError(f"{where}:{node.lineno}: the string {node.value!r} names one of "
                             f"{', '.join(ours)}, which an FMU carries under another name: "
                             "use __package__ or __name__")
    return tuple(sorted(edits, reverse=True))


def carried_contents(roots: Iterable[str], tool: Path, skip: tuple[str, ...] = ("tests",),
                     model: str = "") -> tuple[str, dict[str, bytes]]:
    """(prefix, {path inside ``resources/``: bytes}) of what an FMU of ``roots`` carries.

    The closure of ``roots`` (:func:`carried_files`) and the Python files of the FMU tool
    package at ``tool`` (pythonfmu or pythonfmu3; caches and folders named in ``skip`` left
    out), every
    top-level package renamed to ``prefix + name`` and their absolute imports of each other
    rewritten (:func:`rewrite_imports`). The prefix hashes the unrenamed files and ``model``
    (what the slave script says: two models of one module, Butterworth and Butterworth6, get
    two prefixes), so the same sources give the same names and bytes.
    """
    original: dict[str, bytes] = {rel: f.read_bytes() for rel, f in carried_files(roots)}
    for f in sorted(tool.rglob("*")):
        rel = f.relative_to(tool)
        if f.is_file() and "__pycache__" not in rel.parts and not set(skip) & set(rel.parts) \
                and f.suffix in (".py", ".txt", ".json", ".toml"):
            original[f"{tool.name}/{rel.as_posix()}"] = f.read_bytes()
    prefix = content_prefix([*original.items(), ("", model.encode())])
    packages = sorted({rel.split("/")[0] for rel in original})
    out: dict[str, bytes] = {}
    for rel, blob in original.items():
        if rel.endswith(".py"):
            blob = rewrite_imports(blob.decode(), packages, prefix, rel).encode()
        out[prefix + rel] = blob
    return prefix, out
