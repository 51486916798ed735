"""The report job's machinery on shortened runs: files, figure captions, report.json shape."""

from __future__ import annotations

import json
import re

import pytest

from orchestrator.study.report import DEMOS, EL_CENTRO, build_report
from structure_fmu.report_numbers import TABLE_5_II


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    data = build_report(out, workers=2, progress=False, stop=3.0)
    return out, data


def test_report_json_has_exactly_the_documented_shape(report):
    out, data = report
    j = json.loads((out / "report.json").read_text())
    assert j == json.loads(json.dumps(data))
    assert set(j) == {"fmus", "pythonfmu_native_max_rel_diff", "phases_s", "modal", "lqr",
                      "runs", "model_against_measurement"}
    assert j["fmus"] == "pythonfmu" and j["pythonfmu_native_max_rel_diff"] is None
    m = j["model_against_measurement"]
    assert set(m) == {"uncontrolled", "reductions", "summary"}
    assert set(m["reductions"]) == {"open", "open-closed", "closed"}
    assert set(m["uncontrolled"]["a[1]"]) == {"report", "nominal", "nominal_diff_pct", "calibrated",
                                              "calibrated_diff_pct", "csi", "csi_diff_pct"}
    assert set(m["summary"]["closed"]) == {"nominal", "calibrated", "csi", "report_efficiency"}
    assert set(j["modal"]) == {"frequency_hz", "damping_pct"}
    assert all(len(v) == 3 for v in j["modal"].values())
    assert set(j["lqr"]) == {"3", "1"}
    for d in j["lqr"].values():
        assert set(d) == {"gain", "frequency_hz", "damping_pct"} and len(d["gain"]) == 6
    names = {n for n, _ in EL_CENTRO} | {d[0] for d in DEMOS}
    assert set(j["runs"]) == names
    for r in j["runs"].values():
        assert set(r) == {"peak_displacement_m", "peak_drift_m", "peak_abs_acceleration_mps2",
                          "peak_force_n", "diverged"}
        assert all(len(r[k]) == 3 for k in ("peak_displacement_m", "peak_drift_m",
                                             "peak_abs_acceleration_mps2"))
        assert isinstance(r["diverged"], bool) and isinstance(r["peak_force_n"], float)
    assert j["runs"]["uncontrolled"]["peak_force_n"] == 0.0
    assert j["modal"]["frequency_hz"][0] == pytest.approx(2.237, abs=1e-3)
    assert j["lqr"]["3"]["gain"][0] == pytest.approx(TABLE_5_II[3]["gain"][0], rel=0.01)


def test_report_md_and_html_carry_every_figure(report):
    out, _ = report
    md = (out / "report.md").read_text()
    for fig in ["5-5", "5-8", "5-11", "5-12", "5-15", "5-18", "5-19", "5-22"]:
        assert f"Fig. {fig}" in md or f"Figs. {fig}" in md, fig
    for table in ("Table 5-I", "Table 5-II", "Table 5-III", "## Model against measurement",
                  "**Control-structure interaction.**", "Actuator FRFs from the command"):
        assert table in md
    images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    assert len(images) >= 11 and all((out / i).is_file() for i in images)
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == len(images)
    assert "<table>" in html and "Table 5-III" in html


@pytest.fixture(scope="module")
def native_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report_native")
    return out, build_report(out, workers=2, progress=False, stop=3.0, fmus="native")


def _numbers(x, path=""):
    if isinstance(x, dict):
        for k, v in x.items():
            yield from _numbers(v, f"{path}.{k}")
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield from _numbers(v, f"{path}[{i}]")
    else:
        yield path, x


def test_native_report_equals_the_pythonfmu_report(report, native_report):
    """Number by number within 1e-12 relative (a difference of percentages: of 100 points);
    the native report names its build and its
    self-check (pythonfmu against native on ioc-closed-35ms, 5 s) is within 1e-12 of a peak."""
    py = json.loads((report[0] / "report.json").read_text())
    nat = json.loads((native_report[0] / "report.json").read_text())
    assert nat["fmus"] == "native"
    assert 0 <= nat["pythonfmu_native_max_rel_diff"] <= 1e-12
    assert "tables and figures" in nat["phases_s"] and len(nat["phases_s"]) == 7
    skip = {"fmus", "pythonfmu_native_max_rel_diff", "phases_s"}
    a = dict(_numbers({k: v for k, v in py.items() if k not in skip}))
    b = dict(_numbers({k: v for k, v in nat.items() if k not in skip}))
    assert a.keys() == b.keys()
    for k, x in a.items():
        y = b[k]
        if isinstance(x, float) and isinstance(y, float):
            # a "_diff" is a difference of two percentages (model - report, in points or %):
            # it cancels digits, so it is held to 1e-12 of the 100-point scale, not of itself
            scale = max(abs(x), abs(y), 100.0 if "_diff" in k else 0.0)
            assert abs(x - y) <= 1e-12 * scale, (k, x, y)
        else:
            assert x == y, k
    md = (native_report[0] / "report.md").read_text()
    assert "on the native FMUs" in md


def test_stability_rows_from_the_pool_equal_the_loop_computed_here(report):
    """The stability section's loops ran as tasks of the report's worker pool; the same loop
    computed in this process gives the row the report printed, and a panel of the map that
    is also a shipped scenario is that scenario's margin scan, not a second one."""
    from orchestrator.study import stability_section as ss

    md = (report[0] / "report.md").read_text()
    r = ss.analyze_loop("lqr-3modes-35ms", ())
    (label, scan), = r["margins"].items()
    assert r["map"] is scan
    m = scan.margin()
    row = next(line for line in md.splitlines() if line.startswith("| `lqr-3modes-35ms` |"))
    assert (f"| `{label}` | 35 | {1e3 * m['stable_from_s']:.0f} - "
            f"{1e3 * m['stable_to_s']:.0f} |") in row
    assert md.count("| `lqr-") + md.count("| `ioc-") >= len(ss._margin_names())


def test_stability_section_without_openseespy_says_so_in_its_row(tmp_path, monkeypatch):
    """(was: the report failed on a machine installed with `pip install -e .`, the README's
    main command: the section analyzed the *-nonlinear-100 loops, whose NonlinearFrame needs
    openseespy) openseespy hidden from this Python: its loops get a row saying what to
    install, the others are analyzed."""
    import importlib.util

    from orchestrator.study import stability_section as ss

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "openseespy" else real(name, *a))
    monkeypatch.setattr(ss, "MAP", {"LQR": ("lqr-3modes-35ms", ())})
    monkeypatch.setattr(ss, "_margin_names",
                        lambda: ["lqr-3modes-35ms", "lqr-3modes-35ms-nonlinear-100"])
    assert ss.analyze_loop("lqr-3modes-35ms-nonlinear-100", ()) == {"missing": ["openseespy"]}
    md = ss.stability_section(tmp_path)
    rows = [r for r in md.splitlines() if r.startswith("| `lqr-3modes-35ms")]
    assert len(rows) == 2 and rows[0].startswith("| `lqr-3modes-35ms` | stable |")
    assert rows[1].startswith("| `lqr-3modes-35ms-nonlinear-100` | not analyzed: its models "
                              "need openseespy, not installed in this Python (pip install "
                              "'mdof-active-control[opensees]') |")
    assert (tmp_path / "stability_map.png").is_file()
