"""A model's FMU resolved by name is this source tree's build in the FMU folder in use."""

from __future__ import annotations

from orchestrator.cosim.resolve import resolve_fmu
from orchestrator.host.archive import md_attribute


def test_a_build_checked_in_one_fmu_folder_is_not_trusted_in_another(tmp_path, monkeypatch):
    """(was: the check was remembered by model name, so after MDOF_FMU_DIR changed in a
    process, e.g. a test module's private folder and then fmus/ of a fresh clone, the model
    resolved to a file that was never built: "fmus/Delay.fmu: not a valid FMU (zip) archive:
    No such file")"""
    monkeypatch.setenv("MDOF_FMU_DIR", str(tmp_path / "a"))
    a = resolve_fmu("Delay")
    assert a == tmp_path / "a" / "Delay.fmu" and a.is_file()
    monkeypatch.setenv("MDOF_FMU_DIR", str(tmp_path / "b"))
    b = resolve_fmu("Delay")
    assert b == tmp_path / "b" / "Delay.fmu" and b.is_file()
    assert md_attribute(b, "guid") == md_attribute(a, "guid")  # the same source's build
    b.unlink()  # removed after its check: built again
    assert resolve_fmu("Delay").is_file()
