"""SSP export of a foreign FMU with Integer, Boolean and Enumeration variables (Types2): the
SSD's ``ssc:Enumeration`` connectors name an enumeration of its ``Enumerations``; the archive
runs in fmpy's simulate_ssp and (exported with ``libcosim=True``) in libcosim."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from xml.etree.ElementTree import fromstring

import numpy as np
import pytest
from fmpy.ssp.simulation import simulate_ssp

import orchestrator
from orchestrator.cosim import scenario as sc
from orchestrator.errors import MdofError
from orchestrator.interop.ssp import NS, export_ssp, fmpy_parameter_set

H = 0.125


def _scenario(cfmu, enum: bool = True) -> dict:
    a = {"i_step": 2, "toggle_enabled": True, "k": 3.0, **({"e_par": "High"} if enum else {})}
    return {"name": "types", "experiment": {"stop": 1.0, "step": H},
            "components": {"a": {"fmu": str(cfmu("Types2")), "parameters": a},
                           "b": {"fmu": str(cfmu("Types2"))}},
            "connections": [{"from": "a.counter", "to": "b.i_in"},
                            {"from": "a.toggle", "to": "b.b_in"},
                            {"from": "a.y", "to": "b.u", "delay": 2 * H}]}


def test_enumerations_are_named_and_defined(cfmu, tmp_path):
    ex = export_ssp(sc.load(_scenario(cfmu)), tmp_path / "t.ssp")
    with zipfile.ZipFile(ex.path) as z:
        root = fromstring(z.read("SystemStructure.ssd"))
        ssv = z.read("resources/a.ssv").decode()
    q = f"{{{NS['ssc']}}}"
    connectors = [e for e in root.iter(q + "Enumeration") if e.find(q + "Item") is None]
    assert connectors and {e.get("name") for e in connectors} == {"Mode"}
    (mode,) = root.find(f"{{{NS['ssd']}}}Enumerations")
    assert mode.get("name") == "Mode"
    assert [(i.get("name"), i.get("value")) for i in mode] == [("Low", "1"), ("Mid", "2"),
                                                              ("High", "3")]
    assert '<ssv:Enumeration value="High" />' in ssv  # by item name


def test_fmpy_simulate_ssp_runs_integer_boolean_enumeration(cfmu, tmp_path):
    ex = export_ssp(sc.load(_scenario(cfmu)), tmp_path / "t.ssp")
    res = simulate_ssp(str(ex.path), stop_time=1.0, step_size=H,
                       parameter_set=fmpy_parameter_set(ex.path))
    ref = orchestrator.run(_scenario(cfmu)).frame()
    # fmpy's row k holds the outputs after the step from t_k (docs/ssp.md)
    assert list(res["a.counter"]) == list(ref["a.counter"][1:])
    assert list(res["a.mode"]) == list(ref["a.mode"][1:])  # e_par = High applied
    assert list(res["a.toggle"]) == list(ref["a.toggle"][1:])
    assert list(res["b.i_copy"]) == list(ref["a.counter"][:-1])  # Jacobi: one step behind
    assert list(res["b.b_copy"]) == list(ref["a.toggle"][:-1])
    assert np.array_equal(res["a.y"], ref["a.y"][1:])  # k = 3 applied


LIBCOSIM = """
import sys
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver
log_output_level(CosimLogLevel.ERROR)
ex = CosimExecution.from_ssp_file(sys.argv[1])
obs = CosimObserver.create_last_value()
ex.add_observer(obs)
ia, ib = (ex.slave_index_from_instance_name(n) for n in "ab")
va = {v.name.decode(): v.reference for v in ex.slave_variables(ia)}
vb = {v.name.decode(): v.reference for v in ex.slave_variables(ib)}
i, b, r = obs.last_integer_values, obs.last_boolean_values, obs.last_real_values
for _ in range(8):
    ex.step()
    print(i(ia, [va["counter"]])[0], i(ib, [vb["i_copy"]])[0], int(b(ia, [va["toggle"]])[0]),
          int(b(ib, [vb["b_copy"]])[0]), r(ia, [va["y"]])[0], r(ib, [vb["u_copy"]])[0])
"""


def test_libcosim_runs_integer_boolean_and_skips_enumerations(cfmu, tmp_path):
    pytest.importorskip("libcosimpy")
    with pytest.raises(MdofError, match="libcosim ignores FMI 2 Enumeration"):
        export_ssp(sc.load(_scenario(cfmu)), tmp_path / "e.ssp", libcosim=True)
    ex = export_ssp(sc.load(_scenario(cfmu, enum=False)), tmp_path / "t.ssp", libcosim=True)
    with zipfile.ZipFile(ex.path) as z:
        assert b"Enumeration" not in z.read("SystemStructure.ssd")
    # a subprocess: libcosim aborts the process on what it cannot parse
    out = subprocess.run([sys.executable, "-c", LIBCOSIM, str(ex.path)], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    rows = [ln.split() for ln in out.stdout.splitlines()]
    ref = orchestrator.run(_scenario(cfmu, enum=False)).frame()
    assert [int(r[0]) for r in rows] == list(ref["a.counter"][1:])
    assert [int(r[1]) for r in rows] == list(ref["a.counter"][:-1])
    assert [bool(int(r[2])) for r in rows] == list(ref["a.toggle"][1:])
    assert [bool(int(r[3])) for r in rows] == list(ref["a.toggle"][:-1])
    assert [float(r[4]) for r in rows] == list(ref["a.y"][1:])
    # the Delay component: two steps of prehistory (0), then y one step behind (Jacobi)
    assert [float(r[5]) for r in rows] == [0.0, 0.0, *ref["a.y"][:-3]]
