"""A building as data: the parsed and checked contents of a building file (``docs/buildings.md``).

:func:`building_from_dict` takes the data of a TOML building file (a dict, as ``tomllib``
gives it; reading the file is the orchestrator's job, ``orchestrator/cosim/buildings.py``)
and returns a :class:`Building`: n floors, M, K, C in SI, the initial conditions, the sensor
layout and the actuator table. Every refusal is one ``ValueError`` line naming the key.

Units: SI by default; ``units = "lb-in-s"`` reads masses in lb s2/in, stiffnesses in lb/in,
damping in lb s/in and x0, v0 in in, in/s, each matrix assembled in the file's units and then
multiplied by the one factor of :mod:`fmu_kit.units`, exactly as ``structure.py`` converts
Table 5-I (``M_REPORT * LB_S2_PER_IN``), so that the shipped Table 5-I file gives the same bits.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
import scipy.linalg as sla

from fmu_kit.units import INCH, LB_PER_IN, LB_S2_PER_IN, LB_S_PER_IN
from structure_fmu.structure import Structure, modal_damping_matrix

#: the largest number of floors: each of M, K and C is n^2 FMU parameters (n = 200: 120 000
#: scalar variables in one modelDescription) and every design step is O(n^3) on the 2n states
N_MAX = 200
#: the smallest ratio of K's lowest to highest modal omega^2 (a uniform 200-story building:
#: 1.5e-5); below it K is singular to working precision, the mechanism a missing story gives
K_COND = 1e-12
UNITS = ("SI", "lb-in-s")
#: classical modal damping in every mode when a file has no [damping] table
DEFAULT_ZETA = 0.02
ACTUATOR_KINDS = ("tendon", "amd", "force")
SENSOR_KEYS = ("drift", "drift_velocity", "acceleration", "stroke")

_TOP = ("description", "units", "n", "mass", "stiffness", "damping", "initial", "sensors",
        "actuator")
_TABLES = {"mass": ("diagonal", "matrix"), "stiffness": ("stories", "matrix"),
           "damping": ("modal", "rayleigh", "matrix"), "initial": ("x0", "v0"),
           "sensors": SENSOR_KEYS}
_ACTUATOR = ("kind", "story", "floor")


@dataclass(frozen=True)
class Actuator:
    """One row of ``[[actuator]]``: its kind and where it acts (a tendon on a story, an AMD or
    a force on a floor). Validated, not yet used by the cores."""

    kind: str
    story: int | None = None
    floor: int | None = None


@dataclass(frozen=True, eq=False)
class Building:
    """A building file's contents in SI. ``damping`` says how C was given (``matrix``,
    ``modal``, ``rayleigh`` or ``default``); ``sensors`` maps drift, drift_velocity and
    acceleration to floor numbers and stroke to actuator numbers (1-based)."""

    n: int
    M: np.ndarray
    K: np.ndarray
    C: np.ndarray
    x0: np.ndarray
    v0: np.ndarray
    sensors: dict[str, tuple[int, ...]]
    actuators: tuple[Actuator, ...]
    damping: str
    description: str = ""
    units: str = "SI"

    @cached_property
    def structure(self) -> Structure:
        """The :class:`~structure_fmu.structure.Structure` of M, K, C (tendon: Table 5-I's)."""
        return Structure(M=self.M, K=self.K, C=self.C)


def _unknown(where: str, keys: Any, valid: tuple[str, ...]) -> None:
    for key in keys:
        if key not in valid:
            near = difflib.get_close_matches(str(key), valid, n=1, cutoff=0.5)
            hint = f"did you mean {near[0]!r}?" if near else f"expected {', '.join(valid)}"
            raise ValueError(f"{where}unknown key {key!r}; {hint}")


def _table(d: dict[str, Any], name: str) -> dict[str, Any]:
    t = d.get(name, {})
    if not isinstance(t, dict):
        raise ValueError(f"{name}: expected a table [{name}], got {type(t).__name__}")
    _unknown(f"[{name}] ", t, _TABLES[name])
    return t


def _array(v: Any, key: str, shape: tuple[int, ...]) -> np.ndarray:
    """``v`` as a float array of ``shape``: numbers only (no booleans, no strings), finite."""
    def flat(x: Any) -> list[Any]:
        return [y for e in x for y in flat(e)] if isinstance(x, list) else [x]

    if any(isinstance(x, bool) or not isinstance(x, int | float) for x in flat(v)):
        raise ValueError(f"{key}: expected numbers, got {v!r}"[:200])
    try:
        a = np.array(v, dtype=float)
    except ValueError:  # a ragged nesting
        a = np.zeros(0)
    if a.shape != shape:
        want = " x ".join(map(str, shape)) if len(shape) > 1 else f"a list of {shape[0]}"
        got = " x ".join(map(str, a.shape)) or "a number"
        raise ValueError(f"{key}: expected {want} numbers (n = {shape[0]}), got {got}")
    if not np.isfinite(a).all():
        raise ValueError(f"{key}: every number must be finite, got {v!r}"[:200])
    return a


def _number(v: Any, key: str) -> float:
    """``v`` as one finite number."""
    return float(_array([v], key, (1,))[0])


def _exactly_one(t: dict[str, Any], name: str) -> str | None:
    given = [k for k in _TABLES[name] if k in t]
    if len(given) > 1:
        raise ValueError(f"[{name}]: give one of {', '.join(_TABLES[name])}, not "
                         f"{' and '.join(given)}")
    return given[0] if given else None


def _floors(v: Any, key: str, top: int, what: str) -> tuple[int, ...]:
    if not isinstance(v, list) or any(isinstance(i, bool) or not isinstance(i, int) for i in v):
        raise ValueError(f"{key}: expected a list of {what} numbers (1-based), got {v!r}"[:200])
    for i in v:
        if not 1 <= i <= top:
            raise ValueError(f"{key}: {what} {i} does not exist (1..{top})")
    if len(set(v)) != len(v):
        raise ValueError(f"{key}: {what} {next(i for i in v if v.count(i) > 1)} is listed twice")
    return tuple(v)


def _actuators(rows: Any, n: int) -> tuple[Actuator, ...]:
    if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
        raise ValueError("actuator: expected an array of tables [[actuator]]")
    out = []
    for j, r in enumerate(rows, start=1):
        where = f"actuator {j}: "
        _unknown(where, r, _ACTUATOR)
        kind = r.get("kind")
        if kind not in ACTUATOR_KINDS:
            raise ValueError(f"{where}kind = {kind!r}: expected one of {', '.join(ACTUATOR_KINDS)}")
        at = "story" if kind == "tendon" else "floor"
        other = "floor" if at == "story" else "story"
        if other in r:
            raise ValueError(f"{where}a {kind} acts on a {at}, not a {other}: give {at} = i")
        if at not in r:
            raise ValueError(f"{where}a {kind} needs {at} = i (1..{n})")
        (i,) = _floors([r[at]], f"{where}{at}", n, at)
        out.append(Actuator(kind, **{at: i}))
    return tuple(out)


def rayleigh_coefficients(omega: np.ndarray, modes: list[int], ratios: list[float]
                          ) -> tuple[float, float]:
    """(alpha, beta) of C = alpha M + beta K whose ratio at mode i (1-based, undamped circular
    frequency omega[i-1]) is ratios: zeta = alpha / (2 omega) + beta omega / 2 at both modes."""
    w = omega[np.asarray(modes) - 1]
    a = np.column_stack([0.5 / w, 0.5 * w])
    alpha, beta = np.linalg.solve(a, np.asarray(ratios, dtype=float))
    return float(alpha), float(beta)


def _damping(t: dict[str, Any], m: np.ndarray, k: np.ndarray, n: int, scale: float
             ) -> tuple[np.ndarray, str]:
    """C and how it was given (the [damping] table: matrix, modal, rayleigh; or the default)."""
    how = _exactly_one(t, "damping")
    if how == "matrix":
        return _array(t["matrix"], "damping.matrix", (n, n)) * scale, how
    if how == "rayleigh":
        r = t["rayleigh"]
        if not isinstance(r, dict):
            raise ValueError("damping.rayleigh: expected a table {alpha, beta} or "
                             "{modes = [i, j], ratios = [zeta_i, zeta_j]}")
        _unknown("damping.rayleigh: ", r, ("alpha", "beta", "modes", "ratios"))
        if set(r) == {"alpha", "beta"}:
            alpha, beta = (_number(r[x], f"damping.rayleigh.{x}") for x in ("alpha", "beta"))
        elif set(r) == {"modes", "ratios"}:
            modes = _floors(r["modes"], "damping.rayleigh.modes", n, "mode")
            if len(modes) != 2:
                raise ValueError(f"damping.rayleigh.modes: expected two modes, got {list(modes)}")
            ratios = _array(r["ratios"], "damping.rayleigh.ratios", (2,))
            if not ((ratios >= 0) & (ratios < 1)).all():
                raise ValueError(f"damping.rayleigh.ratios = {ratios.tolist()}: each must "
                                 "satisfy 0 <= ratio < 1 (fraction of critical, not %)")
            w2 = sla.eigh(k, m, eigvals_only=True)
            alpha, beta = rayleigh_coefficients(np.sqrt(w2), list(modes), ratios.tolist())
        else:
            raise ValueError(f"damping.rayleigh: give alpha and beta, or modes and ratios, "
                             f"not {', '.join(sorted(r)) or 'nothing'}")
        return alpha * m + beta * k, how  # alpha 1/s, beta s: the same in both unit systems
    if how == "modal":
        z = t["modal"]
        zeta = (_array(z, "damping.modal", (n,)) if isinstance(z, list)
                else np.full(n, _number(z, "damping.modal")))
    else:
        zeta = np.full(n, DEFAULT_ZETA)
    try:
        return modal_damping_matrix(m, k, zeta), how or "default"
    except ValueError as exc:
        raise ValueError(f"damping.modal: {exc}") from None


def building_from_dict(d: dict[str, Any]) -> Building:
    """The :class:`Building` of a building file's data ``d``; ValueError (one line) if bad."""
    if not isinstance(d, dict):
        raise ValueError("expected a table of keys (a TOML building file)")
    _unknown("", d, _TOP)
    units = d.get("units", "SI")
    if units not in UNITS:
        raise ValueError(f"units = {units!r}: expected one of {', '.join(map(repr, UNITS))}")
    report = units == "lb-in-s"
    description = d.get("description", "")
    if not isinstance(description, str):
        raise ValueError("description: expected a string")
    n = d.get("n")
    if isinstance(n, bool) or not isinstance(n, int):
        raise ValueError(f"n (the number of floors): expected an integer, got {n!r}")
    if not 1 <= n <= N_MAX:
        raise ValueError(f"n = {n}: a building has 1 to {N_MAX} floors (docs/buildings.md)")

    mass = _table(d, "mass")
    how = _exactly_one(mass, "mass")
    if how is None:
        raise ValueError("[mass]: give diagonal = [m_1, ..., m_n] or matrix = [[...]]")
    if how == "diagonal":
        masses = _array(mass["diagonal"], "mass.diagonal", (n,))
        if (masses <= 0).any():
            i = int(np.argmax(masses <= 0))
            raise ValueError(f"mass.diagonal[{i + 1}] = {masses[i]:g}: a floor's mass must be > 0")
        m = np.diag(masses)
    else:
        m = _array(mass["matrix"], "mass.matrix", (n, n))
        if (np.diag(m) <= 0).any():
            i = int(np.argmax(np.diag(m) <= 0))
            raise ValueError(f"mass.matrix[{i + 1},{i + 1}] = {m[i, i]:g}: a floor's mass must "
                             "be > 0")
    m = m * LB_S2_PER_IN if report else m

    stiff = _table(d, "stiffness")
    how = _exactly_one(stiff, "stiffness")
    if how is None:
        raise ValueError("[stiffness]: give stories = [k_1, ..., k_n] (a shear building) or "
                         "matrix = [[...]]")
    if how == "stories":
        ks = _array(stiff["stories"], "stiffness.stories", (n,))
        if (ks <= 0).any():
            i = int(np.argmax(ks <= 0))
            raise ValueError(f"stiffness.stories[{i + 1}] = {ks[i]:g}: a story's stiffness must "
                             "be > 0")
        below = np.append(ks[1:], 0.0)  # story i + 1 above floor i
        k = np.diag(ks + below) - np.diag(ks[1:], 1) - np.diag(ks[1:], -1)
    else:
        k = _array(stiff["matrix"], "stiffness.matrix", (n, n))
    k = k * LB_PER_IN if report else k

    # Structure refuses a non-symmetric M, K or C, an M or K not positive definite, a C not
    # positive semi-definite and a state matrix too large, each in one line: M and K first,
    # before the damping is computed from them
    Structure(M=m, K=k, C=np.zeros((n, n)))
    w2 = sla.eigh(k, m, eigvals_only=True)
    if not w2[0] > K_COND * w2[-1]:  # Structure's test sees only the sign, roundoff included
        raise ValueError(f"K (stiffness) must be positive definite: its lowest mode has omega^2 "
                         f"= {w2[0]:.6g} 1/s2, {w2[0] / w2[-1]:.3g} of the highest's: singular "
                         "to working precision (a story with no stiffness?)")
    c, damping = _damping(_table(d, "damping"), m, k, n, LB_S_PER_IN if report else 1.0)

    init = _table(d, "initial")
    x0, v0 = (_array(init[x], f"initial.{x}", (n,)) * (INCH if report else 1.0) if x in init
              else np.zeros(n) for x in ("x0", "v0"))

    actuators = _actuators(d.get("actuator", []), n)
    sens = _table(d, "sensors")
    sensors = {key: _floors(sens[key], f"sensors.{key}", n, "floor") if key in sens
               else tuple(range(1, n + 1)) for key in SENSOR_KEYS[:3]}
    sensors["stroke"] = (_floors(sens["stroke"], "sensors.stroke", len(actuators), "actuator")
                         if "stroke" in sens else tuple(range(1, len(actuators) + 1)))

    b = Building(n, m, k, c, x0, v0, sensors, actuators, damping, description, units)
    _ = b.structure  # refuses a C not positive semi-definite, in one line
    return b


def modal_table(b: Building) -> list[tuple[int, float, float]]:
    """(mode, frequency in Hz, damping ratio) of every mode of ``b``'s damped structure."""
    modal = b.structure.modal
    return [(i, float(f), float(z)) for i, (f, z) in
            enumerate(zip(modal.frequency_hz, modal.damping, strict=True), start=1)]
