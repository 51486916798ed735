"""Units of connections (refused unless one base unit joins them, then converted and noted)
and FMUs that can be instantiated only once per process (the C test FMUs Types2, Once2)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import orchestrator
from orchestrator.errors import MdofError

H = 0.125


def _two(fmu, conns: list, record: list, a: dict | None = None) -> dict:
    return {"name": "units", "experiment": {"stop": 0.5, "step": H},
            "components": {"a": {"fmu": str(fmu), "parameters": a or {}}, "b": {"fmu": str(fmu)}},
            "connections": conns, "record": record}


def test_mm_into_cm_is_converted_and_noted(cfmu, caplog):
    s = _two(cfmu("Types2"), [{"from": "a.x_mm", "to": "b.x_cm"}], ["a.x_mm", "b.x_mm"],
             {"x_cm": 3.0})
    with caplog.at_level("WARNING", logger="mdof"):
        r = orchestrator.run(s)
    assert list(r["a.x_mm"]) == [30.0] * 5  # 10 * x_cm
    assert list(r["b.x_mm"]) == [30.0] * 5  # b.x_cm = 30 mm = 3 cm
    note = "connection a.x_mm -> b.x_cm: converts mm to cm"
    assert any(note in n for n in r.notes) and any(note in m for m in caplog.messages)
    assert any(note in n for n in r.summary()["notes"])
    assert any(note in n for n in r.run_info()["notes"])


def test_a_delayed_converting_connection_keeps_its_prehistory(cfmu):
    s = _two(cfmu("Types2"), [{"from": "a.x_mm", "to": "b.x_cm", "delay": 2 * H}],
             ["b.x_mm"], {"x_cm": 3.0})
    s["components"]["b"]["parameters"] = {"x_cm": 1.0}  # the prehistory, in cm
    r = orchestrator.run(s)
    assert np.allclose(r["b.x_mm"], [10.0, 10.0, 30.0, 30.0, 30.0])


def test_different_base_units_are_refused(cfmu):
    s = _two(cfmu("Types2"), [{"from": "a.time_s", "to": "b.x_cm"}], ["b.x_mm"])
    with pytest.raises(MdofError, match=r"a\.time_s -> b\.x_cm: units 's' to 'cm' have "
                                        r"different base units \(s and m\)"):
        orchestrator.run(s)


def test_a_unit_conversion_in_run_json_from_the_cli(cfmu, tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(f'[experiment]\nstop = 0.25\nstep = 0.125\n[components.a]\nfmu = "{cfmu("Types2")}"\n'
                 f'[components.b]\nfmu = "{cfmu("Types2")}"\n'
                 '[[connections]]\nfrom = "a.x_mm"\nto = "b.x_cm"\n')
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(p), "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "converts mm to cm" in r.stderr
    assert "converts mm to cm" in json.loads((out / "run.json").read_text())["notes"][0]


def test_once_per_process_is_refused_before_instantiating(cfmu, tmp_path):
    log = tmp_path / "b.log"
    s = {"name": "once", "experiment": {"stop": 0.25, "step": H},
         "components": {"a": {"fmu": str(cfmu("Once2"))},
                        "b": {"fmu": str(cfmu("Once2")), "parameters": {"logfile": str(log)}}},
         "record": ["a.y"]}
    with pytest.raises(MdofError, match=r"b \(Once2\.fmu\): the FMU can be instantiated only "
                                        r"once per process .* a holds its instance"):
        orchestrator.run(s)
    assert not log.exists()  # b was never instantiated
    del s["components"]["b"]
    assert orchestrator.run(s).ok  # a's instance was freed: a new run may instantiate it
    assert orchestrator.run(s).ok


def test_setting_a_structural_parameter_is_refused_clearly(cfmu):
    s = {"name": "n", "experiment": {"stop": 0.25, "step": H},
         "components": {"a": {"fmu": str(cfmu("Types3")), "parameters": {"n": 4}}},
         "record": ["a.y"]}
    with pytest.raises(MdofError, match=r"a\.n is a structural parameter: setting it .* not "
                                        r"supported; the master sizes the arrays it dimensions "
                                        r"from its start value 2"):
        orchestrator.run(s)


def test_a_delay_on_a_non_float_connection_is_refused_clearly(cfmu):
    s = _two(cfmu("Types2"), [{"from": "a.counter", "to": "b.i_in", "delay": H}], ["b.i_copy"])
    with pytest.raises(MdofError, match=r"a\.counter -> b\.i_in: a delay on a Integer "
                                        r"connection is not supported"):
        orchestrator.run(s)
