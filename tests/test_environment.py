"""The environment variables: one registry (orchestrator/environment.py), read nowhere else,
checked once at ``mdof``'s start and shown in the README as its table. What a bad value of
each does to the commands: ``tests/test_hostile.py`` (generated from the registry)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from orchestrator import environment
from orchestrator.errors import MdofError

ROOT = Path(__file__).resolve().parents[1]
READ = re.compile(r"""(?:environ(?:\.get)?\s*[\[(]|getenv\s*\()\s*["']([A-Z_][A-Z0-9_]*)""")
OWN = re.compile(r"^(MDOF_\w+|CC|XDG_\w+)$")


def _sources() -> list[Path]:
    return [f for d in ("orchestrator", "src") for f in (ROOT / d).rglob("*.py")]


def test_no_module_but_the_registry_reads_the_project_variables():
    reads = [(str(f.relative_to(ROOT)), name) for f in _sources()
             for name in READ.findall(f.read_text()) if OWN.match(name)]
    assert reads == [], "read them with orchestrator.environment.get"


def test_the_grep_finds_a_read():
    assert READ.findall('x = os.environ.get("MDOF_ENGINE")\ny = os.getenv("CC")') == [
        "MDOF_ENGINE", "CC"]


def test_every_variable_the_sources_name_is_registered():
    named = {m for f in _sources() if f.name != "environment.py"
             for m in re.findall(r"""["'](MDOF_[A-Z0-9_]+)["']""", f.read_text())}
    assert named <= set(environment.REGISTRY), named - set(environment.REGISTRY)


def test_the_readme_table_is_the_registry():
    readme = (ROOT / "README.md").read_text()
    assert environment.table() in readme, "README: paste orchestrator.environment.table()"


@pytest.mark.parametrize("name, bad", [(v.name, b) for v in environment.REGISTRY.values()
                                       for b in v.bad])
def test_a_bad_value_is_one_line_naming_the_variable(tmp_path, monkeypatch, name, bad):
    (tmp_path / "file.txt").write_text("a file")
    monkeypatch.setenv(name, bad.format(files=tmp_path))
    with pytest.raises(MdofError) as exc:
        environment.check()
    msg = str(exc.value)
    assert msg.startswith(f"environment variable {name}=") and "\n" not in msg


def test_good_values_pass(tmp_path, monkeypatch):
    for name in environment.REGISTRY:
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("MDOF_ENGINE", "python")
    monkeypatch.setenv("MDOF_CACHE_DIR", str(tmp_path / "not" / "yet"))
    monkeypatch.setenv("MDOF_COMPILE_LOG", str(tmp_path / "log.txt"))
    monkeypatch.setenv("MDOF_TEST_HOOK", "step")
    monkeypatch.setenv("CC", "sh")  # any program on PATH
    environment.check()
    assert environment.get("MDOF_ENGINE") == "python" and environment.get("MDOF_FMU_DIR") is None


def test_the_library_checks_them_before_loading_an_fmu(monkeypatch, fmu_dir):
    import orchestrator

    monkeypatch.setenv("MDOF_ENGINE", "bogus")
    with pytest.raises(MdofError, match=r"^environment variable MDOF_ENGINE='bogus': must be"):
        orchestrator.run("uncontrolled", ["experiment.stop=0.01"])
