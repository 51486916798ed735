"""Model errors as distributions: the ``--vary`` specs of ``mdof robust``, their box, sampling.

A spec ``TARGET=DIST`` says how the real plant may differ from the model the controllers were
designed for (``docs/robust.md``). TARGET is

* ``COMP.PARAM``, one real parameter (``frame.K[1,2]``, ``tendon.kc``, ``filter.cutoff``), or
  ``COMP.BASE``, every entry of an array parameter (``frame.K``: its 3 x 3 entries, kept
  symmetric: ``K[i,j]`` and ``K[j,i]`` are one dimension);
* ``delay.COMP.INPUT``, the delay of the connection feeding that input.

DIST is ``normal:S`` (each entry times its own factor 1 + S z, z standard normal),
``scale:normal:S`` or ``scale:uniform:A:B`` (one factor common to every entry),
``uniform:A:B`` (the value of one parameter) or ``grid:A:B`` (the multiples of the step in
[A, B]: delays, and parameters in seconds). A level L scales every spread about the nominal:
S -> L S, [A, B] -> [p0 + L (A - p0), p0 + L (B - p0)].

The excitation (GroundMotion), sensor noise, seeds and initial conditions are not model errors
and are refused. A controller's own parameter may vary (a gain or sample-period error): its
spec is marked ``controller``; every other spec changes the plant only, the controllers keep
the design made for the nominal model.
"""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.stats import norm, qmc

from orchestrator.analysis.closed_loop import CONTROLLERS, Part
from orchestrator.cosim import scenario as sc
from orchestrator.cosim import schema
from orchestrator.cosim.resolve import core_of, parameters_of
from orchestrator.errors import MdofError

DESIGNS = ("random", "sobol", "lhs")
#: a normal spec's box for the worst case: nominal +- BOX_SIGMAS standard deviations
BOX_SIGMAS = 3.0
#: the structure matrices (symmetric; M and K positive definite, C semi-definite)
MATRICES = {"M": True, "K": True, "C": False}
#: redraws of invalid samples stop when the draws exceed this many times the samples
MAX_DRAWS = 100
#: scenario tables that hold no model parameter
_NOT_MODEL = ("experiment", "guard", "record")
_SYNTAX = ("expected TARGET=DIST, DIST one of normal:S, scale:normal:S, scale:uniform:A:B, "
           "uniform:A:B, grid:A:B")
_INDEX = re.compile(r"^([A-Za-z_]\w*)\[(\d+)(?:,(\d+))?\]$")


@dataclass(frozen=True)
class Dim:
    """One sampled coordinate x of a spec.

    ``keys`` are the parameters it sets with their nominal values ``key_nominal``; a scale
    dimension's x is the common factor (nominal 1), any other's is the parameter value (nominal
    ``nominal``). A delay has no keys (``Spec.connection``).
    """

    label: str
    keys: tuple[str, ...]
    key_nominal: tuple[float, ...]
    nominal: float


@dataclass(frozen=True)
class Spec:
    """One ``--vary`` spec, resolved against a scenario.

    ``kind`` is normal, uniform, scale-normal, scale-uniform or grid; ``a`` and ``b`` the
    bounds (normal: ``a`` is the relative standard deviation S); ``step`` the grid's step.
    """

    text: str
    target: str
    component: str | None
    connection: str | None
    kind: str
    a: float
    b: float
    dims: tuple[Dim, ...]
    controller: bool = False
    step: float = 0.0

    @property
    def scale(self) -> bool:
        return self.kind.startswith("scale")

    def spread(self, level: float) -> tuple[float, float]:
        """(lo, hi) of a bounded spec at ``level`` (about the nominal: p0 + L (A - p0))."""
        x0 = self.dims[0].nominal
        return x0 + level * (self.a - x0), x0 + level * (self.b - x0)

    def quantile(self, u: np.ndarray, level: float) -> np.ndarray:
        """The spec's coordinates x for unit-cube draws ``u`` (n, dims) at ``level``."""
        x0 = np.array([d.nominal for d in self.dims])
        if self.kind in ("normal", "scale-normal"):
            z = norm.ppf(np.clip(u, 1e-15, 1 - 1e-15))
            with np.errstate(over="ignore", invalid="ignore"):  # a spread too large: inf,
                return x0 * (1.0 + level * self.a * z)  # which valid() refuses
        lo, hi = self.spread(level)
        if self.kind == "grid":
            # the grid points inside the scaled range (the nominal is one of them)
            n_lo = math.ceil(lo / self.step - 1e-9)
            n_hi = math.floor(hi / self.step + 1e-9)
            k = np.minimum(np.floor(u * (n_hi - n_lo + 1)), n_hi - n_lo)
            return (n_lo + k) * self.step
        return lo + u * (hi - lo)

    def box(self) -> tuple[np.ndarray, np.ndarray]:
        """The worst case's bounds of every coordinate: [A, B] as given, a normal spec's
        nominal +- 3 S."""
        x0 = np.array([d.nominal for d in self.dims])
        if self.kind in ("normal", "scale-normal"):
            ends = x0 * (1.0 + BOX_SIGMAS * self.a), x0 * (1.0 - BOX_SIGMAS * self.a)
            return np.minimum(*ends), np.maximum(*ends)
        return np.full(len(self.dims), self.a), np.full(len(self.dims), self.b)

    def snap(self, x: np.ndarray) -> np.ndarray:
        """Coordinates on the grid (a grid spec's; others unchanged)."""
        return np.round(x / self.step) * self.step if self.kind == "grid" else x

    def keeps_sign(self, x: np.ndarray) -> np.ndarray:
        """Rows whose every factor is positive (a parameter does not change sign)."""
        if self.kind not in ("normal", "scale-normal"):
            return np.ones(len(x), dtype=bool)
        x0 = np.array([d.nominal for d in self.dims])
        nz = x0 != 0
        return (x[:, nz] * np.sign(x0[nz]) > 0).all(axis=1)

    def assign(self, x: np.ndarray) -> dict[str, float]:
        """The parameter values of coordinates ``x`` (one row)."""
        out: dict[str, float] = {}
        for d, v in zip(self.dims, x, strict=True):
            for k, k0 in zip(d.keys, d.key_nominal, strict=True):
                out[k] = float(k0 * v) if self.scale else float(v)
        return out


# -- parsing and resolving --------------------------------------------------------------------
def _num(text: str, spec: str, what: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise MdofError(f"--vary {spec}: {what} {text!r} is not a number") from None
    if not math.isfinite(v):
        raise MdofError(f"--vary {spec}: {what} must be finite, got {text!r}")
    return v


def _dist(text: str, spec: str) -> tuple[str, float, float]:
    """(kind, a, b) of the part after '='."""
    f = text.split(":")
    if f[0] == "scale" and len(f) > 1:
        kind, f = f"scale-{f[1]}", f[1:]
    else:
        kind = f[0]
    if kind in ("normal", "scale-normal") and len(f) == 2:
        s = _num(f[1], spec, "the relative standard deviation")
        if s <= 0:
            raise MdofError(f"--vary {spec}: the relative standard deviation must be > 0")
        return kind, s, s
    if kind in ("uniform", "scale-uniform", "grid") and len(f) == 3:
        a, b = _num(f[1], spec, "the lower bound"), _num(f[2], spec, "the upper bound")
        if not a < b:
            raise MdofError(f"--vary {spec}: bounds in the wrong order: {f[1]} is not below "
                            f"{f[2]} (give LOWER:UPPER)")
        if kind == "scale-uniform" and a <= 0:
            raise MdofError(f"--vary {spec}: a scale factor must be > 0, got {f[1]}")
        return kind, a, b
    raise MdofError(f"--vary {spec}: {_SYNTAX}")


def _delay_spec(text: str, target: str, kind: str, a: float, b: float,
                s: sc.Scenario) -> Spec:
    dst = target[len("delay."):]
    conn = next((c for c in s.connections if f"{c.dst}.{c.dst_var}" == dst), None)
    if conn is None:
        raise MdofError(f"--vary {text}: no connection feeds {dst!r}")
    if kind != "grid":
        raise MdofError(f"--vary {text}: a delay takes values on the step grid only: "
                        f"{target}=grid:A:B (A, B multiples of the step {s.step:g} s)")
    _on_grid(text, a, b, s.step)
    return Spec(text, target, None, conn.label, kind, a, b,
                (Dim(target, (), (), float(conn.delay)),), False, s.step)


def _on_grid(text: str, a: float, b: float, h: float) -> None:
    if a < 0:
        raise MdofError(f"--vary {text}: a negative value {a:g} s")
    for v in (a, b):
        if sc.multiple_of(v, h) is None:
            raise MdofError(f"--vary {text}: {v:g} s is off the step grid (a multiple of the "
                            f"step {h:g} s)")


def _refuse(text: str, s: sc.Scenario, head: str, param: str) -> None:
    """Targets that are not model errors, with the reason."""
    if head in _NOT_MODEL:
        raise MdofError(f"--vary {text}: {head}.* is not a model parameter")
    if head in s.source.get("parameter_sets", {}) and head not in s.components:
        apply_to = s.source["parameter_sets"][head].get("apply_to", [])
        raise MdofError(f"--vary {text}: {head} is a parameter set applied to "
                        f"{', '.join(apply_to) or 'no component'}: a variation there would "
                        f"re-design the controllers with the plant; vary the plant's "
                        f"parameter (e.g. frame.{param}) or a controller's own")
    if head not in s.components:
        near = schema.nearest(head, list(s.components))
        raise MdofError(f"--vary {text}: unknown component {head!r}"
                        + (f"; did you mean {near!r}?" if near else "")
                        + f" (components: {', '.join(s.components)})")


def resolve(text: str, s: sc.Scenario, parts: dict[str, Part]) -> Spec:
    """One ``--vary`` spec checked against scenario ``s`` (its nominal ``parts``).

    Raises
    ------
    MdofError
        Bad syntax, an unknown component or parameter, the excitation, noise, a seed or an
        initial condition, bounds in the wrong order, a delay off the grid, modal damping
        without ``damping = "modal"``, bounds the model refuses.
    """
    target, eq, dist = text.partition("=")
    target = target.strip()
    if not eq or not target or "." not in target:
        raise MdofError(f"--vary {text!r}: {_SYNTAX}")
    kind, a, b = _dist(dist.strip(), text)
    if target.startswith("delay."):
        return _delay_spec(text, target, kind, a, b, s)
    head, _, param = target.partition(".")
    _refuse(text, s, head, param)
    part = parts[head]
    cls = core_of(s.components[head].fmu, s.base_dir)
    if part.model == "GroundMotion":
        raise MdofError(f"--vary {text}: {head} ({part.model}) is the excitation, not a model "
                        "error")
    ports = {p.name: p for p in parameters_of(s.components[head].fmu, s.base_dir)}
    m = _INDEX.match(param)
    base = m.group(1) if m else param
    if "noise" in base or "seed" in base:
        raise MdofError(f"--vary {text}: {param} is sensor noise or a seed, not a model error")
    if base in ("x0", "v0"):
        raise MdofError(f"--vary {text}: {param} is an initial condition, not a model error")
    keys = [param] if param in ports else [k for k in ports if k.startswith(f"{param}[")]
    if not keys:
        near = schema.nearest(param, list(ports))
        fixed = "" if ports else ", a Model Exchange build: its parameters are fixed at export"
        raise MdofError(f"--vary {text}: {head} ({part.model}{fixed}) has no parameter "
                        f"{param!r}" + (f"; did you mean {near!r}?" if near else ""))
    port = ports[keys[0]]
    if port.type != "Real":
        raise MdofError(f"--vary {text}: {head}.{param} is a {port.type} parameter; only "
                        "real-valued parameters vary")
    damping = part.params.get("damping", ports["damping"].start if "damping" in ports else None)
    if base == "modal_damping" and damping != "modal":
        raise MdofError(f"--vary {text}: modal damping is used only with {head}.damping = "
                        f"'modal' (now {damping!r}): add --set {head}.damping=modal")
    if base == "C" and damping == "modal":
        raise MdofError(f"--vary {text}: {head}.damping = 'modal' computes C from "
                        "modal_damping[i]: vary those, or --set damping=matrix")
    if kind == "grid" and port.unit != "s":
        raise MdofError(f"--vary {text}: grid:A:B is for delays and parameters in seconds; "
                        f"{head}.{param} is in {port.unit or 'no unit'}")
    if kind == "uniform" and len(keys) > 1:
        raise MdofError(f"--vary {text}: uniform:A:B gives the value of one parameter, and "
                        f"{head}.{param} has {len(keys)} entries: vary one entry "
                        f"({keys[0]}) or give normal:S, scale:uniform:A:B")
    nom = {k: float(part.params.get(k, ports[k].start)) for k in keys}
    if kind in ("normal", "scale-normal", "scale-uniform"):
        # a relative error leaves a nominal 0 at 0 (M's off-diagonal entries): not a coordinate
        keys = [k for k in keys if nom[k] != 0.0]
        if not keys:
            raise MdofError(f"--vary {text}: {head}.{param} is 0 at nominal, so a relative "
                            "error cannot move it: give uniform:A:B")
    dims = _dims(head, keys, nom, kind)
    spec = Spec(text, target, head, None, kind, a, b, dims, part.model in CONTROLLERS,
                s.step if kind == "grid" else 0.0)
    if kind == "grid":
        _on_grid(text, a, b, s.step)
    if kind != "normal" and kind != "scale-normal":
        for bound in (a, b):
            _model_accepts(spec, cls, part, np.full(len(dims), bound), s)
    return spec


def _dims(comp: str, keys: list[str], nom: dict[str, float], kind: str) -> tuple[Dim, ...]:
    """One dimension per independent value: a symmetric matrix's (i, j) and (j, i) are one;
    a scale spec is one dimension (the factor)."""
    if kind.startswith("scale"):
        return (Dim(f"{comp}.{_base(keys[0])} (common scale)" if len(keys) > 1
                    else f"{comp}.{keys[0]} (scale)",
                    tuple(keys), tuple(nom[k] for k in keys), 1.0),)
    dims, seen = [], set()
    for k in keys:
        if k in seen:
            continue
        m = _INDEX.match(k)
        group = [k]
        if m and m.group(3) is not None:
            mirror = f"{m.group(1)}[{m.group(3)},{m.group(2)}]"
            if mirror != k and mirror in nom:
                group.append(mirror)
        seen.update(group)
        dims.append(Dim(f"{comp}.{k}", tuple(group), tuple(nom[g] for g in group), nom[k]))
    return tuple(dims)


def _base(key: str) -> str:
    m = _INDEX.match(key)
    return m.group(1) if m else key


def _model_accepts(spec: Spec, cls: Any, part: Part, x: np.ndarray, s: sc.Scenario) -> None:
    """Refuse a bound the component's core refuses (its own range checks)."""
    params = {**part.params, **spec.assign(x)}
    try:
        cls(params, start_time=s.start).describe(part.multiple * s.step, s.stop)
    except (ValueError, KeyError) as exc:
        raise MdofError(f"--vary {spec.text}: the model refuses {spec.target} = {x[0]:g}: "
                        f"{exc}") from None


# -- all specs of a run -----------------------------------------------------------------------
@dataclass(frozen=True)
class Uncertainty:
    """Every spec of a run: the coordinates x (one column per :class:`Dim`), their box and
    the rule that keeps a sample physical."""

    specs: tuple[Spec, ...]
    matrices: dict[tuple[str, str], np.ndarray]  # (comp, M/K/C) -> nominal matrix, if varied

    @property
    def dims(self) -> list[Dim]:
        return [d for sp in self.specs for d in sp.dims]

    @property
    def labels(self) -> list[str]:
        return [d.label for d in self.dims]

    @property
    def nominal(self) -> np.ndarray:
        return np.array([d.nominal for d in self.dims])

    def columns(self) -> list[slice]:
        """Each spec's columns of the coordinates x."""
        out, i = [], 0
        for sp in self.specs:
            out.append(slice(i, i + len(sp.dims)))
            i += len(sp.dims)
        return out

    def quantile(self, u: np.ndarray, level: float) -> np.ndarray:
        """Coordinates x (n, D) of unit-cube draws ``u`` at ``level``."""
        return np.hstack([sp.quantile(u[:, c], level)
                          for sp, c in zip(self.specs, self.columns(), strict=True)])

    def box(self) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = zip(*(sp.box() for sp in self.specs), strict=True)
        return np.concatenate(lo), np.concatenate(hi)

    def snap(self, x: np.ndarray) -> np.ndarray:
        x = np.atleast_2d(np.asarray(x, dtype=float)).copy()
        for sp, c in zip(self.specs, self.columns(), strict=True):
            x[:, c] = sp.snap(x[:, c])
        return x

    def values(self, x: np.ndarray) -> tuple[dict[str, dict[str, float]], dict[str, float]]:
        """(component -> parameter values, connection label -> delay in s) of one row x."""
        params: dict[str, dict[str, float]] = {}
        delays: dict[str, float] = {}
        for sp, c in zip(self.specs, self.columns(), strict=True):
            xs = sp.snap(x[c])
            if sp.connection is not None:
                delays[sp.connection] = float(xs[0])
            else:
                params.setdefault(sp.component, {}).update(sp.assign(xs))
        return params, delays

    def overrides(self, x: np.ndarray) -> list[str]:
        """Row ``x`` as ``--set`` assignments (``frame.K[1,2]=...``, ``delay.C.IN=...``): on
        the components' own parameters, so a parameter set reaching the controllers too
        leaves them at the nominal design."""
        params, delays = self.values(x)
        out = [f"{c}.{k}={float(v)!r}" for c, vals in params.items() for k, v in vals.items()]
        out += [f"{sp.target}={delays[sp.connection]!r}" for sp in self.specs
                if sp.connection is not None]
        return out

    def valid(self, x: np.ndarray) -> np.ndarray:
        """Rows that are physical: factors keep their sign, the structure matrices stay
        symmetric positive definite (C semi-definite)."""
        x = np.atleast_2d(x)
        ok = np.isfinite(x).all(axis=1)  # an overflowing draw is no plant
        x = np.where(ok[:, None], x, self.nominal)
        for sp, c in zip(self.specs, self.columns(), strict=True):
            ok &= sp.keeps_sign(x[:, c])
        for (comp, name), m0 in self.matrices.items():
            mats = np.repeat(m0[None], len(x), axis=0)
            for sp, c in zip(self.specs, self.columns(), strict=True):
                if sp.component != comp:
                    continue
                for j, d in zip(range(c.start, c.stop), sp.dims, strict=True):
                    for k, k0 in zip(d.keys, d.key_nominal, strict=True):
                        m = _INDEX.match(k)
                        if m and m.group(1) == name and m.group(3) is not None:
                            with np.errstate(over="ignore"):
                                col = x[:, j] * k0 if sp.scale else x[:, j]
                            mats[:, int(m.group(2)) - 1, int(m.group(3)) - 1] = col
            finite = np.isfinite(mats).all(axis=(1, 2))
            ok &= finite
            mats[~finite] = m0
            low = np.linalg.eigvalsh(mats).min(axis=1)
            tol = 0.0 if MATRICES[name] else -1e-9 * np.abs(m0).max()
            ok &= low > tol
        return ok

    def relative(self, x: np.ndarray) -> np.ndarray:
        """Each coordinate's relative change from its nominal (a scale: factor - 1; NaN for a
        nominal of 0)."""
        x0 = self.nominal
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(x0 != 0, np.asarray(x) / np.where(x0 != 0, x0, 1.0) - 1.0, np.nan)


def uncertainty(texts: list[str], s: sc.Scenario, parts: dict[str, Part]) -> Uncertainty:
    """Resolve every ``--vary`` of a run; a parameter varied twice is refused."""
    if not texts:
        raise MdofError("robust: nothing varies: give at least one --vary TARGET=DIST")
    specs = tuple(resolve(t, s, parts) for t in texts)
    seen: dict[str, str] = {}
    for sp in specs:
        keys = [sp.target] if sp.connection else [f"{sp.component}.{k}" for d in sp.dims
                                                  for k in d.keys]
        for k in keys:
            if k in seen:
                raise MdofError(f"--vary {sp.text}: {k} is varied twice (also by "
                                f"--vary {seen[k]})")
            seen[k] = sp.text
    matrices = {}
    for sp in specs:
        if sp.component is None:
            continue
        ports = {p.name: p for p in core_of(s.components[sp.component].fmu, s.base_dir).ports()}
        for d in sp.dims:
            for k in d.keys:
                m = _INDEX.match(k)
                if m and m.group(1) in MATRICES and m.group(3) is not None:
                    name = m.group(1)
                    if (sp.component, name) not in matrices:
                        p = parts[sp.component].params
                        matrices[(sp.component, name)] = np.array(
                            [[float(p.get(f"{name}[{i},{j}]", ports[f"{name}[{i},{j}]"].start))
                              for j in (1, 2, 3)] for i in (1, 2, 3)])
    return Uncertainty(specs, matrices)


# -- sampling ---------------------------------------------------------------------------------
def unit_draws(n: int, d: int, design: str, rng: np.random.Generator) -> np.ndarray:
    """``n`` points of the unit cube [0, 1)^d: independent uniforms, a scrambled Sobol
    sequence or a Latin hypercube (scipy.stats.qmc), seeded by ``rng``."""
    if design == "random":
        return rng.random((n, d))
    if design not in DESIGNS:
        raise MdofError(f"--design {design!r}: expected one of {', '.join(DESIGNS)}")
    with warnings.catch_warnings():  # Sobol's balance note for n not a power of 2
        warnings.simplefilter("ignore", UserWarning)
        if design == "sobol":
            return qmc.Sobol(d, scramble=True, seed=rng).random(n)
        return qmc.LatinHypercube(d, seed=rng).random(n)


@dataclass
class Draw:
    """The samples of one level: coordinates ``x`` (n, D), their unit-cube draws ``u`` and how
    many draws were replaced because they were not physical."""

    level: float
    u: np.ndarray
    x: np.ndarray
    redrawn: int


def draw(unc: Uncertainty, u: np.ndarray, level: float, rng: np.random.Generator) -> Draw:
    """The samples of ``level`` from the common draws ``u``: rows that are not physical
    (:meth:`Uncertainty.valid`) are replaced by fresh independent draws of ``rng``, counted."""
    u = u.copy()
    x = unc.quantile(u, level)
    bad = ~unc.valid(x)
    redrawn = 0
    while bad.any():
        redrawn += int(bad.sum())
        if redrawn > MAX_DRAWS * len(u):
            raise MdofError(f"robust: at level {level:g} fewer than 1 in {MAX_DRAWS} draws "
                            "is a physical plant (positive definite, no sign change): "
                            "the spread is too large")
        u[bad] = rng.random((int(bad.sum()), u.shape[1]))
        x[bad] = unc.quantile(u[bad], level)
        bad[bad] = ~unc.valid(x[bad])
    return Draw(level, u, x, redrawn)
