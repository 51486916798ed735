"""What an FMU carries: the transitive import closure of its core within our packages.

An FMU of ``FrameCore`` carries ``structure_fmu/frame.py``, what it imports (``structure``,
``fmu_kit.ports``, ...), the adapter and every package ``__init__`` on the way, and the data
files that a carried module declares in a module-level ``PACKAGE_DATA`` tuple, and nothing
else: its GUID changes when its own code changes, not when another model's does. Imports are
read from the source (``ast``), every import statement counted, so nothing is imported here.
"""

from __future__ import annotations

import ast
import importlib.util
from collections.abc import Iterable
from pathlib import Path

#: the packages whose modules an FMU carries (third-party packages must be installed)
OWN = ("fmu_kit", "structure_fmu", "controller_fmu")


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
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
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
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == "PACKAGE_DATA" for t in node.targets):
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
