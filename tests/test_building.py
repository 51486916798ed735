"""Building files (docs/buildings.md) against references built here: the SDOF oscillator's
frequency and exact free decay, the uniform shear building's closed-form modes, Rayleigh
damping's target ratios, Table 5-I bit for bit, and every refusal in one line."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from orchestrator.cli.main import main
from orchestrator.cosim.buildings import load_building
from orchestrator.errors import MdofError
from structure_fmu import structure
from structure_fmu.building import DEFAULT_ZETA, N_MAX, building_from_dict
from structure_fmu.structure import Structure


def shear(n: int, m: float = 1000.0, k: float = 2.0e6, **more) -> dict:
    return {"n": n, "mass": {"diagonal": [m] * n}, "stiffness": {"stories": [k] * n}, **more}


def test_one_story_frequency_is_sqrt_k_over_m():
    m, k = 350.0, 4.2e5
    b = building_from_dict(shear(1, m, k, damping={"modal": 0.05}))
    assert b.M.shape == b.K.shape == b.C.shape == (1, 1)
    modal = b.structure.modal
    w = math.sqrt(k / m)
    assert modal.undamped_hz[0] == pytest.approx(w / (2 * math.pi), rel=1e-14)
    assert modal.frequency_hz[0] == pytest.approx(w / (2 * math.pi), rel=1e-12)
    assert modal.damping[0] == pytest.approx(0.05, rel=1e-12)
    assert b.C[0, 0] == pytest.approx(2 * 0.05 * math.sqrt(k * m), rel=1e-13)


def test_one_story_free_decay_is_the_exact_damped_oscillator():
    m, k, c, x0, v0, h = 350.0, 4.2e5, 600.0, 0.01, -0.2, 0.001
    b = building_from_dict(shear(1, m, k, damping={"matrix": [[c]]},
                                 initial={"x0": [x0], "v0": [v0]}))
    ad, _ = b.structure.discrete(h)
    z = np.array([b.x0[0], b.v0[0]])
    w = math.sqrt(k / m)
    zeta = c / (2 * math.sqrt(k * m))
    wd = w * math.sqrt(1 - zeta ** 2)
    worst = 0.0
    for step in range(1, 3001):
        z = ad @ z
        t = step * h
        exact = math.exp(-zeta * w * t) * (x0 * math.cos(wd * t)
                                           + (v0 + zeta * w * x0) / wd * math.sin(wd * t))
        worst = max(worst, abs(z[0] - exact))
    assert worst < 1e-12 * abs(x0), worst  # measured 6e-17 m


def test_uniform_shear_building_of_ten_stories_has_the_closed_form_modes():
    n, m, k = 10, 1000.0, 2.0e6
    b = building_from_dict(shear(n, m, k))
    modal = b.structure.modal
    j = np.arange(1, n + 1)
    omega = 2 * math.sqrt(k / m) * np.sin((2 * j - 1) * np.pi / (2 * (2 * n + 1)))
    np.testing.assert_allclose(2 * np.pi * modal.undamped_hz, omega, rtol=1e-10, atol=0)
    i = np.arange(1, n + 1)[:, None]
    ref = np.sin(i * (2 * j - 1) * np.pi / (2 * n + 1))
    got = modal.shapes / modal.shapes[-1:] * ref[-1:]  # scaled to the reference's roof value
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-10)
    # the default damping: classical, DEFAULT_ZETA in every mode
    assert b.damping == "default"
    np.testing.assert_allclose(modal.damping, DEFAULT_ZETA, rtol=1e-10)


def test_rayleigh_damping_gives_the_target_ratios_at_the_two_modes():
    d = shear(10, damping={"rayleigh": {"modes": [1, 4], "ratios": [0.02, 0.05]}})
    b = building_from_dict(d)
    zeta = b.structure.modal.damping  # from the state matrix's eigenvalues
    assert zeta[0] == pytest.approx(0.02, rel=1e-10)
    assert zeta[3] == pytest.approx(0.05, rel=1e-10)
    # C = alpha M + beta K: the same ratios from the coefficients themselves
    w = 2 * np.pi * b.structure.modal.undamped_hz
    beta = 2 * (0.05 * w[3] - 0.02 * w[0]) / (w[3] ** 2 - w[0] ** 2)
    alpha = 2 * 0.02 * w[0] - beta * w[0] ** 2
    np.testing.assert_allclose(b.C, alpha * b.M + beta * b.K, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(zeta, alpha / (2 * w) + beta * w / 2, rtol=1e-9)
    # the coefficients given directly
    b2 = building_from_dict(shear(10, damping={"rayleigh": {"alpha": alpha, "beta": beta}}))
    np.testing.assert_allclose(b2.C, b.C, rtol=1e-12, atol=1e-9)


def test_modal_ratios_and_report_units():
    d = shear(3, 5.6, 1000.0, units="lb-in-s", damping={"modal": [0.01, 0.02, 0.03]},
              initial={"x0": [1.0, 2.0, 3.0], "v0": [0.5, 0, 0]})
    b = building_from_dict(d)
    np.testing.assert_allclose(b.structure.modal.damping, [0.01, 0.02, 0.03], rtol=1e-10)
    assert np.array_equal(b.x0, np.array([1.0, 2.0, 3.0]) * 0.0254)
    assert b.v0[0] == 0.5 * 0.0254
    ref = np.array([[2000.0, -1000.0, 0.0], [-1000.0, 2000.0, -1000.0], [0.0, -1000.0, 1000.0]])
    assert np.array_equal(b.K, ref * 4.4482216152605 / 0.0254)


def test_the_shipped_table_5_i_is_todays_bits():
    b = load_building("table-5-i")
    assert np.array_equal(b.M, structure.M_SI)
    assert np.array_equal(b.K, structure.K_SI)
    assert np.array_equal(b.C, structure.C_SI)
    mine, today = b.structure, Structure()
    for got, ref in zip(mine.state_space, today.state_space, strict=True):
        assert np.array_equal(got, ref)
    for got, ref in zip(mine.discrete(0.001), today.discrete(0.001), strict=True):
        assert np.array_equal(got, ref)
    assert b.sensors == {"drift": (1, 2, 3), "drift_velocity": (1, 2, 3),
                         "acceleration": (1, 2, 3), "stroke": (1,)}
    assert [(a.kind, a.story) for a in b.actuators] == [("tendon", 1)]
    assert not b.x0.any() and not b.v0.any()


BAD = [
    ({"n": 0}, "n = 0: a building has 1 to 200 floors"),
    ({"n": N_MAX + 1}, f"n = {N_MAX + 1}: a building has 1 to {N_MAX} floors"),
    ({"n": 2.5}, "n (the number of floors): expected an integer"),
    ({"nn": 3}, "unknown key 'nn'; did you mean 'n'?"),
    ({"units": "imperial"}, "units = 'imperial': expected one of"),
    ({"mass": {"diagonal": [1.0, -2.0, 1.0]}}, "mass.diagonal[2] = -2: a floor's mass must be > 0"),
    ({"mass": {"diagonal": [1.0, 0.0, 1.0]}}, "mass.diagonal[2] = 0: a floor's mass must be > 0"),
    ({"mass": {"diagonal": [1.0, 1.0]}}, "mass.diagonal: expected a list of 3 numbers (n = 3), got 2"),
    ({"mass": {"diagonal": [1.0, 1.0, 1.0], "matrix": [[1.0]]}},
     "[mass]: give one of diagonal, matrix, not diagonal and matrix"),
    ({"mass": {"diagonl": [1.0]}}, "[mass] unknown key 'diagonl'; did you mean 'diagonal'?"),
    ({"mass": {"matrix": [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]}},
     "M (mass) must be positive definite"),
    ({"mass": {"diagonal": [1.0, float("nan"), 1.0]}}, "mass.diagonal: every number must be finite"),
    ({"mass": {"diagonal": [1.0, "2", 1.0]}}, "mass.diagonal: expected numbers"),
    ({"mass": {"diagonal": [1.0, True, 1.0]}}, "mass.diagonal: expected numbers"),
    ({"stiffness": {"stories": [1.0, 0.0, 1.0]}},
     "stiffness.stories[2] = 0: a story's stiffness must be > 0"),
    ({"stiffness": {"matrix": [[2.0, -1.0, 0.0], [-1.1, 2.0, -1.0], [0.0, -1.0, 1.0]]}},
     "K (stiffness) must be symmetric"),
    ({"stiffness": {"matrix": [[1.0, -2.0, 0.0], [-2.0, 2.0, -1.0], [0.0, -1.0, 1.0]]}},
     "K (stiffness) must be positive definite"),
    ({"stiffness": {"matrix": [[1.0, -1.0, 0.0], [-1.0, 2.0, -1.0], [0.0, -1.0, 1.0]]}},
     "K (stiffness) must be positive definite: its lowest mode has omega^2"),  # singular
    ({"stiffness": {"matrix": [[1.0, 0.0], [0.0, 1.0]]}},
     "stiffness.matrix: expected 3 x 3 numbers (n = 3), got 2 x 2"),
    ({"stiffness": {"matrix": [[1.0, 0.0], [0.0, 1.0, 2.0]]}}, "stiffness.matrix: expected 3 x 3"),
    ({"stiffness": {"stories": [1.0, float("inf"), 1.0]}}, "every number must be finite"),
    ({"damping": {"matrix": [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]}},
     "C (damping) must be positive semi-definite"),
    ({"damping": {"rayleigh": {"alpha": -5.0, "beta": 0.0}}},
     "C (damping) must be positive semi-definite"),
    ({"damping": {"rayleigh": {"modes": [1, 2], "ratios": [0.2, 0.001]}}},
     "C (damping) must be positive semi-definite"),
    ({"damping": {"rayleigh": {"modes": [1, 1], "ratios": [0.02, 0.02]}}},
     "damping.rayleigh.modes: mode 1 is listed twice"),
    ({"damping": {"rayleigh": {"modes": [1, 4], "ratios": [0.02, 0.02]}}},
     "damping.rayleigh.modes: mode 4 does not exist (1..3)"),
    ({"damping": {"rayleigh": {"alpha": 1.0}}}, "damping.rayleigh: give alpha and beta, or modes"),
    ({"damping": {"rayleigh": {"alfa": 1.0, "beta": 0.0}}},
     "damping.rayleigh: unknown key 'alfa'; did you mean 'alpha'?"),
    ({"damping": {"modal": [0.02, 1.5, 0.02]}}, "damping.modal: modal_damping[2] = 1.5"),
    ({"damping": {"modal": -0.01}}, "damping.modal: modal_damping[1] = -0.01"),
    ({"damping": {"modal": 0.02, "matrix": [[1.0]]}}, "[damping]: give one of"),
    ({"damping": 0.02}, "damping: expected a table [damping]"),
    ({"initial": {"x0": [0.0, 0.0]}}, "initial.x0: expected a list of 3 numbers (n = 3), got 2"),
    ({"initial": {"x": [0.0, 0.0, 0.0]}}, "[initial] unknown key 'x'; did you mean 'x0'?"),
    ({"sensors": {"drift": [1, 4]}}, "sensors.drift: floor 4 does not exist (1..3)"),
    ({"sensors": {"acceleration": [2, 2]}}, "sensors.acceleration: floor 2 is listed twice"),
    ({"sensors": {"stroke": [2]}}, "sensors.stroke: actuator 2 does not exist (1..1)"),
    ({"sensors": {"drfit": [1]}}, "[sensors] unknown key 'drfit'; did you mean 'drift'?"),
    ({"actuator": [{"kind": "jet", "story": 1}]}, "actuator 1: kind = 'jet': expected one of"),
    ({"actuator": [{"kind": "tendon", "floor": 1}]}, "actuator 1: a tendon acts on a story"),
    ({"actuator": [{"kind": "amd"}]}, "actuator 1: a amd needs floor = i (1..3)"),
    ({"actuator": [{"kind": "force", "floor": 7}]}, "actuator 1: floor: floor 7 does not exist"),
    ({"actuator": [{"kind": "force", "floor": 1, "gain": 2}]},
     "actuator 1: unknown key 'gain'"),
]


@pytest.mark.parametrize("change, message", BAD, ids=[m[:40] for _, m in BAD])
def test_each_refusal_is_one_line(change, message):
    d = shear(3, actuator=[{"kind": "tendon", "story": 1}])
    d.update(change)  # a whole table replaced
    with pytest.raises(ValueError) as exc:
        building_from_dict(copy.deepcopy(d))
    text = str(exc.value)
    assert "\n" not in text and message in text, text


def test_a_missing_mass_or_stiffness_is_refused():
    with pytest.raises(ValueError, match=r"^\[mass\]: give diagonal"):
        building_from_dict({"n": 2, "stiffness": {"stories": [1.0, 1.0]}})
    with pytest.raises(ValueError, match=r"^\[stiffness\]: give stories"):
        building_from_dict({"n": 2, "mass": {"diagonal": [1.0, 1.0]}})


def test_a_bad_file_is_one_mdof_error_naming_it_and_the_cli_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('n = 2\n[mass]\ndiagonal = [1.0, -1.0]\n[stiffness]\nstories = [1.0, 1.0]\n')
    with pytest.raises(MdofError, match=r"bad\.toml: mass\.diagonal\[2\] = -1"):
        load_building(bad)
    assert main(["building", "check", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("mdof: error: ") and "mass.diagonal[2]" in err
    with pytest.raises(MdofError, match="unknown building 'nosuch'; shipped: table-5-i"):
        load_building("nosuch")


def test_building_check_prints_n_frequencies_and_ratios(capsys):
    assert main(["building", "check", "table-5-i"]) == 0
    out = capsys.readouterr().out
    assert "n = 3 floors, damping: matrix" in out
    modal = Structure().modal
    rows = [line.split() for line in out.splitlines() if line.split()[:1] in (["1"], ["2"], ["3"])]
    np.testing.assert_allclose([float(r[1]) for r in rows], modal.frequency_hz, rtol=1e-5)
    np.testing.assert_allclose([float(r[2]) / 100 for r in rows], modal.damping, rtol=1e-3)


def test_the_documented_example_is_a_valid_building():
    import re
    import tomllib
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[1] / "docs" / "buildings.md").read_text()
    example = re.search(r"## The format\n\n```toml\n(.*?)```", doc, re.S).group(1)
    b = building_from_dict(tomllib.loads(example))
    assert b.n == 10 and b.damping == "modal" and b.x0[-1] == 0.01
    assert [(a.kind, a.story, a.floor) for a in b.actuators] == [("tendon", 1, None),
                                                                  ("amd", None, 10)]
    np.testing.assert_allclose(b.structure.modal.damping, 0.02, rtol=1e-10)
