"""The layout's dependency rules, read from every import statement of the project (ast).

Every import counts: at module level, inside functions, under ``TYPE_CHECKING``, and
``from . import x`` (to module ``x``, or to the package when ``x`` is a name defined there).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {"fmu_kit": ROOT / "src" / "fmu_kit", "structure_fmu": ROOT / "src" / "structure_fmu",
            "controller_fmu": ROOT / "src" / "controller_fmu",
            "orchestrator": ROOT / "orchestrator"}

#: orchestrator's layers, top first: a module may import its own layer's modules and those of
#: any layer below it; the base (errors, paths, version) is below every layer. The package
#: itself (``orchestrator.run``, the library's entry) sits with ``study``, its ``__main__``
#: with ``cli``.
LAYERS = [["cli"], ["study"], ["analysis", "sweep", "interop"], ["cosim"], ["export"], ["host"]]


def _modules() -> dict[str, Path]:
    out = {}
    for pkg, root in PACKAGES.items():
        for f in root.rglob("*.py"):
            rel = f.relative_to(root).with_suffix("")
            parts = [pkg, *rel.parts]
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = f
    return out


MODULES = _modules()


def _is_package(m: str) -> bool:
    return MODULES[m].name == "__init__.py"


def imports(m: str) -> set[str]:
    """The project modules that module ``m`` imports, by any import statement."""
    package = m if _is_package(m) else m.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(MODULES[m].read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            subs = [f"{target}.{a.name}" for a in node.names if f"{target}.{a.name}" in MODULES]
            names = subs if len(subs) == len(node.names) else [target, *subs]
        else:
            continue
        out.update(n for n in names if n in MODULES and n != m)
    return out


GRAPH = {m: imports(m) for m in MODULES}


def _cycle() -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for d in sorted(GRAPH[m]):
            if state.get(d) == 1:
                return stack[stack.index(d):] + [d]
            if d not in state and (found := visit(d)):
                return found
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(GRAPH):
        if m not in state and (found := visit(m)):
            return found
    return None


def test_the_import_graph_sees_imports_inside_functions():
    # run.py imports the master inside its runner function: the graph must have that edge
    assert "orchestrator.cosim.master" in GRAPH["orchestrator.cli.run"]
    assert "orchestrator.cosim.scenario" in GRAPH["orchestrator.cosim.results"]  # TYPE_CHECKING


def test_no_import_cycle():
    assert _cycle() is None, " -> ".join(_cycle() or [])


def test_the_cycle_finder_finds_one():
    GRAPH["orchestrator.host.base"].add("orchestrator.cosim.master")
    try:
        assert _cycle() is not None
    finally:
        GRAPH["orchestrator.host.base"].discard("orchestrator.cosim.master")


def _layer(m: str) -> int | None:
    parts = m.split(".")
    if m == "orchestrator":
        return 1
    if m == "orchestrator.__main__":  # ``python -m orchestrator``: the command line
        return 0
    if parts[0] != "orchestrator":
        return None
    for i, names in enumerate(LAYERS):
        if parts[1] in names:
            return i
    return None  # the base: errors, paths, version


@pytest.mark.parametrize("m", sorted(MODULES))
def test_imports_follow_the_layers(m):
    mine = _layer(m)
    for d in GRAPH[m]:
        theirs = _layer(d)
        if d.split(".")[0] != "orchestrator":
            assert not m.startswith(("fmu_kit", "structure_fmu", "controller_fmu")) or \
                not d.startswith("orchestrator"), f"{m} (a model package) imports {d}"
            continue
        if m.startswith(("fmu_kit", "structure_fmu", "controller_fmu")):
            pytest.fail(f"{m} (a model package) imports the orchestrator ({d})")
        if theirs is None:
            continue
        assert mine is not None, f"{m} (base) imports {d}"
        assert theirs >= mine, f"{m} imports {d}, a layer above it"
        if theirs == LAYERS.index(["export"]) and 0 < mine < theirs:  # the cli runs builds
            assert m == "orchestrator.cosim.resolve", f"{m} reaches export; only FMU resolution may"


def test_no_library_module_imports_the_cli():
    for m, deps in GRAPH.items():
        if not m.startswith(("orchestrator.cli", "orchestrator.__main__")):
            assert not any(d.startswith("orchestrator.cli") for d in deps), m


def test_model_packages_import_no_model_from_their_init():
    for pkg in ("fmu_kit", "structure_fmu", "controller_fmu"):
        assert GRAPH[pkg] == set(), (pkg, GRAPH[pkg])


def test_a_library_run_leaves_the_cli_unimported(tmp_path):
    code = ("import sys, orchestrator\n"
            "r = orchestrator.run('uncontrolled', ['experiment.stop=0.05'])\n"
            "assert r.ok and len(r.time) == 51\n"
            "print(sorted(m for m in sys.modules if m.startswith('orchestrator.cli')))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


GUIDS = ("import structure_fmu\n"
         "from orchestrator.export.fmi2 import fmu_contents\n"
         "from orchestrator.export.models import core_by_model\n"
         "assert structure_fmu.__file__.startswith({root!r}), structure_fmu.__file__\n"
         "print(*(fmu_contents(core_by_model(m))[0] for m in ('Frame', 'IocClosedLoop')))\n")


def test_an_fmu_carries_only_its_closure_and_its_guid_follows_its_own_code(tmp_path):
    import re
    import shutil

    from orchestrator.export.fmi2 import fmu_contents
    from orchestrator.export.models import core_by_model

    def ours(members) -> tuple[str, list[str]]:
        """(prefix, our carried files with the prefix taken off)."""
        (prefix,) = {m.split("/")[1][:14] for m in members if re.match(
            r"resources/mdof_[0-9a-f]{8}_(fmu_kit|structure_fmu|controller_fmu)/", m)}
        return prefix, sorted(m.replace(prefix, "", 1) for m in members
                              if m.startswith(f"resources/{prefix}") and m.count("/") > 1
                              and "pythonfmu" not in m)

    prefix, frame_files = ours(fmu_contents(core_by_model("Frame"))[1])
    assert "resources/structure_fmu/frame.py" in frame_files
    assert not any("controller_fmu" in m or "ground.py" in m or "data/" in m
                   for m in frame_files), frame_files
    prefix2, ground = ours(fmu_contents(core_by_model("GroundMotion"))[1])
    assert "resources/structure_fmu/data/elcentro_1940_ns.csv" in ground
    assert prefix2 != prefix  # names of their own per carried content

    src = tmp_path / "src"
    for pkg in ("fmu_kit", "structure_fmu", "controller_fmu"):
        shutil.copytree(ROOT / "src" / pkg, src / pkg, ignore=shutil.ignore_patterns("__pycache__"))

    def guids() -> list[str]:
        env = {**__import__("os").environ, "PYTHONPATH": str(src)}
        out = subprocess.run([sys.executable, "-c", GUIDS.format(root=str(src))], env=env,
                             capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        return out.stdout.split()

    frame, ioc = guids()
    with open(src / "controller_fmu" / "ioc.py", "a") as f:
        f.write("\n# an edit of the IOC core\n")
    frame2, ioc2 = guids()
    assert frame2 == frame and ioc2 != ioc
